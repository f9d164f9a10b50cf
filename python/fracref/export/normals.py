"""Face-corner normals of exported fragments, for every frame.

Corners are grouped once, at rest, into **smooth fans**: two faces around a vertex share a
normal when they meet along an edge of the same face kind whose dihedral angle is below the
crease angle, so the crack edges (where an exterior face meets a fracture face) and E's own
sharp features stay sharp. Each fan's normal is the area-weighted mean of its faces' normals,
recomputed from the positions of every frame.

Where E gave normals (``Fragment.corner_normals`` on exterior faces), those are kept instead:
each is expressed in its face's own frame (edge, in-plane perpendicular, face normal) at rest
and carried with that frame as the face moves, so a rotating fragment keeps E's shading.

The result is an indexed, face-varying primvar: ``values`` (k, 3) per frame and static
``indices`` (3m,) per fragment, so a frame costs about one normal per vertex rather than one
per corner.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..assemble import Fragments

__all__ = ["CornerNormals", "DEFAULT_CREASE_DEGREES"]

DEFAULT_CREASE_DEGREES = 60.0
"""Edges whose faces meet at more than this angle are kept sharp."""


def _face_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    c = V[F]
    return np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0])


def _unit(x: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(x, axis=-1, keepdims=True)
    return x / np.where(n > 0, n, 1.0)


def _components(count: int, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Labels 0..k-1 of the connected components of ``count`` nodes joined by pairs (a, b),
    numbered in order of their smallest node (deterministic)."""
    label = np.arange(count)
    while True:
        lo = np.minimum(label[a], label[b])
        new = label.copy()
        np.minimum.at(new, a, lo)
        np.minimum.at(new, b, lo)
        new = new[new]  # pointer jumping
        if np.array_equal(new, label):
            break
        label = new
    _, dense = np.unique(label, return_inverse=True)
    return dense.reshape(-1)


@dataclass(frozen=True)
class CornerNormals:
    """The static grouping of every corner of every fragment, over the concatenated fragments."""

    faces: np.ndarray
    """(M, 3) faces of all fragments, global vertex ids."""
    fan: np.ndarray
    """(3M,) the value each corner takes (global over all fragments)."""
    value_count: int
    smooth_values: np.ndarray
    """Values computed as smooth fans (their ids)."""
    given_values: np.ndarray
    """Values that carry E's normal (their ids)."""
    given_face: np.ndarray
    """Per given value: the face whose frame carries it."""
    given_coeff: np.ndarray
    """Per given value: (3,) E's normal in that face's rest frame."""
    fragment_values: list[np.ndarray]
    """Per fragment: the global value ids it uses, in the order of its local values."""
    fragment_indices: list[np.ndarray]
    """Per fragment: (3m,) int32 index of each corner into its local values."""

    @classmethod
    def build(cls, fragments: Fragments, offsets: np.ndarray, *, crease_degrees: float = DEFAULT_CREASE_DEGREES) -> CornerNormals:
        """Group the corners of ``fragments`` (vertex runs ``offsets``, as the rig's)."""
        V = np.concatenate([np.asarray(f.vertices, dtype=np.float64) for f in fragments]) if len(fragments) else np.zeros((0, 3))
        Fs, kinds, given, face_base = [], [], [], [0]
        for i, f in enumerate(fragments):
            Fs.append(np.asarray(f.faces, dtype=np.int64) + int(offsets[i]))
            kinds.append(np.asarray(f.face_kind, dtype=np.int64))
            cn = f.corner_normals
            g = np.full((len(f.faces), 3, 3), np.nan) if cn is None else np.asarray(cn, dtype=np.float64)
            given.append(g)
            face_base.append(face_base[-1] + len(f.faces))
        F = np.concatenate(Fs) if Fs else np.zeros((0, 3), dtype=np.int64)
        kind = np.concatenate(kinds) if kinds else np.zeros(0, dtype=np.int64)
        G = np.concatenate(given) if given else np.zeros((0, 3, 3))
        m = len(F)
        fn = _unit(_face_normals(V, F))
        has_given = (kind[:, None] == 0) & np.all(np.isfinite(G), axis=2) & (np.linalg.norm(np.nan_to_num(G), axis=2) > 0)

        # Smooth edges: the two faces of an edge, same kind, angle below the crease.
        a = F.reshape(-1)
        b = F[:, [1, 2, 0]].reshape(-1)
        face_of = np.repeat(np.arange(m), 3)
        corner_a = np.arange(3 * m)  # corner of vertex a in its face
        corner_b = (np.arange(3 * m).reshape(-1, 3)[:, [1, 2, 0]]).reshape(-1)
        key = np.minimum(a, b) * (len(V) + 1) + np.maximum(a, b)
        order = np.argsort(key, kind="stable")
        ks = key[order]
        pair = np.flatnonzero(ks[1:] == ks[:-1])
        h1, h2 = order[pair], order[pair + 1]  # the two half-edges of an edge
        f1, f2 = face_of[h1], face_of[h2]
        cos = np.einsum("ij,ij->i", fn[f1], fn[f2])
        smooth = (kind[f1] == kind[f2]) & (cos >= np.cos(np.radians(crease_degrees)))
        h1, h2 = h1[smooth], h2[smooth]
        # Join the corners of each of the edge's two vertices in its two faces (matched by
        # vertex, so this holds whatever the faces' orientation).
        x, y = a[h1], b[h1]
        ua = np.concatenate([corner_a[h1], corner_b[h1]])
        ub = np.concatenate([np.where(a[h2] == x, corner_a[h2], corner_b[h2]), np.where(a[h2] == y, corner_a[h2], corner_b[h2])])
        fan = _components(3 * m, ua, ub) if m else np.zeros(0, dtype=np.int64)

        # Corners with E's normal: one value per (vertex, normal), apart from the fans.
        flat_given = has_given.reshape(-1)
        smooth_ids = np.unique(fan[~flat_given])
        remap = np.full(fan.max() + 1 if m else 0, -1, dtype=np.int64)
        remap[smooth_ids] = np.arange(len(smooth_ids))
        fan_out = np.empty(3 * m, dtype=np.int64)
        fan_out[~flat_given] = remap[fan[~flat_given]]
        gi = np.flatnonzero(flat_given)
        Gn = _unit(G.reshape(-1, 3)[gi])
        gkey = np.column_stack([a[gi].astype(np.float64), np.round(Gn, 6)])
        _, first, inv = np.unique(gkey, axis=0, return_index=True, return_inverse=True)
        fan_out[gi] = len(smooth_ids) + inv.reshape(-1)
        gface = face_of[gi[first]]
        u, v, w = _frame(V, F[gface])
        n_rest = Gn[first]
        coeff = np.stack([np.einsum("ij,ij->i", u, n_rest), np.einsum("ij,ij->i", v, n_rest), np.einsum("ij,ij->i", w, n_rest)], axis=1)
        count = len(smooth_ids) + len(first)

        frag_vals, frag_idx = [], []
        for i in range(len(fragments)):
            c = fan_out[3 * face_base[i] : 3 * face_base[i + 1]]
            vals, local = np.unique(c, return_inverse=True)
            frag_vals.append(vals)
            frag_idx.append(local.reshape(-1).astype(np.int32))
        return cls(F, fan_out, count, np.arange(len(smooth_ids)), np.arange(len(smooth_ids), count), gface, coeff, frag_vals, frag_idx)

    def values(self, positions: np.ndarray) -> np.ndarray:
        """(value_count, 3) float32 unit normals for all-fragment ``positions`` (n, 3)."""
        P = np.asarray(positions, dtype=np.float64)
        fn = _face_normals(P, self.faces)
        out = np.zeros((self.value_count, 3))
        ns = len(self.smooth_values)
        if ns:
            corner_face = np.repeat(np.arange(len(self.faces)), 3)
            mask = self.fan < ns
            idx, src = self.fan[mask], fn[corner_face[mask]]
            for k in range(3):
                out[:ns, k] = np.bincount(idx, weights=src[:, k], minlength=ns)
        if len(self.given_values):
            u, v, w = _frame(P, self.faces[self.given_face])
            c = self.given_coeff
            out[ns:] = c[:, :1] * u + c[:, 1:2] * v + c[:, 2:] * w
        return _unit(out).astype(np.float32)


def _frame(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per face an orthonormal frame: first edge, in-plane perpendicular, unit normal."""
    c = V[F]
    u = _unit(c[:, 1] - c[:, 0])
    w = _unit(np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0]))
    return u, np.cross(w, u), w
