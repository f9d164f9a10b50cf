"""What a low-res fracture animation looks like, measured from its arrays alone (numpy only).

The same quantities as ``/work/shared/tools/lowres_stats.py`` (pieces joined through shared
nodes in the final topology, pieces with at least 1 % of the rest volume, the volume in smaller
ones, the largest edge stretch over all frames), plus what the simulator promises about contact:
how deep any node goes below the ground and into a tet of another piece, and whether any tet
inverts. ``bench/simulate.py`` prints these; ``tests/sim`` asserts them on small runs.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ..lowres import LowresAnimation

__all__ = ["LowresStats", "lowres_stats", "node_pieces", "piece_penetration", "radial_cracks"]

_EDGES = ((0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3))
_FACES = ((1, 2, 3), (0, 3, 2), (0, 1, 3), (0, 2, 1))


@dataclass(frozen=True)
class LowresStats:
    """Measurements of one animation; lengths are fractions of the rest bounding-box diagonal."""

    tets: int
    pieces: int
    big_pieces: int
    """Pieces holding at least 1 % of the rest volume."""
    dust_volume: float
    """Fraction of the rest volume in pieces under 1 % each."""
    max_stretch: float
    """Largest edge length over its rest length, over all frames."""
    ground_penetration: float
    """Deepest a node goes below the ground plane ``y = 0``, over all frames."""
    piece_penetration: float
    """Deepest a node of one piece lies inside a tet of another (its distance to that piece's
    boundary), over all frames."""
    inverted_tets: int
    """Tets with negative volume in some frame."""

    def as_dict(self) -> dict:
        return asdict(self)


def node_pieces(tets: np.ndarray, node_count: int) -> np.ndarray:
    """Piece label of every node: connected components of the nodes through shared tets."""
    label = np.arange(node_count)
    T = np.asarray(tets, dtype=np.int64)
    while True:
        low = label[T].min(axis=1)
        new = label.copy()
        np.minimum.at(new, T.ravel(), np.repeat(low, 4))
        new = new[new]  # pointer jumping
        if np.array_equal(new, label):
            return label
        label = new


def _volumes(P: np.ndarray, T: np.ndarray) -> np.ndarray:
    a, b, c, d = (P[..., T[:, i], :] for i in range(4))
    return np.einsum("...ij,...ij->...i", np.cross(b - a, c - a), d - a) / 6.0


def _closest_on_triangles(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Distance from point ``p`` to each triangle ``(a, b, c)`` (arrays of #F × 3), exactly
    (Ericson's closest point by Voronoi regions)."""
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = np.einsum("ij,ij->i", ab, ap), np.einsum("ij,ij->i", ac, ap)
    bp = p - b
    d3, d4 = np.einsum("ij,ij->i", ab, bp), np.einsum("ij,ij->i", ac, bp)
    cp = p - c
    d5, d6 = np.einsum("ij,ij->i", ab, cp), np.einsum("ij,ij->i", ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    denom = va + vb + vc
    with np.errstate(divide="ignore", invalid="ignore"):
        v = vb / denom
        w = vc / denom
        q = a + ab * v[:, None] + ac * w[:, None]
        # Edge and vertex regions.
        t_ab = d1 / (d1 - d3)
        t_ac = d2 / (d2 - d6)
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
    cases = [
        ((d1 <= 0) & (d2 <= 0), a),
        ((d3 >= 0) & (d4 <= d3), b),
        ((d6 >= 0) & (d5 <= d6), c),
        ((vc <= 0) & (d1 >= 0) & (d3 <= 0), a + ab * t_ab[:, None]),
        ((vb <= 0) & (d2 >= 0) & (d6 <= 0), a + ac * t_ac[:, None]),
        ((va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0), b + (c - b) * t_bc[:, None]),
    ]
    out = q.copy()
    done = np.zeros(len(a), dtype=bool)
    for mask, point in cases:
        m = mask & ~done
        out[m] = point[m]
        done |= m
    return np.linalg.norm(out - p, axis=1)


def piece_penetration(anim: LowresAnimation, frames: np.ndarray | None = None) -> float:
    """Deepest a node of one piece lies strictly inside a tet of another piece, over the given
    frames (default all), as the node's exact distance to that piece's boundary surface, in
    mesh units. Pieces are those of the final topology (nodes joined through shared tets)."""
    T = np.asarray(anim.tets, dtype=np.int64)
    n = anim.node_count
    label = node_pieces(T, n)
    tet_piece = label[T[:, 0]]
    if len(np.unique(tet_piece)) < 2:
        return 0.0
    # Boundary triangles of the final topology, with their piece.
    F = np.concatenate([T[:, f] for f in _FACES])
    key = np.sort(F, axis=1)
    _, inv, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    boundary = F[counts[inv.ravel()] == 1]
    b_piece = label[boundary[:, 0]]
    on_surface = np.zeros(n, dtype=bool)
    on_surface[boundary.ravel()] = True
    surf_nodes = np.nonzero(on_surface)[0]
    deepest = 0.0
    index = range(anim.frame_count) if frames is None else frames
    for k in index:
        X = anim.frames[k]
        P = X[T]  # (M, 4, 3)
        lo, hi = P.min(axis=1), P.max(axis=1)
        cell = float((hi - lo).max()) or 1.0
        origin = X.min(axis=0)
        tlo = np.floor((lo - origin) / cell).astype(np.int64)
        dims = np.floor((X.max(axis=0) - origin) / cell).astype(np.int64) + 2

        def keyof(c: np.ndarray) -> np.ndarray:
            return (c[..., 0] * dims[1] + c[..., 1]) * dims[2] + c[..., 2]

        # Every tet in the (up to) 8 cells its box covers (the cell is at least its extent).
        thi = np.floor((hi - origin) / cell).astype(np.int64)
        keys, owners = [], []
        for off in np.array(np.meshgrid([0, 1], [0, 1], [0, 1], indexing="ij")).reshape(3, -1).T:
            c = tlo + off
            ok = np.all(c <= thi, axis=1)
            keys.append(keyof(c[ok]))
            owners.append(np.nonzero(ok)[0])
        keys, owners = np.concatenate(keys), np.concatenate(owners)
        order = np.argsort(keys, kind="stable")
        keys, owners = keys[order], owners[order]
        q = X[surf_nodes]
        qk = keyof(np.floor((q - origin) / cell).astype(np.int64))
        start, stop = np.searchsorted(keys, qk, "left"), np.searchsorted(keys, qk, "right")
        count = stop - start
        if count.sum() == 0:
            continue
        node_i = np.repeat(np.arange(len(q)), count)
        offsets = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
        tet_i = owners[np.repeat(start, count) + offsets]
        node = surf_nodes[node_i]
        keep = tet_piece[tet_i] != label[node]
        node, tet_i = node[keep], tet_i[keep]
        if len(node) == 0:
            continue
        p = X[node]
        a, b, c, d = (P[tet_i, j] for j in range(4))
        m = np.stack([b - a, c - a, d - a], axis=-1)
        det = np.linalg.det(m)
        ok = np.abs(det) > 1e-30
        node, tet_i, p, a, m = node[ok], tet_i[ok], p[ok], a[ok], m[ok]
        if len(node) == 0:
            continue
        bary = np.linalg.solve(m, (p - a)[..., None])[..., 0]
        inside = np.all(bary > 1e-9, axis=1) & (bary.sum(axis=1) < 1.0 - 1e-9)
        for i, t in zip(node[inside], tet_i[inside]):
            tri = boundary[b_piece == tet_piece[t]]
            dist = _closest_on_triangles(X[i], X[tri[:, 0]], X[tri[:, 1]], X[tri[:, 2]])
            deepest = max(deepest, float(dist.min()))
    return deepest


def radial_cracks(anim: LowresAnimation, min_faces: int = 3) -> int:
    """Radial cracks of a squashed object: groups (joined through shared edges) of at least
    ``min_faces`` separated faces whose rest normal is horizontal and across the radius from the
    vertical axis through the object's centre (``|n · r̂| < 0.5``, ``|n_y| < 0.5``)."""
    if anim.crack_tets is None or len(anim.crack_tets) == 0:
        return 0
    origin = anim.node_origin if anim.node_origin is not None else np.arange(anim.node_count)
    T = np.asarray(origin)[np.asarray(anim.tets, dtype=np.int64)]
    P = np.asarray(anim.rest_positions)
    # Rest positions by rest vertex.
    R = np.zeros((int(T.max()) + 1, 3))
    R[T.ravel()] = P[np.asarray(anim.tets).ravel()]
    pairs = np.asarray(anim.crack_tets, dtype=np.int64)
    faces = []
    for ta, tb in pairs:
        shared = np.intersect1d(T[ta], T[tb])
        if len(shared) == 3:
            faces.append(shared)
    if not faces:
        return 0
    Fc = np.array(faces)
    centre = 0.5 * (R.min(axis=0) + R.max(axis=0))
    p = R[Fc]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    r = p.mean(axis=1) - centre
    r[:, 1] = 0.0
    r /= np.maximum(np.linalg.norm(r, axis=1, keepdims=True), 1e-300)
    radial = (np.abs(np.einsum("ij,ij->i", n, r)) < 0.5) & (np.abs(n[:, 1]) < 0.5)
    Fr = Fc[radial]
    if len(Fr) == 0:
        return 0
    # Group through shared edges.
    parent = np.arange(len(Fr))

    def find(x: int) -> int:
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    edge_owner: dict[tuple[int, int], int] = {}
    for i, f in enumerate(Fr):
        for e in ((f[0], f[1]), (f[1], f[2]), (f[0], f[2])):
            e = (min(e), max(e))
            if e in edge_owner:
                ra, rb = find(i), find(edge_owner[e])
                parent[max(ra, rb)] = min(ra, rb)
            else:
                edge_owner[e] = i
    roots = np.array([find(i) for i in range(len(Fr))])
    return int((np.bincount(roots) >= min_faces).sum())


def lowres_stats(anim: LowresAnimation, *, penetration: bool = True) -> LowresStats:
    """Measure ``anim`` (see :class:`LowresStats`). ``penetration=False`` skips the (slower)
    inter-piece check and reports 0 for it."""
    P = np.asarray(anim.rest_positions, dtype=np.float64)
    T = np.asarray(anim.tets, dtype=np.int64)
    X = np.asarray(anim.frames, dtype=np.float64)
    diag = float(np.linalg.norm(P.max(axis=0) - P.min(axis=0))) or 1.0
    label = node_pieces(T, len(P))
    tet_piece = np.unique(label[T[:, 0]], return_inverse=True)[1].ravel()
    vol = np.abs(_volumes(P, T))
    pv = np.bincount(tet_piece, weights=vol)
    total = pv.sum()
    big = pv >= 0.01 * total
    E = np.unique(np.sort(np.concatenate([T[:, list(e)] for e in _EDGES]), axis=1), axis=0)
    rest = np.linalg.norm(P[E[:, 0]] - P[E[:, 1]], axis=1)
    stretch = max(float((np.linalg.norm(X[k][E[:, 0]] - X[k][E[:, 1]], axis=1) / rest).max()) for k in range(len(X)))
    inverted = int((_volumes(X, T) <= 0).any(axis=0).sum())
    ground = max(0.0, -float(X[..., 1].min())) / diag
    pen = piece_penetration(anim) / diag if penetration else 0.0
    return LowresStats(
        tets=len(T),
        pieces=len(pv),
        big_pieces=int(big.sum()),
        dust_volume=float(pv[~big].sum() / total),
        max_stretch=stretch,
        ground_penetration=ground,
        piece_penetration=pen,
        inverted_tets=inverted,
    )
