"""Procedural inputs for the assembly tests: surfaces, crack networks, enclosing low-res blocks."""

from __future__ import annotations

import numpy as np
import trimesh

from fracref.lowres import LowresAnimation, split_block
from fracref.refine import RefinedCrack
from fracref.surface import Surface


def sphere(radius: float = 0.4, centre=(1.0, 0.5, 0.5), subdivisions: int = 2, uv: bool = True) -> Surface:  # noqa: ANN001
    """An icosphere, with per-corner UVs = (x, y) so interpolation can be checked exactly."""
    m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    V = np.asarray(m.vertices) + np.asarray(centre, dtype=float)
    F = np.asarray(m.faces, dtype=np.int64)
    corner_uv = V[F][:, :, :2].copy() if uv else None
    return Surface.from_arrays(V, F, corner_uv=corner_uv, name="icosphere")


def torus(centre=(1.0, 0.5, 0.5)) -> Surface:  # noqa: ANN001
    m = trimesh.creation.torus(major_radius=0.3, minor_radius=0.12, major_sections=24, minor_sections=10)
    return Surface.from_arrays(np.asarray(m.vertices) + np.asarray(centre), np.asarray(m.faces, dtype=np.int64), name="torus")


def box(lo=(0.6, 0.2, 0.2), hi=(1.4, 0.8, 0.8)) -> Surface:  # noqa: ANN001
    m = trimesh.creation.box(bounds=[lo, hi])
    m = m.subdivide().subdivide()
    return Surface.from_arrays(np.asarray(m.vertices), np.asarray(m.faces, dtype=np.int64), name="box")


def crack(V, F, pieces) -> RefinedCrack:  # noqa: ANN001
    """A RefinedCrack built directly from arrays (every face its own source)."""
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    n, m = len(V), len(F)
    return RefinedCrack.from_dict(
        {
            "vertices": V,
            "faces": F,
            "face_pieces": np.asarray(pieces, dtype=np.int64).reshape(m, 2),
            "face_tets": np.zeros((m, 2), dtype=np.int64),
            "face_times": np.zeros(m),
            "face_source": np.arange(m, dtype=np.int64),
            "vertex_source_face": np.zeros(n, dtype=np.int64),
            "vertex_source_bary": np.tile([1.0, 0.0, 0.0], (n, 1)),
            "vertex_kind": np.zeros(n, dtype=np.uint8),
        }
    )


def sheet(n: int, m: int, fn, pieces, shared_axis: bool = False):  # noqa: ANN001, ANN201
    """Grid sheet x = fn(s, t) for s, t ∈ [0, 1]; normal ∂s × ∂t; returns (V, F, pieces)."""
    s, t = np.meshgrid(np.linspace(0, 1, n + 1), np.linspace(0, 1, m + 1), indexing="ij")
    V = np.stack([fn(a, b) for a, b in zip(s.ravel(), t.ravel())])
    idx = np.arange((n + 1) * (m + 1)).reshape(n + 1, m + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    F = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return V, F, np.tile(pieces, (len(F), 1))


def plane_crack(point, normal, half: float = 1.5, n: int = 4, pieces=(0, 1)) -> RefinedCrack:  # noqa: ANN001
    normal = np.asarray(normal, dtype=float) / np.linalg.norm(normal)
    helper = np.array([1.0, 0, 0]) if abs(normal[0]) < 0.9 else np.array([0, 1.0, 0])
    u = np.cross(helper, normal)
    u /= np.linalg.norm(u)
    w = np.cross(normal, u)
    p = np.asarray(point, dtype=float)
    V, F, P = sheet(n, n, lambda s, t: p + (2 * s - 1) * half * u + (2 * t - 1) * half * w, pieces)
    return crack(V, F, P)


def junction_crack(k: int, centre=(1.0, 0.5, 0.5), r: float = 1.5, n: int = 4, phase: float = 0.1) -> RefinedCrack:  # noqa: ANN001
    """k half-planes around a vertical axis through ``centre`` (the axis vertices shared); the
    sector after sheet i (by increasing angle) is piece i."""
    c = np.asarray(centre, dtype=float)
    ts = np.linspace(0.0, 1.0, n + 1)
    up = np.array([0.0, 0.0, 1.0])
    V = [np.stack([c + (2 * t - 1) * r * up for t in ts])]
    F, P = [], []
    base = n + 1
    for i in range(k):
        a = 2 * np.pi * i / k + phase
        d = np.array([np.cos(a), np.sin(a), 0.0])
        V.append(np.stack([c + s * r * d + (2 * t - 1) * r * up for s in ts[1:] for t in ts]))

        def vid(si: int, tj: int, base: int = base) -> int:
            return tj if si == 0 else base + (si - 1) * (n + 1) + tj

        for si in range(n):
            for tj in range(n):
                q = (vid(si, tj), vid(si + 1, tj), vid(si + 1, tj + 1), vid(si, tj + 1))
                # ∂s × ∂t = d × z points to decreasing angle: the front is sector i − 1.
                F += [(q[0], q[1], q[2]), (q[0], q[2], q[3])]
                P += [(i, (i - 1) % k)] * 2
        base += n * (n + 1)
    return crack(np.concatenate(V), np.array(F), np.array(P))


def single_piece_block() -> LowresAnimation:
    """A low-res block (the cage) around the test shapes, all one piece (no crack)."""
    return split_block((4, 2, 2), spacing=0.5, label=lambda c: np.zeros(len(c), dtype=np.int64))


def enclosing_block(surface: Surface) -> LowresAnimation:
    """One Kuhn-subdivided cube around ``surface``, one piece."""
    lo, hi = surface.bounds()
    size = float((hi - lo).max()) * 1.2
    base = split_block((1, 1, 1), spacing=size, label=lambda c: np.zeros(len(c), dtype=np.int64), frames=2)
    shift = (lo + hi) / 2 - size / 2
    return LowresAnimation.from_arrays(base.rest_positions + shift, base.tets, base.times, base.frames + shift)
