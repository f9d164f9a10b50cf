"""Stage ④: fragment assembly (DESIGN.md §5). :class:`Fragments` is the stage's output contract."""

from .fragments import FACE_KINDS, Fragment, Fragments

__all__ = ["FACE_KINDS", "Fragment", "Fragments"]
