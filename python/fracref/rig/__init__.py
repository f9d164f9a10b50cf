"""Stages ⑤ and ⑥: bind fragment vertices to the low-res tets and evaluate frames.

- :func:`bind` → :class:`Rig`: two sparse weight matrices (before / after) and a switch time
  per output vertex (DESIGN.md §2.4; the rules are in :func:`bind`).
- :meth:`Rig.evaluate`, :meth:`Rig.frames`: world positions per frame, streamed.
- :meth:`Rig.save`, :func:`load_rig`: the ``.rig.npz`` file, to re-drive a re-simulation with
  the same fracture pattern without refining again.
"""

from .rig import RIG_KEYS, Rig, bind, load_rig

__all__ = ["RIG_KEYS", "Rig", "bind", "load_rig"]
