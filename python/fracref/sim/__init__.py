"""The built-in low-res fracture simulator (``fracref simulate``) and its embedding mesh.

- :func:`tetmesh`: the body-centred-cubic lattice clipped to a closed surface, with the fraction
  of each tet inside it; :func:`load_tetmesh`: a conforming tet mesh from a file (meshio).
- :func:`simulate`: drop, smash, tear, bend or squash an object, returning a validated
  :class:`~fracref.lowres.LowresAnimation` with ``crack_tets``, ``crack_times``, ``node_origin``.
- :data:`MATERIALS` (brittle, wood, jello, clay), :data:`SCENARIOS`, :data:`SCENARIO_PARAMS`.
"""

from .mesh import TET_SUFFIXES, load_tetmesh, tetmesh
from .solver import DEFAULT_MATERIAL, MATERIALS, SCENARIO_PARAMS, SCENARIOS, Material, interior_faces, simulate

__all__ = [
    "DEFAULT_MATERIAL",
    "MATERIALS",
    "Material",
    "SCENARIOS",
    "SCENARIO_PARAMS",
    "TET_SUFFIXES",
    "interior_faces",
    "load_tetmesh",
    "simulate",
    "tetmesh",
]
