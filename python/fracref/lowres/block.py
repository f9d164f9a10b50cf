"""A procedural low-res animation: a block of tets breaking into pieces that drift apart.

Useful for tests, examples and first experiments before a real simulation exists. The block is
a grid of cubes, each split into six tets (the Kuhn subdivision, conforming across cubes).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from .. import _core
from ..errors import InputError
from .animation import LowresAnimation

__all__ = ["kuhn_block", "split_block"]

_PERMUTATIONS = np.array([[0, 1, 2], [0, 2, 1], [1, 0, 2], [1, 2, 0], [2, 0, 1], [2, 1, 0]])


def kuhn_block(cells: Sequence[int], spacing: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """A grid of ``cells[0] × cells[1] × cells[2]`` cubes of side ``spacing`` at the origin.

    Returns ``V`` (#V × 3) and ``T`` (6·#cubes × 4, positively oriented).
    """
    nx, ny, nz = (int(c) for c in cells)
    if min(nx, ny, nz) < 1:
        raise InputError(f"cells={tuple(cells)}: every count must be at least 1")
    grid = np.stack(np.meshgrid(np.arange(nx + 1), np.arange(ny + 1), np.arange(nz + 1), indexing="ij"), -1)
    V = grid.transpose(2, 1, 0, 3).reshape(-1, 3).astype(np.float64) * spacing

    def vid(ijk: np.ndarray) -> np.ndarray:
        return ijk[..., 0] + (nx + 1) * (ijk[..., 1] + (ny + 1) * ijk[..., 2])

    cubes = np.stack(np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij"), -1)
    cubes = cubes.transpose(2, 1, 0, 3).reshape(-1, 3)
    tets = []
    for perm in _PERMUTATIONS:
        c = cubes.copy()
        corners = [vid(c)]
        for axis in perm:
            c = c.copy()
            c[:, axis] += 1
            corners.append(vid(c))
        tets.append(np.stack(corners, axis=1))
    T = np.stack(tets, axis=1).reshape(-1, 4)
    p = V[T]
    vol = np.einsum("ij,ij->i", p[:, 1] - p[:, 0], np.cross(p[:, 2] - p[:, 0], p[:, 3] - p[:, 0]))
    flip = vol < 0
    T[flip] = T[flip][:, [0, 1, 3, 2]]
    return V, T.astype(np.int64)


def split_block(
    cells: Sequence[int] = (4, 2, 2),
    *,
    spacing: float = 0.5,
    label: Callable[[np.ndarray], np.ndarray] | None = None,
    slit: Callable[[np.ndarray], np.ndarray] | None = None,
    frames: int = 25,
    duration: float = 1.0,
    separate_at: float | Sequence[float] = 0.5,
    speed: float = 1.0,
    meta: dict | None = None,
) -> LowresAnimation:
    """A block that breaks into pieces which then drift apart.

    - ``label(centroids (M, 3)) -> (M,) int``: the piece of each tet; faces between different
      labels separate. Default: two halves split at the middle of the x extent.
    - ``slit(face_centroids (K, 3)) -> (K,) bool``: also separate these faces between tets of
      the same label (partial cracks); they never open.
    - Piece ``L`` starts moving away from the block centre at ``separate_at`` (one time, or one
      per label) with ``speed`` units per second.

    Crack data is left to be derived (no ``crack_tets``); ``node_origin`` records the twins.
    """
    V, T = kuhn_block(cells, spacing)
    centroids = V[T].mean(axis=1)
    centre = V.mean(axis=0)
    if label is None:
        labels = (centroids[:, 0] > centre[0]).astype(np.int64)
    else:
        labels = np.asarray(label(centroids), dtype=np.int64).reshape(-1)
        if labels.shape != (len(T),):
            raise InputError(f"label must return one label per tet ({len(T)}), got shape {labels.shape}")

    # Interior faces by sorted vertex triple: the pairs of tets that share one.
    local = np.array([[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]])
    faces = np.sort(T[:, local], axis=2).reshape(-1, 3)
    owner = np.repeat(np.arange(len(T)), 4)
    order = np.lexsort(faces.T[::-1])
    faces, owner = faces[order], owner[order]
    same = np.all(faces[1:] == faces[:-1], axis=1)
    a, b = owner[:-1][same], owner[1:][same]
    cut = labels[a] != labels[b]
    if slit is not None:
        fc = V[faces[:-1][same]].mean(axis=1)
        cut |= np.asarray(slit(fc), dtype=bool) & (labels[a] == labels[b])
    pairs = np.stack([a[cut], b[cut]], axis=1)
    tets, origin = _core.duplicate_nodes(T, np.arange(len(V)), pairs)
    rest = V[origin]

    times = np.linspace(0.0, duration, frames)
    uniq = np.unique(labels)
    starts = np.broadcast_to(np.asarray(separate_at, dtype=np.float64), (int(uniq.max()) + 1,))
    node_label = np.empty(len(rest), dtype=np.int64)
    node_label[tets.ravel()] = np.repeat(labels, 4)
    piece_centre = np.stack([centroids[labels == L].mean(axis=0) if (labels == L).any() else centre for L in range(len(starts))])
    direction = piece_centre - centre
    norms = np.linalg.norm(direction, axis=1, keepdims=True)
    direction = np.where(norms > 1e-12, direction / np.maximum(norms, 1e-12), 0.0)
    ramp = np.clip(times[:, None] - starts[node_label][None, :], 0.0, None)  # (F, N)
    frames_arr = rest[None] + speed * ramp[:, :, None] * direction[node_label][None]
    return LowresAnimation.from_arrays(
        rest,
        tets,
        times,
        frames_arr,
        node_origin=origin,
        meta={"fps": (frames - 1) / duration if frames > 1 else 1.0, "source": "fracref.lowres.split_block", **(meta or {})},
    )
