"""Built-in procedural shapes, generated in code: ``builtin:pot``, ``builtin:branch``,
``builtin:jello``, ``builtin:clay``, ``builtin:rock``.

Each is a closed, outward, manifold triangle surface of tens of thousands of triangles, in
metres, resting with its lowest point at ``y = 0`` (y is up), so it can serve both as the shape
the simulator meshes and as the detailed exterior surface E. The shapes are deterministic: the
noise that makes the rock and the clay lumpy comes from fixed seeds, and each shape is built
once per process (its arrays are read-only).

- ``rock``: a sphere displaced along its radius by fractal noise (a star-shaped surface, so it
  cannot self-intersect).
- ``clay``: a ball with a few broad lumps, the same construction.
- ``jello``: a rounded box (a superellipsoid), 0.36 × 0.16 × 0.24 m.
- ``pot``: a hollow vase, a closed profile curve revolved about the y axis.
- ``branch``: a bent, tapering limb with a fork, the zero set of a smooth union of tapered
  tubes, extracted by marching tetrahedra on a Kuhn grid (always closed and manifold).
"""

from __future__ import annotations

from collections.abc import Callable
from functools import lru_cache

import numpy as np

from .surface import BUILTINS, Surface

__all__ = ["SHAPES", "icosphere", "rock", "clay", "jello", "pot", "branch"]


def icosphere(level: int) -> tuple[np.ndarray, np.ndarray]:
    """The unit icosphere subdivided ``level`` times: ``V`` (#V × 3), ``F`` (20·4^level × 3)."""
    t = (1.0 + 5.0**0.5) / 2.0
    V = np.array(
        [[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t],
         [0, -1, -t], [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]],
        dtype=np.float64,
    )  # fmt: skip
    F = np.array(
        [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4],
         [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8],
         [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]],
        dtype=np.int64,
    )  # fmt: skip
    for _ in range(level):
        edges = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
        key = np.sort(edges, axis=1)
        uniq, inverse = np.unique(key, axis=0, return_inverse=True)
        mids = len(V) + inverse.reshape(3, -1)
        V = np.concatenate([V, 0.5 * (V[uniq[:, 0]] + V[uniq[:, 1]])])
        ab, bc, ca = mids
        a, b, c = F.T
        F = np.concatenate(
            [np.stack(x, axis=1) for x in ((a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca))]
        )
    V = V / np.linalg.norm(V, axis=1, keepdims=True)
    return V, F


def _waves(seed: int, count: int, freq: tuple[float, float], falloff: float) -> Callable[[np.ndarray], np.ndarray]:
    """A smooth random function on directions: a sum of plane waves with random directions,
    frequencies (log-uniform in ``freq``), phases, and amplitudes ``∝ frequency^-falloff``."""
    rng = np.random.default_rng(seed)
    dirs = rng.normal(size=(count, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    f = np.exp(rng.uniform(np.log(freq[0]), np.log(freq[1]), size=count))
    phase = rng.uniform(0, 2 * np.pi, size=count)
    amp = f**-falloff
    amp /= amp.sum()

    def field(d: np.ndarray) -> np.ndarray:
        return np.cos(d @ (dirs * f[:, None]).T + phase) @ amp

    return field


def _on_ground(V: np.ndarray) -> np.ndarray:
    """Centre in x and z, and put the lowest point at y = 0."""
    V = V.copy()
    V[:, [0, 2]] -= 0.5 * (V[:, [0, 2]].min(axis=0) + V[:, [0, 2]].max(axis=0))
    V[:, 1] -= V[:, 1].min()
    return V


def _star(level: int, radius: Callable[[np.ndarray], np.ndarray], name: str) -> Surface:
    D, F = icosphere(level)
    V = D * radius(D)[:, None]
    return Surface.from_arrays(_on_ground(V), F, name=name)


@lru_cache(maxsize=None)
def rock() -> Surface:
    """A displaced sphere about 0.3 m across (20,480 triangles)."""
    noise = _waves(11, 160, (1.5, 14.0), 1.0)
    return _star(5, lambda d: 0.15 * (1.0 + 0.55 * noise(d)), "builtin:rock")


@lru_cache(maxsize=None)
def clay() -> Surface:
    """A lumpy ball about 0.24 m across (20,480 triangles)."""
    noise = _waves(23, 24, (1.0, 3.5), 0.5)
    return _star(5, lambda d: 0.12 * (1.0 + 0.35 * noise(d)), "builtin:clay")


@lru_cache(maxsize=None)
def jello() -> Surface:
    """A rounded box 0.36 × 0.16 × 0.24 m: the superellipsoid ``Σ |x_i / a_i|^6 = 1``."""
    half = np.array([0.18, 0.08, 0.12])
    p = 6.0
    # Project a finely subdivided cube sphere radially onto the superellipsoid.
    return _star(5, lambda d: (np.abs(d / half) ** p).sum(axis=1) ** (-1.0 / p), "builtin:jello")


@lru_cache(maxsize=None)
def pot(segments: int = 160) -> Surface:
    """A hollow vase 0.4 m tall: a closed profile (outer wall, rim, inner wall) revolved about y.

    The profile runs from the centre of the outer bottom, out and up the outer wall, over the
    rounded rim and down the inner wall to the centre of the inner floor; its two ends lie on
    the axis, where the revolved surface closes in a pole.
    """
    s = np.linspace(0.0, 1.0, 90)
    height, floor, wall = 0.40, 0.03, 0.022
    outer_r = 0.085 + 0.06 * np.sin(np.pi * (0.15 + 0.85 * s)) ** 1.5 - 0.02 * s
    outer_r = outer_r + 0.03 * np.maximum(s - 0.85, 0.0) / 0.15  # flared lip
    bottom = np.stack([np.linspace(0.0, outer_r[0], 14)[1:-1], np.zeros(12)], axis=1)
    outer = np.stack([outer_r, s * height], axis=1)
    rim_c = np.array([outer_r[-1] - wall / 2, height])
    ang = np.linspace(0.0, np.pi, 12)[1:-1]
    rim = np.stack([rim_c[0] + wall / 2 * np.cos(ang), rim_c[1] + wall / 2 * np.sin(ang)], axis=1)
    inner = np.stack([outer_r[::-1] - wall, (floor + (height - floor) * s)[::-1]], axis=1)
    inner_floor = np.stack([np.linspace(inner[-1, 0], 0.0, 14)[1:-1], np.full(12, floor)], axis=1)
    profile = np.concatenate([bottom, outer, rim, inner, inner_floor])  # (r, y), both poles excluded
    poles = np.array([[0.0, 0.0], [0.0, floor]])
    theta = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    m = len(profile)
    r, y = profile[:, 0], profile[:, 1]
    ring = np.stack(
        [r[:, None] * np.cos(theta)[None, :], np.broadcast_to(y[:, None], (m, segments)),
         r[:, None] * np.sin(theta)[None, :]], axis=-1,
    ).reshape(-1, 3)  # fmt: skip
    V = np.concatenate([ring, [[0.0, poles[0, 1], 0.0], [0.0, poles[1, 1], 0.0]]])
    south, north = m * segments, m * segments + 1
    idx = np.arange(m * segments).reshape(m, segments)
    nxt = np.roll(idx, -1, axis=1)
    a, b, c, d = idx[:-1], nxt[:-1], idx[1:], nxt[1:]
    quads = np.concatenate([np.stack([a, c, b], -1).reshape(-1, 3), np.stack([b, c, d], -1).reshape(-1, 3)])
    cap0 = np.stack([np.full(segments, south), idx[0], nxt[0]], -1)
    cap1 = np.stack([np.full(segments, north), nxt[-1], idx[-1]], -1)
    F = np.concatenate([quads, cap0, cap1]).astype(np.int64)
    return _outward(Surface.from_arrays(_on_ground(V), F, name="builtin:pot"))


def _outward(s: Surface) -> Surface:
    if s.volume() < 0:
        return Surface.from_arrays(s.vertices, s.faces[:, ::-1].copy(), name=s.name)
    return s


def _tube_distance(p: np.ndarray, curve: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """Signed distance-like value to a tapered tube along the polyline ``curve`` (#C × 3) whose
    radius is ``radius`` (#C) at its points."""
    best = np.full(len(p), np.inf)
    for i in range(len(curve) - 1):
        a, b = curve[i], curve[i + 1]
        ab = b - a
        t = np.clip((p - a) @ ab / (ab @ ab), 0.0, 1.0)
        closest = a + t[:, None] * ab
        r = radius[i] + t * (radius[i + 1] - radius[i])
        best = np.minimum(best, np.linalg.norm(p - closest, axis=1) - r)
    return best


def _smooth_min(a: np.ndarray, b: np.ndarray, k: float) -> np.ndarray:
    h = np.clip(0.5 + 0.5 * (b - a) / k, 0.0, 1.0)
    return b + (a - b) * h - k * h * (1.0 - h)


def _marching_tets(values: np.ndarray, origin: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """The zero set of grid samples (negative inside) as a closed triangle mesh, by marching
    tetrahedra on the Kuhn subdivision of each cube. Vertices are shared through the grid edge
    they lie on, so the mesh is manifold; no sample may be exactly zero."""
    nx, ny, nz = (s - 1 for s in values.shape)
    flat = values.ravel()  # index i*ny1*nz1 + j*nz1 + k
    ny1, nz1 = ny + 1, nz + 1
    ii, jj, kk = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij")
    base = (ii * ny1 * nz1 + jj * nz1 + kk).ravel()
    step = np.array([ny1 * nz1, nz1, 1])
    perms = [(0, 1, 2), (0, 2, 1), (1, 0, 2), (1, 2, 0), (2, 0, 1), (2, 1, 0)]
    tets = []
    for perm in perms:
        c = [base]
        acc = base
        for axis in perm:
            acc = acc + step[axis]
            c.append(acc)
        tets.append(np.stack(c, axis=1))
    T = np.concatenate(tets)
    inside = flat[T] < 0
    count = inside.sum(axis=1)
    T, inside, count = T[(count > 0) & (count < 4)], inside[(count > 0) & (count < 4)], count[(count > 0) & (count < 4)]

    def grid_pos(idx: np.ndarray) -> np.ndarray:
        i = idx // (ny1 * nz1)
        j = (idx // nz1) % ny1
        k = idx % nz1
        return origin + h * np.stack([i, j, k], axis=-1).astype(np.float64)

    edges_a, edges_b, tri_tet = [], [], []
    # Order each tet's corners inside-first so the cases reduce to one (1 in) and two (2 in).
    order = np.argsort(~inside, axis=1, kind="stable")
    S = np.take_along_axis(T, order, axis=1)
    one, two, three = count == 1, count == 2, count == 3
    for mask, tris in (
        (one, [((0, 1), (0, 2), (0, 3))]),
        (three, [((0, 3), (1, 3), (2, 3))]),
        (two, [((0, 2), (0, 3), (1, 3)), ((0, 2), (1, 3), (1, 2))]),
    ):
        for tri in tris:
            for e in tri:
                edges_a.append(S[mask][:, e[0]])
                edges_b.append(S[mask][:, e[1]])
            tri_tet.append(np.nonzero(mask)[0])
    # Build triangles (three edges each) and dedupe edge vertices.
    tri_edges_a, tri_edges_b = [], []
    for t in range(len(tri_tet)):
        tri_edges_a.append(np.stack(edges_a[3 * t : 3 * t + 3], axis=1))
        tri_edges_b.append(np.stack(edges_b[3 * t : 3 * t + 3], axis=1))
    A = np.concatenate(tri_edges_a)
    B = np.concatenate(tri_edges_b)
    tet_of = np.concatenate(tri_tet)
    key = np.stack([np.minimum(A, B), np.maximum(A, B)], axis=-1).reshape(-1, 2)
    uniq, inverse = np.unique(key, axis=0, return_inverse=True)
    va, vb = flat[uniq[:, 0]], flat[uniq[:, 1]]
    w = va / (va - vb)
    V = grid_pos(uniq[:, 0]) + w[:, None] * (grid_pos(uniq[:, 1]) - grid_pos(uniq[:, 0]))
    F = inverse.reshape(-1, 3)
    # Orient each triangle so its normal points from the tet's inside corners to the outside.
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    Tt = T[tet_of]
    inside_t = inside[tet_of]
    cin = (grid_pos(Tt) * inside_t[..., None]).sum(1) / inside_t.sum(1, keepdims=True)
    cout = (grid_pos(Tt) * ~inside_t[..., None]).sum(1) / (~inside_t).sum(1, keepdims=True)
    flip = np.einsum("ij,ij->i", n, cout - cin) < 0
    F[flip] = F[flip][:, ::-1]
    return V, F.astype(np.int64)


@lru_cache(maxsize=None)
def branch(cell: float = 0.0065) -> Surface:
    """A bent, tapering limb 0.8 m long with a fork, about 43,000 triangles."""
    s = np.linspace(0.0, 1.0, 24)[:, None]
    main = np.concatenate([0.8 * s, 0.12 * np.sin(np.pi * s * 0.9), 0.05 * np.sin(2.0 * np.pi * s)], axis=1)
    main_r = 0.042 - 0.022 * s[:, 0]
    fork_start = main[11]
    u = np.linspace(0.0, 1.0, 14)[:, None]
    fork = fork_start + np.concatenate([0.32 * u, 0.16 * u + 0.05 * u**2, -0.14 * u], axis=1)
    fork_r = main_r[11] * 0.62 - 0.012 * u[:, 0]
    lo = np.minimum(main.min(0), fork.min(0)) - 0.06
    hi = np.maximum(main.max(0), fork.max(0)) + 0.06
    n = np.ceil((hi - lo) / cell).astype(int)
    axes = [lo[k] + cell * np.arange(n[k] + 1) for k in range(3)]
    P = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    d = _smooth_min(_tube_distance(P, main, main_r), _tube_distance(P, fork, fork_r), 0.015)
    # Keep samples off zero so every surface vertex lies strictly inside a grid edge.
    d = np.where(np.abs(d) < 1e-3 * cell, np.where(d < 0, -1e-3 * cell, 1e-3 * cell), d)
    V, F = _marching_tets(d.reshape(n[0] + 1, n[1] + 1, n[2] + 1), lo, cell)
    return _outward(Surface.from_arrays(_on_ground(V), F, name="builtin:branch"))


SHAPES: dict[str, Callable[[], Surface]] = {
    "pot": pot,
    "branch": branch,
    "jello": jello,
    "clay": clay,
    "rock": rock,
}
"""The built-in shapes by name (registered in :data:`fracref.surface.BUILTINS`)."""

BUILTINS.update(SHAPES)
