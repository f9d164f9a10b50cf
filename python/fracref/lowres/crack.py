"""Stage ①: the crack network and the pieces of a low-res animation, in material space."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .animation import LowresAnimation

__all__ = ["Crack", "EDGE_KINDS", "extract_crack"]

EDGE_KINDS = ("sheet", "junction", "boundary", "tip")
"""Names of the edge kind codes: inside a sheet (2 faces), a junction (3 or more faces), a sheet
boundary on the cage (1 face), a partial-crack tip inside the material (1 face)."""


@dataclass(frozen=True, eq=False)
class Crack:
    """The crack network: one triangle per separated rest face (a non-manifold mesh).

    Face ``k`` is the rest face the tets ``face_tets[k] = (a, b)`` shared, oriented so that its
    normal points from ``a`` into ``b``; ``face_row[k]`` is its row in the animation's
    ``crack_tets`` (or in the derived list). Vertices are rest vertices: twins are one vertex.
    """

    vertices: np.ndarray
    """(V, 3) float64 material-space positions."""
    vertex_node: np.ndarray
    """(V,) int64 the rest vertex of each crack vertex, named by its smallest twin node id."""
    faces: np.ndarray
    """(K, 3) int64 triangles into ``vertices``."""
    face_tets: np.ndarray
    """(K, 2) int64 the tets on the two sides."""
    face_pieces: np.ndarray
    """(K, 2) int64 the pieces on the two sides (equal for a partial crack)."""
    face_times: np.ndarray
    """(K,) float64 separation time of each face in seconds."""
    face_row: np.ndarray
    """(K,) int64 the ``crack_tets`` row of each face."""
    tet_piece: np.ndarray
    """(M,) int64 the piece of every low-res tet."""
    piece_count: int
    """Number of pieces (connected components of tets through intact faces)."""
    edges: np.ndarray
    """(E, 2) int64 edges, smaller vertex first, sorted."""
    edge_kind: np.ndarray
    """(E,) uint8 codes into :data:`EDGE_KINDS`."""
    edge_on_cage: np.ndarray
    """(E,) bool whether each edge lies on the cage (the tet mesh boundary)."""

    @property
    def face_partial(self) -> np.ndarray:
        """(K,) bool: faces between two tets of the same piece (slits)."""
        return self.face_pieces[:, 0] == self.face_pieces[:, 1]

    @property
    def piece_tet_counts(self) -> np.ndarray:
        """(P,) number of tets in each piece."""
        return np.bincount(self.tet_piece, minlength=self.piece_count)

    def edge_count(self, kind: str) -> int:
        """Number of edges of a kind in :data:`EDGE_KINDS`."""
        return int(np.count_nonzero(self.edge_kind == EDGE_KINDS.index(kind)))

    def face_areas(self) -> np.ndarray:
        """(K,) area of each face."""
        p = self.vertices[self.faces]
        return 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)

    def face_normals(self) -> np.ndarray:
        """(K, 3) unit normals, pointing from ``face_tets[:, 0]`` into ``face_tets[:, 1]``."""
        p = self.vertices[self.faces]
        n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
        return n / np.linalg.norm(n, axis=1, keepdims=True)


def extract_crack(anim: LowresAnimation, *, separation_tolerance: float = 1e-3) -> Crack:
    """Stage ①: pieces and the crack network of ``anim`` (validated on the way).

    Where ``anim`` has no ``crack_times``, a face separates at the first frame where one of its
    twin node pairs is farther apart than ``separation_tolerance`` × the mean rest edge length
    (the last frame when they never move apart). Raises :class:`~fracref.LowresError`.
    """
    d = anim.core.extract_crack(separation_tolerance=float(separation_tolerance))
    arrays = {k: v for k, v in d.items()}
    for v in arrays.values():
        if isinstance(v, np.ndarray):
            v.setflags(write=False)
    arrays["piece_count"] = int(arrays["piece_count"])
    return Crack(**arrays)
