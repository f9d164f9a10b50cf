"""Today's industry crack, for comparison: the low-res crack subdivided and displaced along its
normals by fractal noise (NVIDIA Blast, Unreal Chaos and Houdini detail interior faces so).

Shared by the pipeline tests and ``bench/baseline_noise.py`` (which imports it from tests/, as
``bench/rig.py`` does ``blockfragments``).
"""

from __future__ import annotations

import numpy as np

from fracref.field import preset
from fracref.lowres import LowresAnimation
from fracref.refine import RefinedCrack
from fracref.surface import Surface


def subdivide(crack: RefinedCrack, target: int) -> RefinedCrack:
    """Midpoint 4-to-1 subdivision until at least ``target`` vertices; faces keep their sides,
    time and source; new vertices take the correspondence of an end of their edge's face."""
    V, F = crack.vertices, crack.faces
    fp, ft, fti, fs = crack.face_pieces, crack.face_tets, crack.face_times, crack.face_source
    while len(V) < target:
        e = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
        uniq, inv = np.unique(e, axis=0, return_inverse=True)
        mid = len(V) + inv.reshape(3, -1).T  # (F, 3): midpoints of edges 01, 12, 20
        V = np.concatenate([V, 0.5 * (V[uniq[:, 0]] + V[uniq[:, 1]])])
        a, b, c = F[:, 0], F[:, 1], F[:, 2]
        m01, m12, m20 = mid[:, 0], mid[:, 1], mid[:, 2]
        F = np.concatenate([np.stack(x, 1) for x in ((a, m01, m20), (m01, b, m12), (m20, m12, c), (m01, m12, m20))])
        fp, ft, fti, fs = (np.tile(x, (4,) + (1,) * (x.ndim - 1)) for x in (fp, ft, fti, fs))
    n = len(V)
    # Correspondence: the low-res face of one face using the vertex (barycentric: its nearest
    # point is not needed by assembly, which is all the baseline is cut with).
    source_face = np.zeros(n, dtype=np.int64)
    source_face[F.ravel()] = np.repeat(fs, 3)
    return RefinedCrack(
        vertices=V, faces=F.astype(np.int64), face_pieces=fp, face_tets=ft, face_times=fti, face_source=fs,
        vertex_source_face=source_face, vertex_source_bary=np.tile([1.0, 0.0, 0.0], (n, 1)),
        vertex_kind=np.zeros(n, dtype=np.uint8),
    )


def vertex_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Unit area-weighted vertex normals."""
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    out = np.zeros_like(V)
    for k in range(3):
        np.add.at(out, F[:, k], n)
    return out / np.maximum(np.linalg.norm(out, axis=1, keepdims=True), 1e-300)


def deviation(refined: RefinedCrack, crack) -> float:  # noqa: ANN001
    """RMS distance of refined vertices from their low-res correspondence points."""
    tri = crack.vertices[crack.faces[refined.vertex_source_face]]  # (V, 3, 3)
    p = np.einsum("vk,vkd->vd", refined.vertex_source_bary, tri)
    return float(np.sqrt(np.mean(np.sum((refined.vertices - p) ** 2, axis=1))))


def noise_crack(anim: LowresAnimation, surface: Surface, amplitude: float, target: int) -> RefinedCrack:
    """The low-res crack of ``anim`` subdivided to at least ``target`` vertices, each displaced
    along its normal by fBm noise (clay, 1/16 of E's diagonal) of RMS ``amplitude``."""
    sub = subdivide(RefinedCrack.unrefined(anim), target)
    lo, hi = surface.bounds()
    noise_field = preset("clay", scale=float(np.linalg.norm(hi - lo)) / 16, seed=1)
    s = np.asarray(noise_field.strength(np.ascontiguousarray(sub.vertices)))
    s = (s - s.mean()) / max(s.std(), 1e-12)
    displaced = sub.vertices + (amplitude * s)[:, None] * vertex_normals(sub.vertices, sub.faces)
    return RefinedCrack(**{**{k: getattr(sub, k) for k in RefinedCrack.__dataclass_fields__}, "vertices": displaced})
