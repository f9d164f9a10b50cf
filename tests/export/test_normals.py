"""Smooth fans of face corners (the core's grouping), against a NumPy reference written from
their definition: two corners of one vertex share a fan when a chain of edges joins them whose
two faces are of one kind and meet below the crease angle."""

from __future__ import annotations

import numpy as np
import pytest

from fracref import _core
from fracref.shapes import icosphere


def reference_fans(F: np.ndarray, kind: np.ndarray, fn: np.ndarray, cos_crease: float) -> np.ndarray:
    """Union-find over corners, edge by edge (a dictionary of half-edges), then labels in the
    order of each fan's first corner."""
    parent = list(range(3 * len(F)))

    def root(i: int) -> int:
        while parent[i] != i:
            i = parent[i]
        return i

    seen: dict[tuple[int, int], list[int]] = {}
    for f, tri in enumerate(F):
        for i in range(3):
            a, b = int(tri[i]), int(tri[(i + 1) % 3])
            seen.setdefault((min(a, b), max(a, b)), []).append(f)
    for (a, b), fs in seen.items():
        for f1, f2 in zip(fs, fs[1:]):
            if kind[f1] != kind[f2] or not float(fn[f1] @ fn[f2]) >= cos_crease:
                continue
            for v in (a, b):
                c1 = 3 * f1 + list(F[f1]).index(v)
                c2 = 3 * f2 + list(F[f2]).index(v)
                parent[root(c1)] = root(c2)
    labels: dict[int, int] = {}
    return np.array([labels.setdefault(root(c), len(labels)) for c in range(3 * len(F))])


def unit_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def cube() -> tuple[np.ndarray, np.ndarray]:
    V = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=float)
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    F = np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))])
    return V, F


def fans(V, F, kind, degrees=60.0):  # noqa: ANN001, ANN201
    fn = unit_normals(V, F)
    cos = float(np.cos(np.radians(degrees)))
    got = np.asarray(_core.smooth_fans(np.ascontiguousarray(F, dtype=np.uint32), np.ascontiguousarray(kind, dtype=np.uint8), fn, cos))
    return got, reference_fans(F, kind, fn, cos)


def test_a_cube_is_sharp_at_every_edge_and_smooth_across_its_face_diagonals():
    V, F = cube()
    got, ref = fans(V, F, np.zeros(len(F), dtype=np.uint8))
    np.testing.assert_array_equal(got, ref)
    # Each of the 8 corners of the cube meets 3 faces, each a fan of its own: 24 fans.
    assert got.max() + 1 == 24


@pytest.mark.parametrize("degrees", [1.0, 30.0, 60.0, 179.0])
def test_a_sphere_split_into_two_kinds_matches_the_reference(degrees):
    V, F = icosphere(2)
    centroid = V[F].mean(axis=1)
    kind = (centroid[:, 0] > 0.1).astype(np.uint8)  # a "fracture" cap: a crease along its rim
    rng = np.random.default_rng(0)
    V = V + rng.normal(scale=0.02, size=V.shape)  # not all faces at the same angle
    got, ref = fans(V, F, kind, degrees)
    np.testing.assert_array_equal(got, ref)
    # Numbered by first corner: the first corner of label k comes before that of label k + 1.
    _, first = np.unique(got, return_index=True)
    assert np.all(np.diff(first) > 0)
    if degrees == 179.0:
        # Smooth everywhere: one fan per vertex and kind.
        vk = {(int(v), int(k)) for v, k in zip(F.reshape(-1), np.repeat(kind, 3))}
        assert got.max() + 1 == len(vk)


def test_bad_shapes_are_clear_errors():
    V, F = cube()
    with pytest.raises(ValueError, match="one kind and one normal per face"):
        _core.smooth_fans(F.astype(np.uint32), np.zeros(3, dtype=np.uint8), unit_normals(V, F), 0.5)
