"""The rig: per output vertex, a before and an after binding to low-res tets and a switch time.

Shapes: ``n`` output vertices (all fragments concatenated, in fragment order), ``N`` low-res
nodes, ``P`` fragments.

=================  =============  ==========================================================
key                shape / dtype  meaning
=================  =============  ==========================================================
``before_tet``     (n,) int64     the tet each vertex follows before its switch time
``before_nodes``   (n, 4) int64   that tet's nodes (the column indices of the sparse matrix)
``before_weights`` (n, 4) f64     barycentric weights (sum to 1; negative when extrapolating)
``after_tet``      (n,) int64     the tet each vertex follows from its switch time on
``after_nodes``    (n, 4) int64
``after_weights``  (n, 4) f64
``switch_time``    (n,) f64       seconds; ``+inf`` never switches, ``-inf`` always after
``offsets``        (P + 1,) int64 fragment ``i`` owns rows ``offsets[i]:offsets[i + 1]``
``node_count``     () int64       ``N``, the node count of the animation it was bound to
=================  =============  ==========================================================
"""

from __future__ import annotations

import os
import zipfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import _core
from ..assemble import Fragments
from ..atomic import atomic_file
from ..errors import InputError, not_a_file
from ..lowres import Crack, LowresAnimation
from ..refine import RefinedCrack

__all__ = ["RIG_KEYS", "Rig", "bind", "load_rig"]

RIG_KEYS = (
    "before_tet",
    "before_nodes",
    "before_weights",
    "after_tet",
    "after_nodes",
    "after_weights",
    "switch_time",
    "offsets",
)
"""The arrays of a ``.rig.npz`` file (plus the scalar ``node_count``)."""


@dataclass(frozen=True, eq=False)
class Rig:
    """A bound rig (see the module table for the arrays). Build with :func:`bind` or
    :func:`load_rig`; arrays are read-only."""

    node_count: int
    before_tet: np.ndarray
    before_nodes: np.ndarray
    before_weights: np.ndarray
    after_tet: np.ndarray
    after_nodes: np.ndarray
    after_weights: np.ndarray
    switch_time: np.ndarray
    """(n,) float64 seconds; ``+inf`` for a vertex that never switches (it lies in a tet of
    its own piece), ``-inf`` for one that follows its own piece from the start."""
    offsets: np.ndarray

    def __post_init__(self) -> None:
        for key in RIG_KEYS:
            getattr(self, key).setflags(write=False)
        n = len(self.switch_time)
        if self.offsets.ndim != 1 or len(self.offsets) < 1 or self.offsets[0] != 0 or self.offsets[-1] != n:
            raise InputError(f"rig offsets must run from 0 to the vertex count {n}")
        if np.any(np.diff(self.offsets) < 0):
            raise InputError("rig offsets must not decrease")
        object.__setattr__(self, "_native", _core.Rig(self))

    # ----------------------------------------------------------------- properties
    def __len__(self) -> int:
        return int(len(self.switch_time))

    @property
    def fragment_count(self) -> int:
        """Number of fragments ``P``."""
        return int(len(self.offsets) - 1)

    def fragment_slice(self, i: int) -> slice:
        """The rows of fragment ``i``."""
        return slice(int(self.offsets[i]), int(self.offsets[i + 1]))

    def split(self, positions: np.ndarray) -> list[np.ndarray]:
        """Per-fragment views of an (n, 3) array of all output vertices."""
        return [positions[self.fragment_slice(i)] for i in range(self.fragment_count)]

    # ----------------------------------------------------------------- evaluation
    def evaluate(self, frame_positions: np.ndarray, time: float) -> np.ndarray:
        """Stage ⑥: (n, 3) float64 world positions at ``time`` for node positions (N, 3).

        Row ``i`` is ``before_weights[i] · frame[before_nodes[i]]`` when ``time <
        switch_time[i]``, else the same with the after binding. Computed in Rust, in parallel.
        """
        frame = np.ascontiguousarray(frame_positions, dtype=np.float64)
        if frame.shape != (self.node_count, 3):
            raise InputError(
                f"frame positions have shape {frame.shape}, expected ({self.node_count}, 3): "
                "one row per node of the animation the rig was bound to"
            )
        return self._native.evaluate(frame, float(time))  # type: ignore[attr-defined]

    def frames(self, anim: LowresAnimation) -> Iterator[tuple[int, float, np.ndarray]]:
        """Stream ``(frame index, time, positions (n, 3))`` over every frame of ``anim``.

        One frame is computed at a time; nothing holds all of them.
        """
        if anim.node_count != self.node_count:
            raise InputError(
                f"the animation has {anim.node_count} nodes but the rig was bound to one with "
                f"{self.node_count}; bind again for this animation"
            )
        for k in range(anim.frame_count):
            t = float(anim.times[k])
            yield k, t, self.evaluate(anim.frames[k], t)

    def frames_f32(self, anim: LowresAnimation, buffers: int = 1) -> Iterator[tuple[int, float, np.ndarray, np.ndarray]]:
        """Stream ``(frame index, time, positions (n, 3) float32, extents (P, 2, 3) float32)``
        for export: positions are rounded to float32 in Rust and written into **buffers reused
        in turn** (``buffers`` of them: a frame stays valid until ``buffers`` more are taken;
        copy it to keep it); ``extents[i]`` is the (min, max) corner of fragment ``i``."""
        if anim.node_count != self.node_count:
            raise InputError(
                f"the animation has {anim.node_count} nodes but the rig was bound to one with "
                f"{self.node_count}; bind again for this animation"
            )
        outs = [np.empty((len(self), 3), dtype=np.float32) for _ in range(max(1, int(buffers)))]
        for k in range(anim.frame_count):
            t = float(anim.times[k])
            frame = np.ascontiguousarray(anim.frames[k], dtype=np.float64)
            out = outs[k % len(outs)]
            bounds = self._native.evaluate_f32(frame, t, out, self.offsets)  # type: ignore[attr-defined]
            yield k, t, out, bounds

    def switch_jumps(self, anim: LowresAnimation) -> np.ndarray:
        """(n,) how far each vertex jumps when it switches: ``|after − before|`` at the first
        frame at or after its switch time (0 for vertices that never switch or switch before
        the first frame).

        At a crack face's separation time the two low-res sides have only just parted, so the
        jump is the low-res gap at that frame: small when separation times are sampled densely.
        """
        jumps = np.zeros(len(self))
        s = self.switch_time
        k = np.searchsorted(anim.times, s, side="left")
        live = np.isfinite(s) & (k < anim.frame_count) & (s > anim.times[0])
        for frame in np.unique(k[live]):
            rows = np.flatnonzero(live & (k == frame))
            f = np.asarray(anim.frames[frame], dtype=np.float64)
            b = np.einsum("ij,ijk->ik", self.before_weights[rows], f[self.before_nodes[rows]])
            a = np.einsum("ij,ijk->ik", self.after_weights[rows], f[self.after_nodes[rows]])
            jumps[rows] = np.linalg.norm(a - b, axis=1)
        return jumps

    # ----------------------------------------------------------------- files
    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the rig to ``path`` (``.rig.npz``) atomically."""
        arrays = {key: getattr(self, key) for key in RIG_KEYS}
        arrays["node_count"] = np.array(self.node_count, dtype=np.int64)
        with atomic_file(path) as tmp:
            with open(tmp, "wb") as fh:
                np.savez(fh, **arrays)
        return Path(path)


def load_rig(path: str | os.PathLike[str]) -> Rig:
    """Read a ``.rig.npz`` file written by :meth:`Rig.save`. Raises :class:`InputError`."""
    path = Path(path)
    if not path.is_file():
        raise not_a_file(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            contents = {k: data[k] for k in data.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise InputError(f"{path}: not a readable .rig.npz file ({exc}); write it with Rig.save") from None
    missing = [k for k in (*RIG_KEYS, "node_count") if k not in contents]
    if missing:
        raise InputError(f"{path}: not a rig file, missing {', '.join(missing)}; write it with Rig.save")
    try:
        return _rig_from_arrays(contents)
    except (InputError, ValueError, TypeError) as exc:
        raise InputError(f"{path}: {exc}") from None


def _rig_from_arrays(d: dict) -> Rig:
    ints = {k: np.ascontiguousarray(d[k], dtype=np.int64) for k in ("before_tet", "before_nodes", "after_tet", "after_nodes", "offsets")}
    floats = {k: np.ascontiguousarray(d[k], dtype=np.float64) for k in ("before_weights", "after_weights", "switch_time")}
    return Rig(node_count=int(d["node_count"]), **ints, **floats)


def bind(fragments: Fragments, refined: RefinedCrack, crack: Crack, anim: LowresAnimation) -> Rig:
    """Stage ⑤: bind every vertex of ``fragments`` to the low-res tets of ``anim``.

    A vertex ``v`` of the fragment of piece ``p`` at material position ``x``:

    - **before** its switch time follows the tet containing ``x``, whatever its piece (outside
      every tet: the closest tet, extrapolated);
    - **after** it, the closest tet of piece ``p`` (extrapolated when ``x`` is outside it);
    - **switch time**: ``+inf`` (never) when the before tet is already of piece ``p``; else,
      with ``q`` the before tet's piece, the time ``p`` and ``q`` part near ``x``: that of the
      nearest ``p``–``q`` low-res crack face, unless a face bounding ``p`` or ``q`` is nearer
      (they touch only along an edge there, as around a junction): then the earliest time of
      the faces bounding ``p`` or ``q`` nearest to ``x`` (``-inf`` if there is none). A crack
      vertex (``vertex_crack_face`` ≥ 0) switches at the separation time of the low-res face
      its refined face descends from (``refined.face_source``), or at the parting time when
      that is earlier and the face is not between ``p`` and ``q``.

    "Containing" and "closest" are the tet with the smallest (distance, index), distance 0
    inside; it depends only on ``x``, so the two copies of a crack vertex coincide exactly
    until their face separates. Deterministic whatever the thread count.
    """
    if anim.node_count == 0 or anim.tet_count == 0:
        raise InputError("the animation has no tets to bind to")
    if len(crack.tet_piece) != anim.tet_count:
        raise InputError(
            f"the crack has {len(crack.tet_piece)} tets but the animation {anim.tet_count}; "
            "extract the crack from this animation"
        )
    positions, pieces, faces = [], [], []
    nf = len(refined.faces)
    for i, frag in enumerate(fragments):
        vcf = np.asarray(frag.vertex_crack_face, dtype=np.int64)
        if vcf.shape != (len(frag.vertices),):
            raise InputError(f"fragment {i}: vertex_crack_face has shape {vcf.shape}, expected ({len(frag.vertices)},)")
        bad = np.flatnonzero((vcf < -1) | (vcf >= nf))
        if len(bad):
            raise InputError(
                f"fragment {i}: vertex {int(bad[0])} lies on refined-crack face {int(vcf[bad[0]])}, "
                f"but the refined crack has {nf} faces; assemble from this refined crack"
            )
        if not 0 <= frag.piece < crack.piece_count:
            raise InputError(f"fragment {i}: piece {frag.piece} is not a piece of the crack (0..{crack.piece_count - 1})")
        face_source = np.asarray(refined.face_source, dtype=np.int64)
        source = np.where(vcf >= 0, face_source[np.maximum(vcf, 0)], -1) if len(face_source) else np.full(len(vcf), -1)
        if len(source) and source.max(initial=-1) >= len(crack.faces):
            raise InputError(
                f"fragment {i}: the refined crack names low-res crack face {int(source.max())}, "
                f"but the crack has {len(crack.faces)}; refine from this crack"
            )
        positions.append(np.asarray(frag.vertices, dtype=np.float64).reshape(-1, 3))
        pieces.append(np.full(len(frag.vertices), frag.piece, dtype=np.int64))
        faces.append(source.astype(np.int64))
    counts = [len(p) for p in positions]
    offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    d = _core.bind(
        {"rest_positions": np.ascontiguousarray(anim.rest_positions), "tets": np.ascontiguousarray(anim.tets), "tet_piece": np.ascontiguousarray(crack.tet_piece, dtype=np.int64)},
        {k: np.ascontiguousarray(getattr(crack, k), dtype=t) for k, t in [("vertices", np.float64), ("faces", np.int64), ("face_pieces", np.int64), ("face_times", np.float64)]},
        {"positions": _concat(positions, (0, 3), np.float64), "piece": _concat(pieces, (0,), np.int64), "crack_face": _concat(faces, (0,), np.int64)},
    )
    d["offsets"] = offsets
    return _rig_from_arrays(d)


def _concat(parts: list[np.ndarray], empty: tuple[int, ...], dtype: type) -> np.ndarray:
    """The parts end to end, contiguous in ``dtype`` (an empty array of shape ``empty`` if none)."""
    return np.ascontiguousarray(np.concatenate(parts) if parts else np.zeros(empty), dtype=dtype)
