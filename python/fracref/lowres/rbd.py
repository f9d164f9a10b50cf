"""Rigid-body fracture as input (DESIGN.md §2.1b): pre-cut pieces and their per-frame transforms
become an ordinary low-res animation.

Inputs (:func:`load_rigid`):

- a **USD** file (``.usd``, ``.usda``, ``.usdc``, ``.usdz``) as Blender and Houdini write it: one
  closed Mesh prim per piece, its motion as time-sampled transforms on the mesh or on any
  ancestor (any xformOp stack; world transforms through ``UsdGeom.XformCache``), or as
  time-sampled points that move rigidly; the rest pose is the first time code or ``rest_frame``
  (a time code);
- a **folder** of piece meshes (``.obj``/``.ply``, in name order) and one ``.npz`` holding
  ``transforms`` (F, pieces, 4, 4: column-vector matrices, ``world = T @ [x, 1]``, applied to the
  mesh files' coordinates) and ``times`` (F,) in seconds; the rest pose is frame 0 or
  ``rest_frame`` (a frame index).

Conversion (:func:`rigid_to_lowres`): the simulator's BCC lattice over the union of the pieces at
rest; each lattice tet gets the piece holding its centroid (the nearest piece when in none, so
gaps between pieces and the lattice overhang are filled by the closest piece); nodes are
duplicated on piece boundaries; every node moves rigidly with its piece; the face between two
pieces separates at the first frame at which their relative motion moves any corner of the
object's rest bounding box by more than ``tolerance`` × its diagonal (the last frame when it never
does, the format's convention for "never"). So every tet of a piece moves exactly with the
piece's transform, and so does every refined fragment once it has parted.

Bad inputs raise :class:`~fracref.errors.InputError` naming the file and the piece: a piece that
is not closed, pieces that overlap (deeper than :data:`OVERLAP_TOLERANCE` × the object's size),
no time samples, a single piece, a piece no lattice tet lands in.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import _core
from ..errors import InputError
from ..surface import Surface, load_surface
from .animation import LowresAnimation

__all__ = [
    "RBD_SUFFIXES",
    "DEFAULT_TOLERANCE",
    "OVERLAP_TOLERANCE",
    "RigidBodies",
    "RigidLowres",
    "is_rigid_input",
    "load_rigid",
    "load_rigid_usd",
    "load_rigid_folder",
    "default_tets",
    "rigid_to_lowres",
    "union_surface",
]

RBD_SUFFIXES = (".usd", ".usda", ".usdc", ".usdz")
"""USD files :func:`load_rigid` reads."""

MESH_SUFFIXES = (".obj", ".ply")
"""Piece meshes of the folder form."""

DEFAULT_TOLERANCE = 1e-6
"""Relative motion (× the object's rest bounding-box diagonal) at which two pieces have parted."""

OVERLAP_TOLERANCE = 1e-3
"""Pieces may overlap this deep (× the object's size; rounding of the cut), not deeper."""


@dataclass(frozen=True, eq=False)
class RigidBodies:
    """Pre-cut pieces at rest and their rigid motion."""

    names: tuple[str, ...]
    """One name per piece (the USD prim path or the mesh file name)."""
    pieces: tuple[Surface, ...]
    """Each piece's closed, outward surface at rest: the material space."""
    times: np.ndarray
    """(F,) seconds, strictly increasing."""
    motion: np.ndarray
    """(F, P, 4, 4) column-vector rigid transforms from the rest pose to each frame (identity at
    the rest frame): piece ``p`` at frame ``f`` is ``motion[f, p] @ [x_rest, 1]``."""
    rest_index: int
    """The frame that is the rest pose."""
    source: str
    """The file or folder it came from, for messages."""
    meta: dict[str, Any] = field(default_factory=dict)
    """``fps``, ``units``, ``up_axis`` when the input says."""

    @property
    def piece_count(self) -> int:
        return len(self.pieces)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The (min, max) corners of all pieces at rest."""
        V = np.concatenate([s.vertices for s in self.pieces])
        return V.min(axis=0), V.max(axis=0)

    @property
    def size(self) -> float:
        """The rest bounding-box diagonal."""
        lo, hi = self.bounds()
        return float(np.linalg.norm(hi - lo))

    def world(self, piece: int, points: np.ndarray, frame: int) -> np.ndarray:
        """Rest-pose ``points`` (n, 3) of ``piece`` carried to ``frame``."""
        A = self.motion[frame, piece]
        return np.asarray(points, dtype=np.float64) @ A[:3, :3].T + A[:3, 3]


@dataclass(frozen=True, eq=False)
class RigidLowres:
    """What :func:`rigid_to_lowres` builds."""

    anim: LowresAnimation
    """The validated low-res animation."""
    tet_piece: np.ndarray
    """(M,) the input piece of each tet."""
    bodies: RigidBodies
    """The input."""


def is_rigid_input(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is a rigid-body input: a USD file or a folder."""
    p = Path(path)
    return p.suffix.lower() in RBD_SUFFIXES or p.is_dir()


def load_rigid(path: str | os.PathLike[str], *, rest_frame: float | None = None) -> RigidBodies:
    """Read a USD file or a folder of pieces + transforms (see the module documentation)."""
    p = Path(path)
    if p.is_dir():
        return load_rigid_folder(p, rest_frame=None if rest_frame is None else _frame_index(p, rest_frame))
    if p.suffix.lower() in RBD_SUFFIXES:
        return load_rigid_usd(p, rest_frame=rest_frame)
    raise InputError(f"{p}: not a rigid-body input; give a USD file ({', '.join(RBD_SUFFIXES)}) or a folder of piece meshes with a transforms .npz")


def _frame_index(path: Path, value: float) -> int:
    if float(value) != int(value) or value < 0:
        raise InputError(f"{path}: --rest-frame {float(value):g} must be a frame index (0, 1, 2, ...) for a folder input")
    return int(value)


# --------------------------------------------------------------------------------------- USD


def load_rigid_usd(path: str | os.PathLike[str], *, rest_frame: float | None = None) -> RigidBodies:
    """Read the pieces and their motion from a USD stage (``rest_frame`` is a time code)."""
    from pxr import Tf, Usd, UsdGeom

    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: no such file")
    try:
        stage = Usd.Stage.Open(str(p))
    except Tf.ErrorException as exc:
        first = str(exc).strip().splitlines()[-1] if str(exc).strip() else "unreadable"
        raise InputError(f"{p}: not a readable USD file ({first.strip()})") from None
    if stage is None:
        raise InputError(f"{p}: not a readable USD file")
    prims = [
        prim
        for prim in Usd.PrimRange(stage.GetPseudoRoot(), Usd.TraverseInstanceProxies())
        if prim.IsA(UsdGeom.Mesh)
        and UsdGeom.Imageable(prim).ComputeVisibility() != UsdGeom.Tokens.invisible
        and UsdGeom.Imageable(prim).ComputePurpose() != UsdGeom.Tokens.guide
    ]
    if not prims:
        raise InputError(f"{p}: contains no visible Mesh prim; export the pieces as meshes")
    if len(prims) < 2:
        raise InputError(f"{p}: has one piece only ({prims[0].GetPath()}); a rigid-body fracture needs two or more pieces")
    codes: set[float] = set()
    for prim in prims:
        codes.update(_xform_samples(prim))
        codes.update(UsdGeom.Mesh(prim).GetPointsAttr().GetTimeSamples())
    if len(codes) < 2:
        raise InputError(
            f"{p}: has {'no time samples' if not codes else 'a single time sample'} on the pieces' transforms or points; "
            "export the animation (Blender: tick Animation; Houdini: render a frame range)"
        )
    tc = np.array(sorted(codes), dtype=np.float64)
    if rest_frame is None:
        rest_index = 0
    else:
        hit = np.flatnonzero(np.isclose(tc, float(rest_frame), rtol=0.0, atol=1e-6))
        if not len(hit):
            raise InputError(f"{p}: --rest-frame {float(rest_frame):g} is not a sampled time code; use one of {tc[0]:g} ... {tc[-1]:g}")
        rest_index = int(hit[0])
    caches = [UsdGeom.XformCache(Usd.TimeCode(float(t))) for t in tc]
    names, pieces, motion = [], [], []
    for prim in prims:
        name = str(prim.GetPath())
        mesh = UsdGeom.Mesh(prim)
        world = np.stack([np.array(c.GetLocalToWorldTransform(prim), dtype=np.float64).T for c in caches])
        local_rest = _points(mesh, tc[rest_index], p, name)
        F = _triangles(mesh, len(local_rest), p, name)
        rest = _apply(world[rest_index], local_rest)
        moving = mesh.GetPointsAttr().GetNumTimeSamples() > 1
        if moving:
            # Rigid pieces written as moving points (unpacked geometry): fit each frame's motion.
            A = np.stack([_fit_rigid(rest, _apply(world[i], _points(mesh, t, p, name)), p, name, t) for i, t in enumerate(tc)])
        else:
            A = world @ np.linalg.inv(world[rest_index])
        if np.linalg.det(world[rest_index][:3, :3]) < 0:
            F = F[:, ::-1]
        names.append(name)
        pieces.append(_piece_surface(rest, F, f"{p}: piece {name}"))
        motion.append(A)
    tcps = stage.GetTimeCodesPerSecond() or 24.0
    meta = {
        "fps": float(tcps),
        "up_axis": str(UsdGeom.GetStageUpAxis(stage)),
        "meters_per_unit": float(UsdGeom.GetStageMetersPerUnit(stage)),
        "rest_time_code": float(tc[rest_index]),
    }
    return _bodies(names, pieces, tc / tcps, np.stack(motion, axis=1), rest_index, str(p), meta)


def _xform_samples(prim) -> list[float]:  # noqa: ANN001
    from pxr import UsdGeom

    out: list[float] = []
    while prim and not prim.IsPseudoRoot():
        if prim.IsA(UsdGeom.Xformable):
            out.extend(UsdGeom.Xformable(prim).GetTimeSamples())
        prim = prim.GetParent()
    return out


def _points(mesh, code: float, path: Path, name: str) -> np.ndarray:  # noqa: ANN001
    from pxr import Usd

    pts = mesh.GetPointsAttr().Get(Usd.TimeCode(float(code)))
    if pts is None or len(pts) == 0:
        raise InputError(f"{path}: piece {name} has no points; export it as a mesh")
    return np.asarray(pts, dtype=np.float64).reshape(-1, 3)


def _triangles(mesh, n: int, path: Path, name: str) -> np.ndarray:  # noqa: ANN001
    from pxr import UsdGeom

    counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get() or [], dtype=np.int64)
    idx = np.asarray(mesh.GetFaceVertexIndicesAttr().Get() or [], dtype=np.int64)
    if not len(counts) or counts.sum() != len(idx) or counts.min() < 3 or idx.min() < 0 or idx.max() >= n:
        raise InputError(f"{path}: piece {name} has no valid faces (faceVertexCounts / faceVertexIndices); export it as a polygon mesh")
    starts = np.r_[0, np.cumsum(counts)[:-1]]
    # Fan triangulation of each polygon (Voronoi cut faces are convex).
    rows = [np.stack([idx[s] * np.ones(c - 2, np.int64), idx[s + 1 : s + c - 1], idx[s + 2 : s + c]], axis=1) for s, c in zip(starts, counts)]
    F = np.concatenate(rows)
    if mesh.GetOrientationAttr().Get() == UsdGeom.Tokens.leftHanded:
        F = F[:, ::-1]
    return F


def _apply(A: np.ndarray, X: np.ndarray) -> np.ndarray:
    return X @ A[:3, :3].T + A[:3, 3]


def _fit_rigid(rest: np.ndarray, moved: np.ndarray, path: Path, name: str, code: float) -> np.ndarray:
    """The rigid transform carrying ``rest`` onto ``moved`` (Kabsch); the piece must not deform."""
    if moved.shape != rest.shape:
        raise InputError(f"{path}: piece {name} changes its point count at time code {code:g}; a rigid piece keeps its points")
    a, b = rest.mean(axis=0), moved.mean(axis=0)
    H = (rest - a).T @ (moved - b)
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0
    R = Vt.T @ np.diag([1.0, 1.0, d]) @ U.T
    A = np.eye(4)
    A[:3, :3], A[:3, 3] = R, b - R @ a
    size = float(np.linalg.norm(rest.max(axis=0) - rest.min(axis=0)))
    err = float(np.abs(_apply(A, rest) - moved).max())
    if err > 1e-4 * size:
        raise InputError(f"{path}: piece {name} deforms at time code {code:g} (off a rigid motion by {err:.3g}); rigid-body input needs rigid pieces")
    return A


def _piece_surface(V: np.ndarray, F: np.ndarray, name: str) -> Surface:
    """A closed outward piece: vertices at one position merged, inward winding turned outward."""
    uniq, inverse = np.unique(V, axis=0, return_inverse=True)
    F = inverse.reshape(-1)[F]
    F = F[(F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 0] != F[:, 2])]
    s = Surface.from_arrays(uniq, F, name=name)
    if len(F) and _core.surface_volume(s.vertices, s.faces) < 0:
        s = Surface.from_arrays(uniq, F[:, ::-1], name=name)
    problems = s.problems()
    if problems:
        raise InputError(f"{name} is not a closed surface ({problems[0]}); close it (Blender: Mesh > Clean Up > Fill Holes) or re-cut the object")
    return s


def _bodies(names, pieces, times, motion, rest_index, source, meta) -> RigidBodies:  # noqa: ANN001
    times = np.ascontiguousarray(times, dtype=np.float64)
    if len(times) < 2:
        raise InputError(f"{source}: has {len(times)} frame(s); the motion needs two or more time samples")
    if not np.all(np.diff(times) > 0):
        raise InputError(f"{source}: times are not strictly increasing (first at frame {int(np.argmin(np.diff(times) > 0)) + 1})")
    if len(pieces) < 2:
        raise InputError(f"{source}: has one piece only; a rigid-body fracture needs two or more pieces")
    motion = np.ascontiguousarray(motion, dtype=np.float64)
    R = motion[..., :3, :3]
    off = np.abs(np.einsum("fpki,fpkj->fpij", R, R) - np.eye(3)).max(axis=(2, 3))
    off = np.maximum(off, np.abs(np.linalg.det(R) - 1.0))
    if off.max() > 1e-5:
        f, k = np.unravel_index(int(np.argmax(off)), off.shape)
        raise InputError(
            f"{source}: piece {names[k]} scales, shears or mirrors between the rest pose and frame {f} "
            f"(its motion is {off[f, k]:.3g} off a rotation); rigid-body input needs rigid motion"
        )
    for a in (times, motion):
        a.setflags(write=False)
    return RigidBodies(tuple(names), tuple(pieces), times, motion, int(rest_index), source, dict(meta))


# ------------------------------------------------------------------------------------ folder


def load_rigid_folder(folder: str | os.PathLike[str], *, rest_frame: int | None = None) -> RigidBodies:
    """Read a folder of piece meshes (OBJ/PLY, name order) and its one transforms ``.npz``."""
    d = Path(folder)
    if not d.is_dir():
        raise InputError(f"{d}: no such folder")
    files = sorted(f for f in d.iterdir() if f.suffix.lower() in MESH_SUFFIXES)
    npz = sorted(d.glob("*.npz"))
    if len(npz) != 1:
        raise InputError(f"{d}: holds {len(npz)} .npz files; put exactly one, with transforms (F, pieces, 4, 4) and times (F,)")
    if not files:
        raise InputError(f"{d}: holds no piece meshes ({', '.join(MESH_SUFFIXES)})")
    try:
        with np.load(npz[0], allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (OSError, ValueError, EOFError) as exc:
        raise InputError(f"{npz[0]}: not a readable .npz file ({exc})") from None
    for key in ("transforms", "times"):
        if key not in data:
            raise InputError(f"{npz[0]}: misses {key!r}; give transforms (F, pieces, 4, 4) and times (F,)")
    T = np.asarray(data["transforms"], dtype=np.float64)
    times = np.asarray(data["times"], dtype=np.float64).reshape(-1)
    if T.ndim != 4 or T.shape[2:] != (4, 4) or T.shape[0] != len(times) or T.shape[1] != len(files):
        raise InputError(f"{npz[0]}: transforms have shape {T.shape}, expected ({len(times)}, {len(files)}, 4, 4): one per frame and piece mesh")
    if not (np.isfinite(T).all() and np.isfinite(times).all()):
        raise InputError(f"{npz[0]}: transforms or times are not finite")
    if not np.allclose(T[:, :, 3, :], [0.0, 0.0, 0.0, 1.0], atol=1e-9):
        raise InputError(f"{npz[0]}: transforms' last row is not 0 0 0 1; give column-vector matrices (world = T @ [x, 1]), transposing row-vector ones")
    if len(times) < 2:
        raise InputError(f"{npz[0]}: has {len(times)} frame(s); the motion needs two or more time samples")
    rest_index = 0 if rest_frame is None else int(rest_frame)
    if not 0 <= rest_index < len(times):
        raise InputError(f"{d}: --rest-frame {rest_index} is outside the {len(times)} frames (0 ... {len(times) - 1})")
    names, pieces = [], []
    for k, f in enumerate(files):
        s = load_surface(f, validate=False)
        W = T[rest_index, k]
        if np.linalg.det(W[:3, :3]) <= 0:
            raise InputError(f"{npz[0]}: transform of piece {k} ({f.name}) at the rest frame is not a rotation (determinant ≤ 0)")
        names.append(f.name)
        pieces.append(_piece_surface(_apply(W, s.vertices), s.faces, f"{f}"))
    motion = T @ np.linalg.inv(T[rest_index])[None]
    meta = {"fps": float(1.0 / np.median(np.diff(times)))}
    return _bodies(names, pieces, times, motion, rest_index, str(d), meta)


# -------------------------------------------------------------------------------- conversion


def default_tets(pieces: int) -> int:
    """Lattice tets by default: :data:`TETS_PER_PIECE` per piece, within 3000 … 40000. With fewer
    per piece, refinement moves a crack by a large part of its piece's size (rock strength, the
    worst piece's volume: a bunny cut in 12, 81 % at 500 tets per piece, 91 % at 1000; spot cut
    in 20, 83 % at 1000, 92 % at 2000)."""
    return int(min(max(TETS_PER_PIECE * pieces, 3000), 40000))


TETS_PER_PIECE = 2000
"""Lattice tets per piece :func:`default_tets` aims at."""


def rigid_to_lowres(bodies: RigidBodies, *, tets: int | None = None, tolerance: float = DEFAULT_TOLERANCE) -> RigidLowres:
    """The low-res animation of a rigid-body fracture (see the module documentation); about
    ``tets`` lattice tets (default :func:`default_tets`)."""
    from ..sim import tetmesh

    if bodies.piece_count < 2:
        raise InputError(f"{bodies.source}: has one piece only; a rigid-body fracture needs two or more pieces")
    if tets is None:
        tets = default_tets(bodies.piece_count)
    size = bodies.size
    _check_overlaps(bodies, size)
    offsets = np.cumsum([0] + [len(s.vertices) for s in bodies.pieces])
    whole = Surface.from_arrays(
        np.concatenate([s.vertices for s in bodies.pieces]),
        np.concatenate([s.faces + o for s, o in zip(bodies.pieces, offsets)]),
        name=f"{bodies.source}: the pieces",
    )
    V, T, _ = tetmesh(whole, tets=tets)
    T = np.asarray(T, dtype=np.int64)
    tet_piece, held = _tet_pieces(bodies, V[T].mean(axis=1), size)
    pairs, _ = _core.interior_faces(T, len(V))
    pairs = np.asarray(pairs, dtype=np.int64)
    tet_piece = _absorb_islands(tet_piece, held, pairs)
    empty = np.setdiff1d(np.arange(bodies.piece_count), tet_piece)
    if len(empty):
        more = f" and {len(empty) - 1} more" if len(empty) > 1 else ""
        raise InputError(
            f"{bodies.source}: piece {bodies.names[empty[0]]}{more} holds no lattice tet (thinner than the lattice "
            f"cells); give more --tets (now {len(T)}) or merge it into a neighbour"
        )
    # One node per (lattice node, piece) pair: nodes are duplicated on piece boundaries.
    P = bodies.piece_count
    key = T * P + tet_piece[:, None]
    uniq, inverse = np.unique(key.reshape(-1), return_inverse=True)
    tets_out = inverse.reshape(T.shape)
    origin_lattice, node_piece = uniq // P, uniq % P
    rest = V[origin_lattice]
    frames = np.empty((len(bodies.times), len(rest), 3))
    for p in range(P):
        rows = np.flatnonzero(node_piece == p)
        A = bodies.motion[:, p]
        frames[:, rows] = np.einsum("fij,nj->fni", A[:, :3, :3], rest[rows]) + A[:, None, :3, 3]
    # node_origin: the first node made from each lattice node.
    first = np.full(len(V), -1, dtype=np.int64)
    order = np.arange(len(uniq))[::-1]
    first[origin_lattice[order]] = order
    node_origin = first[origin_lattice]
    cross = tet_piece[pairs[:, 0]] != tet_piece[pairs[:, 1]]
    crack_tets = pairs[cross]
    crack_times = _parting_times(bodies, tet_piece[crack_tets], tolerance * size)
    meta = dict(bodies.meta)
    meta.update(
        {
            "source": f"rigid bodies: {bodies.source}",
            "pieces": list(bodies.names),
            "rest_frame": bodies.rest_index,
            "separation_tolerance": tolerance,
        }
    )
    anim = LowresAnimation.from_arrays(
        rest, tets_out, bodies.times, frames, crack_tets=crack_tets, crack_times=crack_times, node_origin=node_origin, meta=meta
    ).validate()
    tet_piece.setflags(write=False)
    return RigidLowres(anim, tet_piece, bodies)


def _parting_times(bodies: RigidBodies, piece_pairs: np.ndarray, tol: float) -> np.ndarray:
    """Per crack face: the first time its two pieces' relative motion exceeds ``tol`` anywhere in
    the rest bounding box (an affine map's largest move over a box is at a corner), else the last
    time."""
    lo, hi = bodies.bounds()
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    moved = np.einsum("fpij,cj->fpci", bodies.motion[..., :3, :3], corners) + bodies.motion[:, :, None, :3, 3]
    keys, inverse = np.unique(np.sort(piece_pairs, axis=1), axis=0, return_inverse=True)
    out = np.empty(len(keys))
    for k, (a, b) in enumerate(keys):
        dev = np.linalg.norm(moved[:, a] - moved[:, b], axis=-1).max(axis=-1)
        hit = np.flatnonzero(dev > tol)
        out[k] = bodies.times[hit[0]] if len(hit) else bodies.times[-1]
    return out[inverse.reshape(-1)]


def _tet_pieces(bodies: RigidBodies, centroids: np.ndarray, size: float) -> tuple[np.ndarray, np.ndarray]:
    """The piece holding each centroid, the nearest piece for a centroid in none; and whether
    the piece holds it."""
    P = bodies.piece_count
    inside = np.zeros((P, len(centroids)), dtype=bool)
    for p, s in enumerate(bodies.pieces):
        lo, hi = s.bounds()
        near = np.flatnonzero(np.all((centroids >= lo) & (centroids <= hi), axis=1))
        if len(near):
            inside[p, near] = np.asarray(_core.surface_contains(s.vertices, s.faces, np.ascontiguousarray(centroids[near])))
    count = inside.sum(axis=0)
    piece = np.argmax(inside, axis=0).astype(np.int64)
    many = np.flatnonzero(count > 1)
    if len(many):
        # On a shared face both pieces may claim a point: give it to the one it is deepest in.
        # Deeper than the tolerance in two pieces is an overlap.
        depth = np.full((P, len(many)), -np.inf)
        for p in range(P):
            rows = np.flatnonzero(inside[p, many])
            if len(rows):
                depth[p, rows] = _distance(bodies.pieces[p], centroids[many[rows]])
        two = np.sort(depth, axis=0)[-2:]
        worst = int(np.argmax(two[0]))
        if two[0, worst] > OVERLAP_TOLERANCE * size:
            a, b = np.argsort(depth[:, worst])[-2:]
            raise InputError(
                f"{bodies.source}: pieces {bodies.names[min(a, b)]} and {bodies.names[max(a, b)]} overlap (the point "
                f"{np.array2string(centroids[many[worst]], precision=4)} lies {two[0, worst]:.3g} deep inside both, "
                f"{100 * two[0, worst] / size:.2g}% of the object's size); re-cut the object so the pieces only touch"
            )
        piece[many] = np.argmax(depth, axis=0)
    none = np.flatnonzero(count == 0)
    if len(none):
        X = centroids[none]
        bound = np.full(len(none), np.inf)
        for s in bodies.pieces:  # the nearest vertex of any piece bounds the nearest piece
            bound = np.minimum(bound, _distance(s, X, np.zeros(len(none))))
        dist = np.stack([_distance(s, X, bound) for s in bodies.pieces])
        piece[none] = np.argmin(dist, axis=0)
    return piece, count > 0


def _absorb_islands(piece: np.ndarray, held: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """Give each island of tets — a face-connected group of one piece where no centroid lies in
    the piece (tets given to their nearest piece, cut off from it) — to the neighbouring piece it
    shares most faces with, so no lattice speck becomes a fragment of its own."""
    piece = piece.copy()
    for _ in range(4):
        same = pairs[piece[pairs[:, 0]] == piece[pairs[:, 1]]]
        comp = _tet_components(len(piece), same)
        anchored = np.zeros(len(piece), dtype=bool)
        anchored[comp[held]] = True
        cross = pairs[piece[pairs[:, 0]] != piece[pairs[:, 1]]]
        # Votes (island, neighbouring piece), one per shared face.
        both = np.concatenate([cross, cross[:, ::-1]])
        vote = both[~anchored[comp[both[:, 0]]]]
        if not len(vote):
            break
        keys, counts = np.unique(np.stack([comp[vote[:, 0]], piece[vote[:, 1]]], axis=1), axis=0, return_counts=True)
        # Most faces first, then the lower piece: the first row of each island wins.
        order = np.lexsort((keys[:, 1], -counts, keys[:, 0]))
        keys = keys[order]
        first = np.r_[True, keys[1:, 0] != keys[:-1, 0]]
        winner = np.full(len(piece), -1)
        winner[keys[first, 0]] = keys[first, 1]
        moving = winner[comp] >= 0
        piece[moving] = winner[comp[moving]]
    return piece


def _tet_components(n: int, pairs: np.ndarray) -> np.ndarray:
    """(n,) the smallest tet index of each tet's component through ``pairs`` (label propagation)."""
    label = np.arange(n)
    while True:
        low = np.minimum(label[pairs[:, 0]], label[pairs[:, 1]])
        new = label.copy()
        np.minimum.at(new, pairs[:, 0], low)
        np.minimum.at(new, pairs[:, 1], low)
        new = new[new]
        if np.array_equal(new, label):
            return label
        label = new


def _check_overlaps(bodies: RigidBodies, size: float) -> None:
    """Refuse pieces that overlap: a vertex of one piece deep inside another."""
    tol = OVERLAP_TOLERANCE * size
    bounds = [s.bounds() for s in bodies.pieces]
    for q, s in enumerate(bodies.pieces):
        lo, hi = bounds[q]
        for p, other in enumerate(bodies.pieces):
            if p == q:
                continue
            X = other.vertices
            near = np.flatnonzero(np.all((X >= lo + tol) & (X <= hi - tol), axis=1))
            if not len(near):
                continue
            inside = near[np.asarray(_core.surface_contains(s.vertices, s.faces, np.ascontiguousarray(X[near])))]
            if len(inside):
                d = _distance(s, X[inside])
                if d.max() > tol:
                    i = inside[int(np.argmax(d))]
                    raise InputError(
                        f"{bodies.source}: pieces {bodies.names[p]} and {bodies.names[q]} overlap (a vertex of the first lies "
                        f"{d.max():.3g} deep inside the second, {100 * d.max() / size:.2g}% of the object's size, at "
                        f"{np.array2string(X[i], precision=4)}); re-cut the object so the pieces only touch"
                    )


def _distance(surface: Surface, X: np.ndarray, bound: np.ndarray | None = None) -> np.ndarray:
    """(n,) the distance from each point of ``X`` to the closest triangle of ``surface``; where it
    exceeds ``bound`` (n,), any value above ``bound`` may be returned instead.

    Triangles go in spatial groups of :data:`_GROUP`; a group is measured only for the points
    its bounding box may be closer to than the best distance so far (which starts at the
    nearest vertex, a point of the surface)."""
    X = np.asarray(X, dtype=np.float64)
    V, F = surface.vertices, surface.faces
    if not len(X):
        return np.zeros(0)
    best = np.empty(len(X))
    step = max(1, 2_000_000 // max(len(V), 1))
    for i in range(0, len(X), step):
        d = X[i : i + step, None, :] - V[None]
        best[i : i + step] = np.sqrt(np.einsum("nvk,nvk->nv", d, d).min(axis=1))
    limit = best if bound is None else np.minimum(best, bound)
    tri = V[F]
    centre = tri.mean(axis=1)
    order = np.lexsort(tuple(np.floor((centre - centre.min(axis=0)) / (np.ptp(centre, axis=0).max() / 8 + 1e-300)).T[::-1]))
    tri = tri[order]
    for g in range(0, len(tri), _GROUP):
        t = tri[g : g + _GROUP]
        lo, hi = t.min(axis=(0, 1)), t.max(axis=(0, 1))
        gap = np.linalg.norm(np.maximum(np.maximum(lo - X, X - hi), 0.0), axis=1)
        rows = np.flatnonzero(gap < limit)
        for r in range(0, len(rows), 4096):
            sel = rows[r : r + 4096]
            d = _point_triangle(X[sel, None, :], t[None, :, 0], t[None, :, 1], t[None, :, 2]).min(axis=1)
            best[sel] = np.minimum(best[sel], d)
            limit[sel] = np.minimum(limit[sel], d)
    return best


_GROUP = 32
"""Triangles per spatial group in :func:`_distance`."""


def _point_triangle(x: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Distances between points ``x`` (n, 1, 3) and triangles ``a, b, c`` (1, m, 3): the closest
    point by Voronoi regions (Ericson, Real-Time Collision Detection, §5.1.5)."""
    ab, ac = b - a, c - a
    dot = lambda u, v: np.einsum("...k,...k->...", u, v)  # noqa: E731
    ap, bp, cp = x - a, x - b, x - c
    d1, d2, d3, d4, d5, d6 = dot(ab, ap), dot(ac, ap), dot(ab, bp), dot(ac, bp), dot(ab, cp), dot(ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        den = va + vb + vc
        v = np.where(den != 0, vb / den, 0.0)
        w = np.where(den != 0, vc / den, 0.0)
        q = a + ab * v[..., None] + ac * w[..., None]
        # Lower-priority regions first, so the checks Ericson makes first win.
        e = (d4 - d3) + (d5 - d6)
        t = np.where(e != 0, (d4 - d3) / e, 0.0)
        q = np.where(((va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0))[..., None], b + (c - b) * t[..., None], q)
        t = np.where(d2 - d6 != 0, d2 / (d2 - d6), 0.0)
        q = np.where(((vb <= 0) & (d2 >= 0) & (d6 <= 0))[..., None], a + ac * t[..., None], q)
        q = np.where(((d6 >= 0) & (d5 <= d6))[..., None], c, q)
        t = np.where(d1 - d3 != 0, d1 / (d1 - d3), 0.0)
        q = np.where(((vc <= 0) & (d1 >= 0) & (d3 <= 0))[..., None], a + ab * t[..., None], q)
        q = np.where(((d3 >= 0) & (d4 <= d3))[..., None], b, q)
        q = np.where(((d1 <= 0) & (d2 <= 0))[..., None], a, q)
    return np.linalg.norm(x - q, axis=-1)


# ----------------------------------------------------------------------------------- union


def union_surface(bodies: RigidBodies) -> Surface:
    """The union of the pieces at rest as one closed surface, to use as E.

    First the pieces' outer faces (those not lying on another piece), their vertices welded
    within 1e-6 × the object's size: exact when neighbouring pieces share their cut curves'
    vertices. Else manifold3d's boolean union, when it is installed. Either is kept only when it
    is closed, manifold, free of self-intersections and holds the pieces' volume; otherwise this
    raises :class:`~fracref.errors.InputError` saying to give the unbroken mesh as E instead.
    """
    why = []
    for build in (_outer_faces, _boolean_union):
        try:
            E = build(bodies)
        except ImportError:
            why.append("manifold3d is not installed for the boolean union")
            continue
        problems = E.problems(self_intersections=True)
        total = sum(s.volume() for s in bodies.pieces)
        if not problems and abs(E.volume() - total) <= 1e-4 * abs(total):
            return E
        why.append(problems[0] if problems else f"its volume {E.volume():.6g} is not the pieces' {total:.6g}")
    raise InputError(
        f"{bodies.source}: the pieces' union is not a clean closed surface ({'; '.join(why)}); "
        "give the unbroken mesh to refine --surface instead"
    )


def _outer_faces(bodies: RigidBodies) -> Surface:
    """The faces of the pieces that lie on no other piece, vertices welded."""
    V = np.concatenate([s.vertices for s in bodies.pieces])
    tol = 1e-6 * bodies.size
    label = _weld(V, tol)
    offsets = np.cumsum([0] + [len(s.vertices) for s in bodies.pieces])
    keep = []
    for p, s in enumerate(bodies.pieces):
        centre = s.vertices[s.faces].mean(axis=1)
        shared = np.zeros(len(centre), dtype=bool)
        lo, hi = s.bounds()
        for q, other in enumerate(bodies.pieces):
            olo, ohi = other.bounds()
            if q != p and np.all(olo <= hi + tol) and np.all(lo <= ohi + tol):
                shared |= _distance(other, centre, np.full(len(centre), 10 * tol)) <= 10 * tol
        keep.append(label[s.faces[~shared] + offsets[p]])
    F = np.concatenate(keep)
    used, compact = np.unique(F, return_inverse=True)
    return Surface.from_arrays(V[used], compact.reshape(-1, 3), name=f"{bodies.source}: union of the pieces")


def _weld(V: np.ndarray, tol: float) -> np.ndarray:
    """(n,) for each vertex the lowest index of the vertices within about ``tol`` of it
    (transitively): a pair closer than tol/2 per coordinate shares a cell of one of the 8 grids
    of cell ``tol`` shifted by half a cell along each axis."""
    n = len(V)
    label = np.arange(n)
    shifts = [np.array([a, b, c]) * tol / 2 for a in (0, 1) for b in (0, 1) for c in (0, 1)]
    changed = True
    while changed:
        changed = False
        for shift in shifts:
            _, cell = np.unique(np.floor((V + shift) / tol), axis=0, return_inverse=True)
            cell = cell.reshape(-1)
            low = np.full(cell.max() + 1, n)
            np.minimum.at(low, cell, label)
            new = low[cell]
            if (new != label).any():
                label, changed = new, True
    return label


def _boolean_union(bodies: RigidBodies) -> Surface:
    """manifold3d's exact union in double precision; components under 1e-9 of the volume dropped."""
    import manifold3d as m3

    parts = [m3.Manifold(m3.Mesh64(vert_properties=s.vertices, tri_verts=np.asarray(s.faces, np.uint64))) for s in bodies.pieces]
    whole = m3.Manifold.batch_boolean(parts, m3.OpType.Add)
    total = abs(whole.volume())
    V_all, F_all, offset = [np.zeros((0, 3))], [np.zeros((0, 3), np.int64)], 0
    for comp in whole.decompose():
        if abs(comp.volume()) <= 1e-9 * total:
            continue
        mesh = comp.to_mesh64()
        V = np.asarray(mesh.vert_properties, dtype=np.float64)[:, :3]
        V_all.append(V)
        F_all.append(np.asarray(mesh.tri_verts, dtype=np.int64) + offset)
        offset += len(V)
    return Surface.from_arrays(np.concatenate(V_all), np.concatenate(F_all), name=f"{bodies.source}: union of the pieces")
