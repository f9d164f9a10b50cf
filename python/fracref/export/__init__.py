"""Stage ⑦: write what artists load.

- :func:`write_usd`: the animated fragments as USD (``.usd`` / ``.usda`` / ``.usdc``), checked
  by :func:`usd_problems`.
- :func:`write_sequence`: one OBJ or PLY file per frame, a group per fragment, materials
  ``exterior`` / ``fracture``; formatted and written by the native core, parallel over frames.
- :func:`write_fragments`: the rest-pose fragments, one closed mesh each (OBJ / PLY / STL),
  plus ``fragments.json`` (piece, separation time, volume, centroid, bounding box) and
  ``fragments.glb`` (glTF 2.0 for game engines, :mod:`.gltf`).
- :class:`MaterialOptions`: the materials bound to the ``exterior`` / ``fracture`` subsets
  (colours, or existing material prims) and E's own material groups.

Every writer is atomic: a failure or an interruption leaves nothing behind.
"""

from .files import SEQUENCE_FORMATS, REST_FORMATS, write_fragments, write_sequence
from .usd import NEVER, USD_EXTENSIONS, MaterialOptions, usd_problems, write_usd

__all__ = [
    "NEVER",
    "MaterialOptions",
    "REST_FORMATS",
    "SEQUENCE_FORMATS",
    "USD_EXTENSIONS",
    "usd_problems",
    "write_fragments",
    "write_sequence",
    "write_usd",
]
