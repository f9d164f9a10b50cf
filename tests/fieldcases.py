"""Shared cases of the field tests (importable from tests; see pyproject pythonpath)."""

from __future__ import annotations

import numpy as np


def random_points(n: int, lo: float = -1.0, hi: float = 1.0, seed: int = 0) -> np.ndarray:
    """``n`` seeded uniform points in the cube [lo, hi]³."""
    return np.random.default_rng(seed).uniform(lo, hi, size=(n, 3))


def assert_gradient_matches_fd(field, pts: np.ndarray, h: float = 1e-6, tol: float = 1e-4) -> None:
    """The returned ∇ψ agrees with central differences of the returned ψ at every point."""
    _, grad = field.sample(pts)
    for a in range(3):
        e = np.zeros(3)
        e[a] = h
        fd = (field.sample(pts + e)[0] - field.sample(pts - e)[0]) / (2 * h)
        scale = 1.0 + np.abs(grad).max(axis=1)
        assert np.all(np.abs(grad[:, a] - fd) <= tol * scale), (a, np.abs(grad[:, a] - fd).max())


def cube(lo: float = 0.0, hi: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """A closed, outward-oriented cube [lo, hi]³ as ``(V, F)``."""
    V = np.array([[x, y, z] for z in (lo, hi) for y in (lo, hi) for x in (lo, hi)], dtype=float)
    F = np.array([[0, 2, 1], [1, 2, 3], [4, 5, 6], [5, 7, 6], [0, 1, 4], [1, 5, 4],
                  [2, 6, 3], [3, 6, 7], [0, 4, 2], [2, 4, 6], [1, 3, 5], [3, 7, 5]])
    return V, F


def write_obj(path, V: np.ndarray, F: np.ndarray) -> None:
    """Write a triangle mesh as a minimal OBJ."""
    lines = [f"v {x} {y} {z}" for x, y, z in V] + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in F]
    path.write_text("\n".join(lines) + "\n")
