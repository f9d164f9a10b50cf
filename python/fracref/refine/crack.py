"""The refined crack network: the output of stage ③ and the input of ④ and ⑤."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..lowres.animation import LowresAnimation

__all__ = ["RefinedCrack", "VERTEX_KINDS"]

VERTEX_KINDS = ("interior", "junction", "boundary", "tip")
"""Names of the vertex kind codes: free in a sheet, on a junction curve, on a sheet boundary on
the cage surface, on a partial-crack tip."""


@dataclass(frozen=True, eq=False)
class RefinedCrack:
    """A non-manifold triangle mesh in material space.

    Face ``k`` separates pieces ``face_pieces[k] = (p, q)``; its normal points from the side of
    ``p`` (low-res tet ``face_tets[k, 0]``) into the side of ``q`` (``face_tets[k, 1]``).
    """

    vertices: np.ndarray
    """(V, 3) float64 material-space positions."""
    faces: np.ndarray
    """(F, 3) int64 triangles."""
    face_pieces: np.ndarray
    """(F, 2) int64 pieces on the two sides (equal for a slit)."""
    face_tets: np.ndarray
    """(F, 2) int64 low-res tets on the two sides."""
    face_times: np.ndarray
    """(F,) float64 separation time (that of the low-res face it came from)."""
    face_source: np.ndarray
    """(F,) int64 the low-res crack face (row of :class:`fracref.lowres.Crack`) it descends from."""
    vertex_source_face: np.ndarray
    """(V,) int64 the low-res crack face each vertex corresponds to."""
    vertex_source_bary: np.ndarray
    """(V, 3) float64 barycentric coordinates of that point in its low-res face."""
    vertex_kind: np.ndarray
    """(V,) uint8 codes into :data:`VERTEX_KINDS`."""

    @classmethod
    def from_dict(cls, d: dict) -> RefinedCrack:
        """Build from the dict of arrays ``fracref._core`` returns."""
        fields = {k: d[k] for k in cls.__dataclass_fields__}
        for v in fields.values():
            v.setflags(write=False)
        return cls(**fields)

    @classmethod
    def unrefined(cls, anim: LowresAnimation) -> RefinedCrack:
        """The low-res crack of ``anim`` as a refined crack, unchanged (no refinement)."""
        return cls.from_dict(anim.core.unrefined_crack())

    def face_areas(self) -> np.ndarray:
        """(F,) area of each face."""
        p = self.vertices[self.faces]
        return 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
