"""Fragments: the output of stage ④ and the input of ⑤–⑦ (DESIGN.md §2.4)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["FACE_KINDS", "Fragment", "Fragments"]

FACE_KINDS = ("exterior", "fracture")
"""Names of the face kind codes: from the exterior surface E, or from the refined crack."""


@dataclass(frozen=True, eq=False)
class Fragment:
    """One closed, oriented, manifold triangle mesh of one piece, in material space."""

    piece: int
    """The low-res piece this fragment belongs to."""
    vertices: np.ndarray
    """(n, 3) float64 material-space positions (exported as the ``rest`` primvar)."""
    faces: np.ndarray
    """(m, 3) int64 triangles, counter-clockwise seen from outside."""
    face_kind: np.ndarray
    """(m,) uint8 codes into :data:`FACE_KINDS`."""
    face_source: np.ndarray
    """(m,) int64 the E face (exterior) or refined-crack face (fracture) each face came from."""
    vertex_crack_face: np.ndarray
    """(n,) int64 a refined-crack face the vertex lies on, or -1 for a vertex off the crack."""
    corner_uv: np.ndarray | None = None
    """(m, 3, 2) float64 E's texture coordinates at the corners of exterior faces (NaN on
    fracture faces), when E has them. Per corner, so UV seams survive."""
    corner_normals: np.ndarray | None = None
    """(m, 3, 3) float64 E's normals at the corners of exterior faces (NaN on fracture faces),
    when E has them."""

    def volume(self) -> float:
        """Signed volume (positive for an outward-oriented closed mesh)."""
        p = self.vertices[self.faces]
        return float(np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() / 6.0)


@dataclass(frozen=True, eq=False)
class Fragments:
    """All fragments of one object, one per piece that E reaches."""

    fragments: list[Fragment] = field(default_factory=list)
    exterior_volume: float = 0.0
    """Volume enclosed by E, which the fragment volumes add up to."""
    crack_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """The translation applied to the crack to put it in general position against E (zero
    when none was needed); fracture vertices sit on the crack moved by it."""
    intersection_points: int = 0
    """How many points the cut of E with the crack created."""

    def __len__(self) -> int:
        return len(self.fragments)

    def __iter__(self):  # noqa: ANN204
        return iter(self.fragments)

    def __getitem__(self, i: int) -> Fragment:
        return self.fragments[i]

    @property
    def vertex_count(self) -> int:
        """Output vertices over all fragments."""
        return sum(len(f.vertices) for f in self.fragments)

    @property
    def face_count(self) -> int:
        """Output faces over all fragments."""
        return sum(len(f.faces) for f in self.fragments)
