"""Face-corner normals of exported fragments, for every frame.

Corners are grouped once, at rest, into **smooth fans** (in the core,
``_core.smooth_fans``): two faces around a vertex share a
normal when they meet along an edge of the same face kind whose dihedral angle is below the
crease angle, so the crack edges (where an exterior face meets a fracture face) and E's own
sharp features stay sharp. Each fan's rest normal is the area-weighted mean of its faces'
normals; where E gave normals (``Fragment.corner_normals`` on exterior faces), those are kept
instead.

Every frame, each rest normal moves with the deformation that moves its vertex: the rig maps
a vertex affinely through one low-res tet (before or after its switch time), whose deformation
gradient F turns a normal into cof(F) n (= det F · F⁻ᵀ n). That is exact for the rig's motion,
costs one 3 × 3 product per normal, and carries E's normals along too.

The result is an indexed, face-varying primvar: ``values`` (k, 3) per frame and static
``indices`` (3m,) per fragment, so a frame costs about one normal per vertex rather than one
per corner.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np

from .. import _core
from ..assemble import Fragments

__all__ = ["CornerNormals", "DEFAULT_CREASE_DEGREES", "NormalMotion"]

DEFAULT_CREASE_DEGREES = 60.0
"""Edges whose faces meet at more than this angle are kept sharp."""

_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
"""Fragments → {(offsets, crease): CornerNormals}."""


def _face_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """(m, 3) face normals, twice the area long (the cross product written out: np.cross on
    a million rows is several times slower)."""
    p = V[F[:, 0]]
    u, w = V[F[:, 1]] - p, V[F[:, 2]] - p
    n = np.empty_like(u)
    n[:, 0] = u[:, 1] * w[:, 2] - u[:, 2] * w[:, 1]
    n[:, 1] = u[:, 2] * w[:, 0] - u[:, 0] * w[:, 2]
    n[:, 2] = u[:, 0] * w[:, 1] - u[:, 1] * w[:, 0]
    return n


def _unit(x: np.ndarray) -> np.ndarray:
    n = np.sqrt((x * x).sum(axis=-1))[..., None]
    return x / np.where(n > 0, n, 1.0)


def _cofactors(D: np.ndarray) -> np.ndarray:
    """(k, 3, 3) cofactor matrices of (k, 3, 3) ``D`` (columns a, b, c → b×c, c×a, a×b), with
    the sign of det D taken out so an inverted tet still maps outward to outward."""
    a, b, c = D[:, :, 0], D[:, :, 1], D[:, :, 2]
    C = np.stack([np.cross(b, c), np.cross(c, a), np.cross(a, b)], axis=2)
    det = np.einsum("ij,ij->i", a, C[:, :, 0])
    return C * np.where(det < 0, -1.0, 1.0)[:, None, None]


@dataclass(frozen=True)
class CornerNormals:
    """The normals of every corner of every fragment, grouped; over the concatenated fragments."""

    rest: np.ndarray
    """(k, 3) float64 unit rest normal of each value."""
    fan: np.ndarray
    """(3M,) the value each corner takes (global over all fragments)."""
    value_vertex: np.ndarray
    """(k,) the (global) vertex each value belongs to."""
    fragment_values: list[np.ndarray]
    """Per fragment: the global value ids it uses, in the order of its local values (one
    contiguous run, :attr:`fragment_slices`)."""
    fragment_indices: list[np.ndarray]
    """Per fragment: (3m,) int32 index of each corner into its local values."""

    @property
    def value_count(self) -> int:
        return len(self.rest)

    @property
    def fragment_slices(self) -> list[slice]:
        """Per fragment: its values as a slice of the global ones."""
        return [slice(int(v[0]), int(v[-1]) + 1) if len(v) else slice(0, 0) for v in self.fragment_values]

    @classmethod
    def build(cls, fragments: Fragments, offsets: np.ndarray, *, crease_degrees: float = DEFAULT_CREASE_DEGREES) -> CornerNormals:
        """Group the corners of ``fragments`` (vertex runs ``offsets``, as the rig's); kept
        while ``fragments`` lives, so the USD and the glTF of one result group once."""
        key = (tuple(int(o) for o in np.asarray(offsets)), float(crease_degrees))
        per = _CACHE.setdefault(fragments, {})
        if key not in per:
            per[key] = cls._build(fragments, offsets, crease_degrees)
        return per[key]

    @classmethod
    def _build(cls, fragments: Fragments, offsets: np.ndarray, crease_degrees: float) -> CornerNormals:
        # Memory: the bunny case has a million corners, so every corner array is 4-8 MB;
        # temporaries are dropped as soon as they are used and corner ids are int32 (this
        # grouping's transient peak was 280 MB, most of the export's peak RSS).
        V = np.concatenate([np.asarray(f.vertices, dtype=np.float64) for f in fragments]) if len(fragments) else np.zeros((0, 3))
        counts = [len(f.faces) for f in fragments]
        F = np.concatenate([np.asarray(f.faces, dtype=np.int64) + int(offsets[i]) for i, f in enumerate(fragments)]) if len(fragments) else np.zeros((0, 3), dtype=np.int64)
        kind = np.concatenate([np.asarray(f.face_kind, dtype=np.int8) for f in fragments]) if len(fragments) else np.zeros(0, dtype=np.int8)
        m = len(F)
        fn_area = _face_normals(V, F)
        fn = _unit(fn_area)
        # E's normals, on exterior corners only: (corner ids, unit normals).
        gi_parts, gn_parts, c0 = [], [], 0
        for f, n in zip(fragments, counts):
            cn = f.corner_normals
            if cn is not None:
                G = np.asarray(cn, dtype=np.float64).reshape(-1, 3)
                ok = (np.repeat(np.asarray(f.face_kind) == 0, 3)) & np.all(np.isfinite(G), axis=1)
                ok &= np.einsum("ij,ij->i", np.nan_to_num(G), np.nan_to_num(G)) > 0
                gi_parts.append(np.flatnonzero(ok) + 3 * c0)
                gn_parts.append(_unit(G[ok]))
            c0 += n
        gi = np.concatenate(gi_parts) if gi_parts else np.zeros(0, dtype=np.int64)
        Gn = np.concatenate(gn_parts) if gn_parts else np.zeros((0, 3))
        del gi_parts, gn_parts

        # Smooth fans (in the core): corners around a vertex joined through edges whose two
        # faces are of one kind and meet below the crease angle, numbered by first corner.
        a = F.reshape(-1)
        fan = np.asarray(
            _core.smooth_fans(np.ascontiguousarray(F, dtype=np.uint32), np.ascontiguousarray(kind, dtype=np.uint8), fn, float(np.cos(np.radians(crease_degrees)))),
            dtype=np.int64,
        )
        del F, fn

        # Corners with E's normal get one value per (vertex, normal), apart from the fans.
        flat_given = np.zeros(3 * m, dtype=bool)
        flat_given[gi] = True
        if len(gi):
            gkey = np.column_stack([a[gi].astype(np.float64), np.round(Gn, 6)])
            _, first, inv = np.unique(gkey, axis=0, return_index=True, return_inverse=True)
            del gkey
            fan[gi] = fan.max() + 1 + inv.reshape(-1)
        # Value ids numbered by their first corner (as the fans already are): corners run
        # fragment by fragment and a value never spans two, so each fragment's values are
        # one contiguous run (a slice per frame, no gather).
        if len(gi):
            _, first, inverse = np.unique(fan, return_index=True, return_inverse=True)
            rank = np.empty(len(first), dtype=np.int64)
            rank[np.argsort(first, kind="stable")] = np.arange(len(first))
            fan = rank[inverse.reshape(-1)]
            del first, inverse, rank
        # Rest normals: fans average their faces (by area); E's as given.
        k = int(fan.max()) + 1 if m else 0
        rest = np.zeros((k, 3))
        smooth_c = np.flatnonzero(~flat_given)
        del flat_given
        for c in range(3):
            rest[:, c] = np.bincount(fan[smooth_c], weights=fn_area[smooth_c // 3, c], minlength=k)
        del smooth_c, fn_area
        if len(gi):
            rest[fan[gi]] = Gn
        rest = _unit(rest)
        value_vertex = np.zeros(k, dtype=np.int64)
        value_vertex[fan] = a

        # Per fragment: its run of values and each corner's index in it.
        frag_of_value = np.zeros(k, dtype=np.int64)
        frag_of_value[fan] = np.repeat(np.arange(len(counts)), 3 * np.asarray(counts, dtype=np.int64))
        starts = np.searchsorted(frag_of_value, np.arange(len(counts) + 1))
        starts[-1] = k
        frag_vals, frag_idx, c0 = [], [], 0
        for i, n in enumerate(counts):
            frag_vals.append(np.arange(starts[i], starts[i + 1]))
            frag_idx.append((fan[c0 : c0 + 3 * n] - starts[i]).astype(np.int32))
            c0 += 3 * n
        return cls(rest, fan, value_vertex, frag_vals, frag_idx)


class NormalMotion:
    """Moves rest normals with the rig: each value through the tet its vertex follows."""

    def __init__(self, normals: CornerNormals, rig, anim) -> None:  # noqa: ANN001
        rows = normals.value_vertex
        quads = np.concatenate([np.asarray(rig.before_nodes)[rows], np.asarray(rig.after_nodes)[rows]])
        # A tet's node quadruple is the same for every vertex bound to it: group by (side,
        # tet) (1-D, fast) and check that, else group by the quadruples themselves.
        tets = np.concatenate([np.asarray(rig.before_tet)[rows] * 2, np.asarray(rig.after_tet)[rows] * 2 + 1])
        _, first, inv = np.unique(tets, return_index=True, return_inverse=True)
        inv = inv.reshape(-1)
        self.quads = quads[first]
        if not np.array_equal(self.quads[inv], quads):
            self.quads, inv = np.unique(quads, axis=0, return_inverse=True)
            inv = inv.reshape(-1)
        self.before, self.after = inv[: len(rows)], inv[len(rows) :]
        self.switch = np.asarray(rig.switch_time)[rows]
        X = np.asarray(anim.rest_positions, dtype=np.float64)
        Dm = self._edges(X)
        det = np.linalg.det(Dm)
        # n' ∝ cof(Ds) · cof(Dm)⁻¹ n, and cof(Dm)⁻¹ = Dmᵀ / det Dm.
        sign = np.where(det < 0, -1.0, 1.0)
        m_before = np.einsum("kji,kj->ki", Dm[self.before], normals.rest) * sign[self.before, None]
        m_after = np.einsum("kji,kj->ki", Dm[self.after], normals.rest) * sign[self.after, None]
        self.m_before = np.ascontiguousarray(m_before, dtype=np.float64)
        self.m_after = np.ascontiguousarray(m_after, dtype=np.float64)
        self.quads = np.ascontiguousarray(self.quads, dtype=np.int64)
        self.before = np.ascontiguousarray(self.before, dtype=np.int64)
        self.after = np.ascontiguousarray(self.after, dtype=np.int64)
        self.switch = np.ascontiguousarray(self.switch, dtype=np.float64)

    def _edges(self, X: np.ndarray) -> np.ndarray:
        q = self.quads
        return np.stack([X[q[:, 1]] - X[q[:, 0]], X[q[:, 2]] - X[q[:, 0]], X[q[:, 3]] - X[q[:, 0]]], axis=2)

    def values(self, frame: np.ndarray, time: float) -> np.ndarray:
        """(k, 3) float32 unit normals at ``time`` for node positions ``frame`` (N, 3),
        computed in Rust, in parallel."""
        out = np.empty((len(self.switch), 3), dtype=np.float32)
        _core.move_normals(np.ascontiguousarray(frame, dtype=np.float64), self, float(time), out)
        return out

    def values_numpy(self, frame: np.ndarray, time: float) -> np.ndarray:
        """:meth:`values` in NumPy (the reference)."""
        C = _cofactors(self._edges(np.asarray(frame, dtype=np.float64)))
        after = time >= self.switch
        q = np.where(after, self.after, self.before)
        m = np.where(after[:, None], self.m_after, self.m_before)
        return _unit(np.einsum("kij,kj->ki", C[q], m)).astype(np.float32)
