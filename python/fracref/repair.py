"""Repair of the surfaces artists have: open, non-manifold, inconsistently wound, self-intersecting.

:func:`repair_mesh` turns a triangle soup into a closed, outward, manifold surface without
self-intersections, touching only what is broken:

1. vertices closer than a tolerance are merged, faces that become degenerate or duplicated go;
2. vertices and edges joining sheets are split: every vertex gets one copy per fan of faces
   joined across two-face edges, and a copy is pulled a hair (10⁻⁶ of its fan's size) into its
   own fan so the sheets no longer touch;
3. faces are wound consistently per connected part;
4. holes are filled with a minimal-area triangulation of each boundary loop (fill faces are
   marked);
5. each closed shell is turned outward (inward when it is a cavity inside another shell);
6. self-intersections: a shell that crosses itself has the crossing faces and their neighbours
   cut out and the holes re-filled (the crossings of real meshes are local fold-overs, a fraction
   of an edge across); shells that overlap one another are united exactly by manifold3d's
   Boolean union, which keeps every vertex where it was and adds the intersection curves.

Every step is deterministic. Each source face of the output is known (``origin``: the input
face, or -1 for a fill face), so per-corner attributes follow.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import _core
from .errors import InputError

__all__ = ["RepairResult", "repair_mesh"]


@dataclass
class RepairResult:
    """What :func:`repair_mesh` made."""

    vertices: np.ndarray
    faces: np.ndarray
    origin: np.ndarray
    """(m,) the input face each output face lies in, or -1 for a face that fills a hole."""
    notes: list[str] = field(default_factory=list)
    """One line per kind of repair done."""


def _components(n: int, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    g = coo_matrix((np.ones(len(a)), (a, b)), shape=(n, n))
    _, labels = connected_components(g, directed=False)
    return labels


def _edges(F: np.ndarray):  # noqa: ANN202
    """Half-edges of ``F``: (face, corner, tail, head, undirected edge id, edge count)."""
    m = len(F)
    tail = F.reshape(-1)
    head = F[:, [1, 2, 0]].reshape(-1)
    face = np.repeat(np.arange(m), 3)
    corner = np.tile(np.arange(3), m)
    n = int(F.max()) + 1 if m else 1
    key = np.minimum(tail, head) * n + np.maximum(tail, head)
    _, eid, count = np.unique(key, return_inverse=True, return_counts=True)
    eid = eid.reshape(-1)
    return face, corner, tail, head, eid, count


def _manifold_pairs(F: np.ndarray):  # noqa: ANN202
    """Pairs of half-edges (rows into :func:`_edges`) on edges with exactly two faces."""
    face, corner, tail, head, eid, count = _edges(F)
    two = np.flatnonzero(count[eid] == 2)
    order = two[np.argsort(eid[two], kind="stable")]
    return order[0::2], order[1::2], (face, corner, tail, head, eid, count)


def _split_nonmanifold(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray, int, int]:
    """One vertex copy per fan; returns (V, F, vertices split, edges with three or more faces)."""
    h1, h2, (face, corner, tail, head, eid, count) = _manifold_pairs(F)
    m = len(F)
    # corner id = 3 f + c holds vertex F[f, c]; half-edge row r = 3 f + c goes tail F[f,c] → head F[f,c+1].
    nxt = lambda r: 3 * (r // 3) + (r % 3 + 1) % 3  # noqa: E731
    same = tail[h1] == tail[h2]
    # The corner of h1's tail meets h2's corner at that vertex, and likewise for h1's head.
    a = np.r_[h1, nxt(h1)]
    b = np.r_[np.where(same, h2, nxt(h2)), np.where(same, nxt(h2), h2)]
    labels = _components(3 * m, a, b)
    old = F.reshape(-1)
    uniq, first, new = np.unique(labels, return_index=True, return_inverse=True)
    owner = old[first]
    V2 = V[owner].copy()
    F2 = new.reshape(-1, 3)
    copies = np.bincount(owner, minlength=len(V))
    split = np.flatnonzero(copies > 1)
    if len(split):
        # Pull each copy of a split vertex a hair into its own fan so the sheets no longer touch.
        moving = np.flatnonzero(copies[owner] > 1)
        centre = np.zeros((len(V2), 3))
        weight = np.zeros(len(V2))
        cent = V[F].mean(axis=1)
        np.add.at(centre, F2.reshape(-1), np.repeat(cent, 3, axis=0))
        np.add.at(weight, F2.reshape(-1), 1.0)
        target = centre[moving] / weight[moving, None]
        V2[moving] += 1e-6 * (target - V2[moving])
    return V2, F2, int(len(split)), int((count > 2).sum())


def _orient(F: np.ndarray) -> tuple[np.ndarray, int]:
    """Flip faces so neighbours agree, per connected part; returns (F, faces flipped)."""
    h1, h2, (face, _, tail, _, _, _) = _manifold_pairs(F)
    m = len(F)
    f1, f2 = face[h1], face[h2]
    parity = (tail[h1] == tail[h2]).astype(np.int8)  # 1: same direction, must differ in flip
    from scipy.sparse import coo_matrix

    adj = coo_matrix((np.r_[parity, parity] + 1, (np.r_[f1, f2], np.r_[f2, f1])), shape=(m, m)).tocsr()
    flip = np.full(m, -1, dtype=np.int8)
    indptr, indices, data = adj.indptr, adj.indices, adj.data
    for seed in range(m):
        if flip[seed] >= 0:
            continue
        flip[seed] = 0
        stack = [seed]
        while stack:
            f = stack.pop()
            for k in range(indptr[f], indptr[f + 1]):
                g = indices[k]
                want = flip[f] ^ (data[k] - 1)
                if flip[g] < 0:
                    flip[g] = want
                    stack.append(g)
    F = F.copy()
    F[flip == 1] = F[flip == 1][:, ::-1]
    return F, int((flip == 1).sum())


def _boundary_loops(F: np.ndarray) -> list[np.ndarray]:
    """Boundary loops (vertex sequences along the boundary half-edges) of a manifold mesh."""
    face, _, tail, head, eid, count = _edges(F)
    b = np.flatnonzero(count[eid] == 1)
    succ = dict(zip(tail[b].tolist(), head[b].tolist()))
    loops, seen = [], set()
    for start in sorted(succ):
        if start in seen:
            continue
        loop = [start]
        seen.add(start)
        v = succ[start]
        while v != start:
            if v in seen or v not in succ:
                raise InputError("a boundary of the surface does not close into a loop; cannot fill it")
            loop.append(v)
            seen.add(v)
            v = succ[v]
        loops.append(np.array(loop, dtype=np.int64))
    return loops


def _fill_loop(V: np.ndarray, loop: np.ndarray, edges: set[tuple[int, int]]) -> np.ndarray:
    """Minimal-area triangulation of a boundary loop (faces wound against the boundary) that
    adds no edge the mesh already has (``edges``: undirected vertex pairs)."""
    n = len(loop)
    P = V[loop]
    if n < 3:
        return np.zeros((0, 3), dtype=np.int64)
    if n > 300:
        # Too large for the cubic dynamic programme: a fan around a new centre vertex is added by the caller.
        raise ValueError
    scale = float(np.ptp(P, axis=0).max()) ** 2
    cost = np.zeros((n, n))
    best = np.zeros((n, n), dtype=np.int64)
    for gap in range(2, n):
        for i in range(0, n - gap):
            j = i + gap
            k = np.arange(i + 1, j)
            area = 0.5 * np.linalg.norm(np.cross(P[k] - P[i], P[j] - P[i]), axis=1)
            area = np.where(area > 1e-10 * scale, area, area + 1e3 * scale)  # avoid slivers
            total = cost[i, k] + cost[k, j] + area
            t = int(np.argmin(total))
            cost[i, j] = total[t]
            a, b = int(loop[i]), int(loop[j])
            if gap < n - 1 and (min(a, b), max(a, b)) in edges:
                cost[i, j] += 1e9 * scale  # a diagonal that exists elsewhere would make the edge non-manifold
            best[i, j] = k[t]
    tris = []
    stack = [(0, n - 1)]
    while stack:
        i, j = stack.pop()
        if j - i < 2:
            continue
        k = best[i, j]
        tris.append((loop[j], loop[k], loop[i]))  # reversed: the loop runs along the boundary
        stack += [(i, k), (k, j)]
    return np.array(tris, dtype=np.int64)


def _fill_holes(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
    """Append fill faces (and centre vertices of very large holes); returns (V, fill faces, holes)."""
    loops = _boundary_loops(F)
    extra_v, fills = [], []
    pairs = np.sort(F[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    edges = set(zip(pairs[:, 0].tolist(), pairs[:, 1].tolist())) if loops else set()
    nv = len(V)
    for loop in loops:
        try:
            tris = _fill_loop(V, loop, edges)
        except ValueError:
            c = nv + len(extra_v)
            extra_v.append(V[loop].mean(axis=0))
            tris = np.stack([np.roll(loop, -1), loop, np.full(len(loop), c)], axis=1)
        fills.append(tris)
    V2 = np.vstack([V] + [np.array(extra_v)]) if extra_v else V
    fill = np.vstack(fills) if fills else np.zeros((0, 3), dtype=np.int64)
    return V2, fill, len(loops)


def _shells(F: np.ndarray) -> np.ndarray:
    h1, h2, (face, *_rest) = _manifold_pairs(F)
    return _components(len(F), face[h1], face[h2])


def _signed_volumes(V: np.ndarray, F: np.ndarray, shell: np.ndarray, k: int) -> np.ndarray:
    p = V[F]
    v = np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])) / 6.0
    return np.bincount(shell, weights=v, minlength=k)


def _crossing_shells(F: np.ndarray, shell: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """Shells that intersect another shell."""
    a, b = shell[pairs[:, 0]], shell[pairs[:, 1]]
    return np.unique(np.r_[a[a != b], b[a != b]])


def _orient_shells(V: np.ndarray, F: np.ndarray, pairs: np.ndarray) -> tuple[np.ndarray, int]:
    """Each closed shell outward, or inward when it is a cavity (inside an odd number of others
    and crossing none of them; see ``pairs``, the intersecting faces)."""
    shell = _shells(F)
    k = int(shell.max()) + 1 if len(F) else 0
    vol = _signed_volumes(V, F, shell, k)
    want = np.ones(k)
    crossing = set(_crossing_shells(F, shell, pairs).tolist())
    if 1 < k <= 16:
        for s in range(k):
            if s in crossing:
                continue
            probe = np.ascontiguousarray(V[F[np.flatnonzero(shell == s)[0]]].mean(axis=0, keepdims=True))
            inside = 0
            for t in range(k):
                if t != s:
                    Ft = F[shell == t]
                    if _signed_volumes(V, Ft, np.zeros(len(Ft), dtype=np.int64), 1)[0] < 0:
                        Ft = Ft[:, ::-1]
                    inside += bool(np.asarray(_core.surface_contains(V, np.ascontiguousarray(Ft), probe))[0])
            if inside % 2:
                want[s] = -1
    flip = np.sign(vol) != want
    F = F.copy()
    rows = flip[shell]
    F[rows] = F[rows][:, ::-1]
    return F, int(flip.sum())


def _compact(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    used, inv = np.unique(F, return_inverse=True)
    return V[used], inv.reshape(-1, 3)


def _merge(V: np.ndarray, F: np.ndarray, origin: np.ndarray, tol: float):  # noqa: ANN202
    lo = V.min(axis=0)
    step = max(float(np.linalg.norm(np.ptp(V, axis=0))) * tol, np.finfo(float).tiny)
    keys = np.round((V - lo) / step).astype(np.int64)
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    V2 = V[first]
    F2 = inverse.reshape(-1)[F]
    keep = (F2[:, 0] != F2[:, 1]) & (F2[:, 1] != F2[:, 2]) & (F2[:, 0] != F2[:, 2])
    area = np.linalg.norm(np.cross(V2[F2[:, 1]] - V2[F2[:, 0]], V2[F2[:, 2]] - V2[F2[:, 0]]), axis=1)
    keep &= area > 0
    idx = np.flatnonzero(keep)
    _, unique_rows = np.unique(np.sort(F2[idx], axis=1), axis=0, return_index=True)
    idx = idx[np.sort(unique_rows)]
    return V2, F2[idx], origin[idx], len(V) - len(V2), len(F) - len(idx)


def _topology(V: np.ndarray, F: np.ndarray, origin: np.ndarray, counts: dict[str, int]):  # noqa: ANN202
    """Split, orient, fill; accumulates what it did in ``counts``."""
    V, F, split, nm_edges = _split_nonmanifold(V, F)
    counts["split"] += split
    counts["nm_edges"] += nm_edges
    F, flipped = _orient(F)
    counts["flipped"] += flipped
    V, fill, holes = _fill_holes(V, F)
    if holes:
        counts["holes"] += holes
        counts["fill_faces"] += len(fill)
        F = np.vstack([F, fill])
        origin = np.r_[origin, np.full(len(fill), -1)]
        # A fill face may disagree with its neighbours' winding only if the loop ran backward.
        F, _ = _orient(F)
    return V, F, origin


def _self_pairs(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    return np.asarray(_core.self_intersections(np.ascontiguousarray(V), np.ascontiguousarray(F)), dtype=np.int64).reshape(-1, 2)


def _ring(F: np.ndarray, faces: np.ndarray, rings: int) -> np.ndarray:
    """``faces`` and every face within ``rings`` vertex rings of them."""
    mark = np.zeros(len(F), dtype=bool)
    mark[faces] = True
    for _ in range(rings):
        verts = np.unique(F[mark])
        hit = np.zeros(int(F.max()) + 1, dtype=bool)
        hit[verts] = True
        mark |= hit[F].any(axis=1)
    return np.flatnonzero(mark)


def _union(V: np.ndarray, F: np.ndarray, origin: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Exact union of the closed shells (manifold3d)."""
    import manifold3d as m3

    shell = _shells(F)
    crossing = _crossing_shells(F, shell, _self_pairs(V, F))
    parts = []
    for s in crossing.tolist():
        rows = np.flatnonzero(shell == s)
        Vs, Fs = _compact(V, F[rows])
        mesh = m3.Mesh64(vert_properties=np.ascontiguousarray(Vs), tri_verts=np.ascontiguousarray(Fs, dtype=np.uint32))
        part = m3.Manifold(mesh)
        if part.status() != m3.Error.NoError:
            raise InputError(f"shell {s} of the surface cannot be united with the others ({part.status()})")
        parts.append(part)
    result = m3.Manifold.batch_boolean(parts, m3.OpType.Add)
    out = result.to_mesh64()
    V2 = np.asarray(out.vert_properties, dtype=np.float64)[:, :3]
    F2 = np.asarray(out.tri_verts, dtype=np.int64).reshape(-1, 3)
    src = _source_faces(V, F, origin, V2, F2)
    others = ~np.isin(shell, crossing)  # shells that cross nothing stay as they are
    Vo, Fo = _compact(V, F[others]) if others.any() else (np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64))
    return np.vstack([V2, Vo]), np.vstack([F2, Fo + len(V2)]), np.r_[src, origin[others]], len(crossing)


def _source_faces(V: np.ndarray, F: np.ndarray, origin: np.ndarray, V2: np.ndarray, F2: np.ndarray) -> np.ndarray:
    """The origin of the input face each output face (of a union) lies in.

    Faces made of three input vertices that form an input face are that face; the others (cut
    by the intersection curves) are found by the input face nearest their centroid.
    """
    both = np.vstack([V, V2])
    _, key = np.unique(both, axis=0, return_inverse=True)
    key = key.reshape(-1)
    kin, kout = key[: len(V)], key[len(V) :]
    lookup = {tuple(sorted(t)): i for i, t in enumerate(kin[F].tolist())}
    src = np.array([lookup.get(tuple(sorted(t)), -1) for t in kout[F2].tolist()], dtype=np.int64)
    rest = np.flatnonzero(src < 0)
    if len(rest):
        import trimesh

        mesh = trimesh.Trimesh(V, F, process=False)
        _, _, tri = trimesh.proximity.closest_point(mesh, V2[F2[rest]].mean(axis=1))
        src[rest] = tri
    return origin[src]


def repair_mesh(vertices: np.ndarray, faces: np.ndarray, *, merge_tolerance: float = 1e-9, name: str = "surface") -> RepairResult:
    """Repair a triangle mesh into a closed, outward, manifold surface without self-intersections.

    Raises :class:`~fracref.errors.InputError` naming what is left when it cannot.
    """
    V = np.asarray(vertices, dtype=np.float64)
    F = np.asarray(faces, dtype=np.int64)
    origin = np.arange(len(F))
    V, F, origin, merged, dropped = _merge(V, F, origin, merge_tolerance)
    counts = dict.fromkeys(("split", "nm_edges", "flipped", "holes", "fill_faces", "shells_flipped", "cut", "united"), 0)
    V, F, origin = _topology(V, F, origin, counts)
    pairs = _self_pairs(V, F)
    F, counts["shells_flipped"] = _orient_shells(V, F, pairs)
    total_pairs = len(pairs)
    cut_counts = dict(counts)  # re-filling the cut-out crossings is not reported as filling holes
    rings = 0
    while len(pairs):
        shell = _shells(F)
        inner = pairs[shell[pairs[:, 0]] == shell[pairs[:, 1]]]
        if not len(inner):
            break
        if rings > 5:
            raise InputError(f"{name}: {len(inner)} pair(s) of faces still intersect after cutting out the crossings; remesh the surface")
        cut = _ring(F, np.unique(inner), rings)
        keep = np.ones(len(F), dtype=bool)
        keep[cut] = False
        counts["cut"] += len(cut)
        F = F[keep]
        origin = origin[keep]
        V, F, origin = _topology(V, F, origin, cut_counts)
        pairs = _self_pairs(V, F)
        F, _ = _orient_shells(V, F, pairs)
        rings += 1
    if len(pairs):
        V, F, origin, counts["united"] = _union(V, F, origin)
    V, F = _compact(V, F)
    notes = []
    if merged or dropped:
        parts = [f"merged {merged} coincident vertex(es)"] if merged else []
        parts += [f"dropped {dropped} degenerate or repeated face(s)"] if dropped else []
        notes.append(", ".join(parts))
    if counts["split"] or counts["nm_edges"]:
        notes.append(f"split {counts['split']} vertex(es) joining sheets ({counts['nm_edges']} edge(s) had three or more faces), so the surface is a manifold")
    if counts["flipped"] or counts["shells_flipped"]:
        notes.append(f"reoriented: {counts['flipped']} face(s) flipped to agree with their neighbours, {counts['shells_flipped']} shell(s) turned outward")
    if counts["holes"]:
        notes.append(f"filled {counts['holes']} hole(s) with {counts['fill_faces']} face(s) (minimal area; marked as fill)")
    if total_pairs:
        what = []
        if counts["cut"]:
            what.append(f"{counts['cut']} face(s) around crossings of a shell with itself cut out and the gaps re-filled")
        if counts["united"]:
            what.append(f"{counts['united']} overlapping shells united exactly (manifold3d)")
        notes.append(f"resolved {total_pairs} self-intersecting face pair(s): " + "; ".join(what))
    return RepairResult(V, F, origin, notes)
