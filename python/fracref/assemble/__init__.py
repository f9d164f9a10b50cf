"""Stage ④: fragment assembly (DESIGN.md §5). :class:`Fragments` is the stage's output contract;
:func:`assemble` builds it, :func:`validate_fragments` checks any fragment set."""

from .assemble import AssembleError, DegenerateCrackError, FragmentReport, Problem, assemble, validate_fragments
from .fragments import FACE_KINDS, Fragment, Fragments

__all__ = ["AssembleError", "DegenerateCrackError", "FACE_KINDS", "Fragment", "FragmentReport", "Fragments", "Problem", "assemble", "validate_fragments"]
