"""Texture coordinates of exported fragments: E's UVs on exterior faces, a box projection in
material space on fracture faces (and on exterior faces when E has none)."""

from __future__ import annotations

import numpy as np

from ..assemble import Fragments

__all__ = ["box_projection", "corner_st"]


def box_projection(corners: np.ndarray, lo: np.ndarray, size: float) -> np.ndarray:
    """(m, 3, 2) UVs of triangles ``corners`` (m, 3, 3): each face projected along the axis its
    normal is closest to, onto the other two axes (in increasing order), scaled so the object's
    largest side (``size``, from ``lo``) spans [0, 1]. One scale for all fragments keeps the
    texture continuous across them."""
    n = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    axis = np.argmax(np.abs(n), axis=1)
    keep = np.array([[1, 2], [0, 2], [0, 1]])[axis]  # (m, 2)
    q = (corners - lo) / size
    return np.take_along_axis(q, keep[:, None, :].repeat(3, axis=1), axis=2)


def corner_st(fragments: Fragments) -> list[np.ndarray]:
    """Per fragment, (m, 3, 2) float64 UVs at the face corners (see the module docstring)."""
    allv = [np.asarray(f.vertices) for f in fragments if len(f.vertices)]
    if not allv:
        return [np.zeros((len(f.faces), 3, 2)) for f in fragments]
    v = np.concatenate(allv)
    lo = v.min(axis=0)
    size = float(np.max(v.max(axis=0) - lo)) or 1.0
    out = []
    for f in fragments:
        corners = np.asarray(f.vertices)[np.asarray(f.faces)]
        uv = box_projection(corners, lo, size)
        if f.corner_uv is not None:
            given = np.asarray(f.corner_uv, dtype=np.float64)
            use = (np.asarray(f.face_kind) == 0) & np.all(np.isfinite(given), axis=(1, 2))
            uv[use] = given[use]
        out.append(uv)
    return out
