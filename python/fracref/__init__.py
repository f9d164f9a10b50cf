"""fracref: physics-inspired adaptive fracture refinement.

Turn a coarse fracture simulation into a detailed one: the coarse crack surfaces are evolved in
material space toward where the material most likely breaks, then the detailed render mesh is
cut along them and driven by the coarse motion (Chen, Yao, Feng, Wang, SIGGRAPH 2014).

Stages available in this release:

- :mod:`fracref.lowres`: the low-res animation (``.lowres.npz``, PVD/VTU) and stage ①, crack
  extraction (:func:`fracref.lowres.extract_crack`).
- :mod:`fracref.field`: stage ②, the separation field ψ (strength presets, volumes, voxelized
  meshes, composition, the stress proxy on a sparse narrow band; slices as images).
- :mod:`fracref.sim`: the built-in low-res fracture simulator (``fracref simulate``) and its
  lattice tet mesher; :mod:`fracref.shapes`: the built-in shapes (``builtin:NAME``).
"""

from . import _core
from .errors import FracrefError, InputError, LowresError

__version__: str = _core.__version__

__all__ = ["FracrefError", "InputError", "LowresError", "__version__"]
