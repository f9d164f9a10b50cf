"""Stage ③: crack refinement (DESIGN.md §4).

:func:`refine_crack` evolves the low-res crack toward low ψ with adaptive remeshing, keeping it
valid and intersection-free. :class:`RefinedCrack` is the contract between refinement and the
later stages (assembly, binding); :meth:`RefinedCrack.unrefined` gives the low-res crack
unchanged, in that form.
"""

from .crack import VERTEX_KINDS, RefinedCrack, crack_intersections
from .flow import RefineStats, refine_crack

__all__ = ["RefinedCrack", "RefineStats", "VERTEX_KINDS", "crack_intersections", "refine_crack"]
