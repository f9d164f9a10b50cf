"""Procedural fragments for the rig and export tests, standing in for assembly (stage ④).

The fragment of piece ``p`` is the boundary surface of ``p``'s tets in the rest configuration:
faces on the low-res crack are ``fracture`` (their ``face_source`` and the ``vertex_crack_face``
of their vertices name the matching face of ``RefinedCrack.unrefined(anim)``, whose faces are
the crack's, in order), the others ``exterior``. ``levels`` rounds of 1 → 4 subdivision put
vertices inside faces (and so inside tets), as a real render mesh has.
"""

from __future__ import annotations

import numpy as np

from fracref import _core
from fracref.assemble import Fragment, Fragments
from fracref.lowres import Crack, LowresAnimation

TET_FACES = np.array([[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]])


def block_fragments(anim: LowresAnimation, crack: Crack, *, levels: int = 0, uv: bool = False) -> Fragments:
    """One fragment per piece of ``anim``; see the module docstring."""
    rest_of = _core.rest_vertices(anim.rest_positions, anim.node_origin)
    crack_key = {tuple(sorted(rest_of[crack.vertex_node[f]])): k for k, f in enumerate(crack.faces)}
    fragments = []
    volume = 0.0
    for p in range(crack.piece_count):
        tets = rest_of[anim.tets[crack.tet_piece == p]]
        faces = tets[:, TET_FACES].reshape(-1, 3)
        keys = np.sort(faces, axis=1)
        _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
        boundary = faces[counts[inverse.ravel()] == 1]
        source = np.array([crack_key.get(tuple(sorted(f)), -1) for f in boundary], dtype=np.int64)
        kind = (source >= 0).astype(np.uint8)
        verts, local = np.unique(boundary, return_inverse=True)
        V = anim.rest_positions[verts]  # a rest vertex is named by its smallest twin node
        F = local.reshape(-1, 3).astype(np.int64)
        vcf = np.full(len(V), -1, dtype=np.int64)
        for f, s in zip(F[::-1], source[::-1]):  # the first crack face in face order wins
            if s >= 0:
                vcf[f] = s
        for _ in range(levels):
            V, F, source, kind, vcf = _subdivide(V, F, source, kind, vcf)
        e_source = np.where(kind == 0, np.arange(len(F)), source)
        corner_uv = None
        if uv:
            corner_uv = np.where((kind == 0)[:, None, None], V[F][:, :, :2] * 0.5 + 0.25, np.nan)
        frag = Fragment(
            piece=p,
            vertices=V,
            faces=F,
            face_kind=kind,
            face_source=e_source,
            vertex_crack_face=vcf,
            corner_uv=corner_uv,
        )
        volume += frag.volume()
        fragments.append(frag)
    return Fragments(fragments=fragments, exterior_volume=volume)


def _subdivide(V, F, source, kind, vcf):  # noqa: ANN001, ANN202
    """1 → 4 midpoint subdivision; a new vertex on a crack face takes the first such face."""
    edges = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
    uniq, inv = np.unique(edges, axis=0, return_inverse=True)
    inv = inv.ravel()
    mid = len(V) + inv.reshape(3, -1).T  # (m, 3): midpoints of edges 01, 12, 20
    V2 = np.concatenate([V, 0.5 * (V[uniq[:, 0]] + V[uniq[:, 1]])])
    vcf2 = np.concatenate([vcf, np.full(len(uniq), -1, dtype=np.int64)])
    m = len(F)
    ks = np.flatnonzero(source[np.arange(3 * m) % m] >= 0)  # edge slots of crack faces, in order
    edge, first = np.unique(inv[ks], return_index=True)  # the first such slot of each edge wins
    vcf2[len(V) + edge] = source[ks[first] % m]
    a, b, c = F.T
    ab, bc, ca = mid.T
    F2 = np.concatenate([np.stack(x, 1) for x in ([a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca])])
    rep = lambda x: np.tile(x, 4)  # noqa: E731
    return V2, F2, rep(source), rep(kind), vcf2


def rigid_motion(anim: LowresAnimation, crack: Crack, piece: int, t0: float, *, omega: float = 0.8, velocity=(0.7, 0.2, -0.3)):  # noqa: ANN001, ANN201
    """``anim`` with the nodes of ``piece`` moving rigidly from ``t0`` (rotating about z through
    the piece centroid at ``omega`` rad/s and translating at ``velocity``), the rest at rest.

    Returns the animation and ``transform(x (n, 3), t) -> (n, 3)``, the motion of the piece.
    """
    node_piece = np.empty(anim.node_count, dtype=np.int64)
    node_piece[anim.tets.ravel()] = np.repeat(crack.tet_piece, 4)
    centre = anim.rest_positions[node_piece == piece].mean(axis=0)
    v = np.asarray(velocity, dtype=np.float64)

    def transform(x: np.ndarray, t: float) -> np.ndarray:
        s = max(t - t0, 0.0)
        a = omega * s
        R = np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])
        return (x - centre) @ R.T + centre + v * s

    frames = np.stack([np.where((node_piece == piece)[:, None], transform(anim.rest_positions, t), anim.rest_positions) for t in anim.times])
    return anim.replace(frames=frames), transform


def bend(anim: LowresAnimation, amount: float = 0.3) -> LowresAnimation:
    """``anim`` with every frame also bent (a smooth non-rigid map of world space that grows
    with time), so the intact body deforms before it breaks."""
    t = anim.times[:, None, None] / max(anim.times[-1], 1e-12)
    x = anim.frames.astype(np.float64)
    y = x.copy()
    y[..., 2] += amount * t[..., 0] * x[..., 0] ** 2
    y[..., 1] += 0.5 * amount * t[..., 0] * np.sin(x[..., 0])
    return anim.replace(frames=y)
