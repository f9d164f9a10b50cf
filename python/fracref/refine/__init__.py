"""Stage ③: crack refinement (DESIGN.md §4).

:class:`RefinedCrack` is the contract between refinement and the later stages (assembly,
binding). :meth:`RefinedCrack.unrefined` gives the low-res crack unchanged, in that form.
"""

from .crack import VERTEX_KINDS, RefinedCrack

__all__ = ["RefinedCrack", "VERTEX_KINDS"]
