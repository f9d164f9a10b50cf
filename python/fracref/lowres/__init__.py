"""The low-resolution fracture animation and stage ① (crack extraction).

- :class:`LowresAnimation`, :func:`load_lowres`, :func:`save_lowres`: the ``.lowres.npz`` model.
- :func:`load_pvd`, :func:`save_pvd`: a PVD + VTU series, as simulators write and ParaView reads.
- :func:`extract_crack` → :class:`Crack`: pieces, crack faces, separation times.
- :func:`split_block`: a procedural block animation (tests, examples, first experiments).
"""

from .animation import LowresAnimation, load_lowres, save_lowres
from .block import split_block
from .crack import EDGE_KINDS, Crack, extract_crack
from .pvd import load_pvd, save_pvd
from .rbd import RigidBodies, RigidLowres, load_rigid, rigid_to_lowres  # rigid-body input (DESIGN.md §2.1b)

__all__ = [
    "Crack",
    "EDGE_KINDS",
    "LowresAnimation",
    "extract_crack",
    "load_lowres",
    "load_pvd",
    "save_lowres",
    "save_pvd",
    "split_block",
    "load_animation",
]


def load_animation(path, *, validate: bool = True) -> LowresAnimation:  # noqa: ANN001
    """Read a low-res animation from a ``.npz`` or a ``.pvd`` file, by extension."""
    from pathlib import Path

    if Path(path).suffix.lower() == ".pvd":
        return load_pvd(path, validate=validate)
    return load_lowres(path, validate=validate)
