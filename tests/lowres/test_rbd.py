"""Rigid-body fracture as input (fracref.lowres.rbd, ``fracref convert rbd.usd``): pieces and
transforms in, an ordinary low-res animation out, refined with each fragment moving exactly with
its piece."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh
from pxr import Gf, Usd, UsdGeom, Vt

from fracref.cli import main
from fracref.config import Settings
from fracref.lowres import load_lowres
from fracref.lowres.rbd import load_rigid, rigid_to_lowres, union_surface
from fracref.pipeline import refine
from meshes import mesh_path



# ------------------------------------------------------------------------------ inputs


def box_pieces(nx: int = 2, ny: int = 2, nz: int = 1) -> list[tuple[np.ndarray, np.ndarray]]:
    """A 2 × 2 × 1 box cut by axis planes into nx × ny × nz closed boxes."""
    out = []
    size = np.array([2.0, 2.0, 1.0]) / [nx, ny, nz]
    for i in range(nx):
        for j in range(ny):
            for k in range(nz):
                centre = (np.array([i, j, k]) + 0.5) * size
                m = trimesh.creation.box(extents=size, transform=trimesh.transformations.translation_matrix(centre))
                out.append((np.asarray(m.vertices, float), np.asarray(m.faces, np.int64)))
    return out


def voronoi_pieces(mesh: trimesh.Trimesh, count: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Voronoi cells of seeds inside ``mesh``, cut with manifold3d (as Cell Fracture does); the
    seeds keep apart (half the mean cell's width) so no piece is a sliver."""
    m3 = pytest.importorskip("manifold3d")
    rng = np.random.default_rng(seed)
    solid = m3.Manifold(m3.Mesh(vert_properties=np.asarray(mesh.vertices, np.float32), tri_verts=np.asarray(mesh.faces, np.uint32)))
    lo, hi = mesh.bounds
    apart = 0.5 * (abs(mesh.volume) / count) ** (1 / 3)
    seeds: list[np.ndarray] = []
    while len(seeds) < count:
        p = rng.uniform(lo, hi)
        if _inside(mesh, p) and all(np.linalg.norm(p - q) > apart for q in seeds):
            seeds.append(p)
    pieces = []
    for i, s in enumerate(seeds):
        cell = solid
        for j, t in enumerate(seeds):
            if i != j:
                n = (t - s) / np.linalg.norm(t - s)
                cell = cell.trim_by_plane((-n).tolist(), -float(n @ (s + t) / 2))
        out = cell.to_mesh()
        if len(out.tri_verts):
            pieces.append((np.asarray(out.vert_properties, float)[:, :3], np.asarray(out.tri_verts, np.int64)))
    return pieces


def _inside(mesh: trimesh.Trimesh, p: np.ndarray) -> bool:
    from fracref import _core

    return bool(_core.surface_contains(np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int64), p[None].astype(float))[0])


def throw(pieces, frames: int = 12, start: int = 4, seed: int = 1) -> np.ndarray:  # noqa: ANN001
    """(F, P, 4, 4) column-vector motions: at rest until frame ``start``, then each piece flies
    away from the centre and tumbles about its own centre under gravity."""
    rng = np.random.default_rng(seed)
    allv = np.concatenate([v for v, _ in pieces])
    centre, size = allv.mean(axis=0), float(np.linalg.norm(np.ptp(allv, axis=0)))
    out = np.tile(np.eye(4), (frames, len(pieces), 1, 1))
    for p, (v, _) in enumerate(pieces):
        c = v.mean(axis=0)
        vel = (c - centre) / max(np.linalg.norm(c - centre), 1e-9) * size
        axis = rng.normal(size=3)
        w = rng.uniform(2.0, 6.0)
        for f in range(start, frames):
            dt = (f - start + 1) / 24.0
            R = trimesh.transformations.rotation_matrix(w * dt, axis)[:3, :3]
            out[f, p, :3, :3] = R
            out[f, p, :3, 3] = c + vel * dt + np.array([0.0, 0.0, -4.9 * size]) * dt * dt - R @ c
    return out


def write_blender_usd(path: Path, pieces, motion: np.ndarray, *, animate: bool = True) -> Path:  # noqa: ANN001
    """The layout of Blender's USD exporter: /root/<piece> Xform with a time-sampled
    ``xformOp:transform`` (row-vector matrices), holding the piece's Mesh with its points in the
    object's local frame (here: the rest pose offset by a fixed object transform)."""
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    stage.SetStartTimeCode(1)
    stage.SetEndTimeCode(len(motion))
    stage.SetTimeCodesPerSecond(24)
    root = UsdGeom.Xform.Define(stage, "/root")
    stage.SetDefaultPrim(root.GetPrim())
    for k, (V, F) in enumerate(pieces):
        x = UsdGeom.Xform.Define(stage, f"/root/piece_{k:03d}")
        op = x.AddTransformOp()
        # Blender stores points about the object's origin: the piece centre.
        origin = np.eye(4)
        origin[:3, 3] = V.mean(axis=0)
        frames = range(len(motion)) if animate else [0]
        for f in frames:
            M = Gf.Matrix4d(*(motion[f, k] @ origin).T.ravel().tolist())
            if animate:
                op.Set(M, Usd.TimeCode(f + 1))
            else:
                op.Set(M)
        me = UsdGeom.Mesh.Define(stage, f"/root/piece_{k:03d}/mesh")
        me.CreatePointsAttr(Vt.Vec3fArray.FromNumpy((V - origin[:3, 3]).astype(np.float32)))
        me.CreateFaceVertexCountsAttr(Vt.IntArray([3] * len(F)))
        me.CreateFaceVertexIndicesAttr(Vt.IntArray(np.asarray(F).ravel().tolist()))
    stage.GetRootLayer().Save()
    return path


def small() -> Settings:
    s = Settings()
    s.refine.vertex_budget = 2500
    s.refine.iterations = 3
    return s


# ------------------------------------------------------------------------------ checks


def round_trip(tmp_path: Path, pieces, motion: np.ndarray, tets: int, render: Path | None = None) -> dict:  # noqa: ANN001
    """Convert a Blender-style USD with the CLI, refine it with ``render`` as E (default: the
    union the converter writes), and measure."""
    usd = write_blender_usd(tmp_path / "rbd.usda", pieces, motion)
    out, E = tmp_path / "shot.lowres.npz", tmp_path / "E.obj"
    union = [] if render else ["--surface-out", str(E)]
    assert main(["convert", str(usd), str(out), "--tets", str(tets), *union]) == 0
    E = render or E
    anim = load_lowres(out)
    bodies = load_rigid(usd)
    assert bodies.names == tuple(f"/root/piece_{k:03d}/mesh" for k in range(len(pieces)))
    conv = rigid_to_lowres(bodies, tets=tets)
    assert np.array_equal(conv.anim.tets, anim.tets) and np.array_equal(conv.anim.frames, anim.frames)  # same input, same output
    result = refine(anim, surface=str(E), settings=small())
    v = result.report["validation"]
    size = bodies.size
    # Each crack piece lies in one input piece.
    crack = result.crack
    owner = {}
    for t, cp in enumerate(crack.tet_piece):
        owner.setdefault(int(cp), set()).add(int(conv.tet_piece[t]))
    assert all(len(s) == 1 for s in owner.values())
    parted = np.full(crack.piece_count, -np.inf)
    for (a, b), t in zip(crack.face_pieces, crack.face_times):
        parted[[a, b]] = np.maximum(parted[[a, b]], t)
    offsets = np.cumsum([0] + [len(f.vertices) for f in result.fragments])
    rigid, checked = 0.0, 0
    for i, t, X in result.rig.frames(anim):
        for k, frag in enumerate(result.fragments):
            if t >= parted[frag.piece]:
                (p,) = owner[frag.piece]
                A = motion[i, p]  # the written motion itself (identity at the rest frame 0)
                want = frag.vertices @ A[:3, :3].T + A[:3, 3]
                rigid = max(rigid, float(np.abs(X[offsets[k] : offsets[k + 1]] - want).max()))
                checked += 1
    vol_in = np.array([trimesh.Trimesh(V, F, process=False).volume for V, F in pieces])  # as cut
    vol_out = np.zeros(len(vol_in))
    for frag in result.fragments:
        (p,) = owner[frag.piece]
        vol_out[p] += frag.volume()
    return {
        "validation": v,
        "rigid_over_size": rigid / size,
        "checked": checked,
        "volume_ratio": vol_out / vol_in,
        "bodies": bodies,
        "anim": anim,
    }


def assert_valid_rigid(m: dict) -> None:
    v = m["validation"]
    assert v["all_closed"] and v["all_manifold"] and v["problems"] == []
    assert v["volume_relative_error"] < 1e-6
    assert v["max_gap_before_fracture"] == 0.0
    assert v["crack_intersecting_pairs"] == 0
    assert m["checked"] > 0 and m["rigid_over_size"] <= 1e-6
    assert np.all(np.abs(m["volume_ratio"] - 1.0) <= 0.10), m["volume_ratio"]


# ------------------------------------------------------------------------------ tests


def test_voronoi_sphere_round_trip(tmp_path):
    mesh = trimesh.creation.icosphere(subdivisions=3)
    pieces = voronoi_pieces(mesh, 6, seed=3)
    m = round_trip(tmp_path, pieces, throw(pieces), tets=12000)
    assert_valid_rigid(m)
    assert len(m["bodies"].pieces) == 6


def test_voronoi_real_mesh_round_trip(tmp_path):
    path = mesh_path("spot_low_odedstein.obj")
    mesh = trimesh.load(path, force="mesh")
    mesh.merge_vertices()
    pieces = voronoi_pieces(mesh, 8, seed=0)
    m = round_trip(tmp_path, pieces, throw(pieces, frames=10), tets=16000, render=path)
    assert_valid_rigid(m)
    assert len(m["bodies"].pieces) == 8


def test_nodes_move_rigidly_and_faces_part_when_their_pieces_do(tmp_path):
    """Folder form: pieces 0 and 1 leave at frames 2 and 4; 2 and 3 never part."""
    pieces = box_pieces()
    folder = tmp_path / "pieces"
    folder.mkdir()
    for k, (V, F) in enumerate(pieces):
        trimesh.Trimesh(V, F, process=False).export(folder / f"p{k}.obj")
    F, P = 6, len(pieces)
    motion = np.tile(np.eye(4), (F, P, 1, 1))
    motion[2:, 0, :3, 3] = [[-0.1 * f, 0, 0] for f in range(1, F - 1)]
    R = trimesh.transformations.rotation_matrix(0.3, [0, 0, 1], point=[1.5, 0.5, 0.5])
    motion[4:, 1] = R
    motion[1:, 3, :3, 3] += [0.0, 0.0, 1e-9]  # far under the tolerance: 2 and 3 stay together
    times = np.arange(F) / 24.0
    np.savez(folder / "motion.npz", transforms=motion, times=times)
    out = tmp_path / "a.lowres.npz"
    assert main(["convert", str(folder), str(out), "--tets", "1500"]) == 0
    anim = load_lowres(out)
    conv = rigid_to_lowres(load_rigid(folder), tets=1500)
    assert np.array_equal(conv.anim.frames, anim.frames)
    # Every node moves with its piece.
    node_piece = np.empty(anim.node_count, np.int64)
    node_piece[anim.tets.reshape(-1)] = np.repeat(conv.tet_piece, 4)
    A = motion[:, node_piece]
    want = np.einsum("fnij,nj->fni", A[..., :3, :3], anim.rest_positions) + A[..., :3, 3]
    assert np.abs(anim.frames - want).max() < 1e-12
    # Twins on piece boundaries, none inside a piece.
    for t0, t1 in anim.crack_tets:
        assert conv.tet_piece[t0] != conv.tet_piece[t1]
    pairs = np.sort(conv.tet_piece[anim.crack_tets], axis=1)
    expected = {(0, 1): times[2], (0, 2): times[2], (0, 3): times[2], (1, 3): times[4], (1, 2): times[4], (2, 3): times[-1]}
    seen = set()
    for (a, b), t in zip(pairs, anim.crack_times):
        assert t == expected[(a, b)], (a, b, t)
        seen.add((a, b))
    assert {(0, 1), (0, 2), (1, 3), (2, 3)} <= seen
    # Pieces sit in the 2 × 2 box quadrants: each tet's centroid lies in (or next to) its piece.
    centre = anim.rest_positions[anim.tets].mean(axis=1)
    quadrant = (centre[:, 0] > 1.0).astype(int) * 2 + (centre[:, 1] > 1.0).astype(int)
    assert np.mean(quadrant == conv.tet_piece) > 0.99


def test_any_xform_stack_rest_frame_and_moving_points(tmp_path):
    """Transforms on the Mesh (translate, orient) under a scaled, moved parent, or rigidly
    moving points (unpacked geometry); the rest pose at --rest-frame."""
    pieces = box_pieces()
    motion = throw(pieces, frames=8, start=3)
    stage = Usd.Stage.CreateNew(str(tmp_path / "stack.usda"))
    parent = UsdGeom.Xform.Define(stage, "/obj")
    parent.AddTranslateOp().Set(Gf.Vec3d(5.0, 0.0, 0.0))
    parent.AddScaleOp().Set(Gf.Vec3f(2.0, 2.0, 2.0))
    for k, (V, F) in enumerate(pieces):
        me = UsdGeom.Mesh.Define(stage, f"/obj/p{k}")
        me.CreateFaceVertexCountsAttr(Vt.IntArray([3] * len(F)))
        me.CreateFaceVertexIndicesAttr(Vt.IntArray(F.ravel().tolist()))
        if k == 3:  # unpacked geometry: the points themselves move
            for f in range(len(motion)):
                moved = V @ motion[f, k, :3, :3].T + motion[f, k, :3, 3]
                me.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(moved.astype(np.float32)), Usd.TimeCode(f))
            continue
        me.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(V.astype(np.float32)))
        tr = me.AddTranslateOp(precision=UsdGeom.XformOp.PrecisionDouble)
        rot = me.AddOrientOp(precision=UsdGeom.XformOp.PrecisionDouble)
        for f in range(len(motion)):
            A = motion[f, k]
            tr.Set(Gf.Vec3d(*A[:3, 3]), Usd.TimeCode(f))
            rot.Set(Gf.Matrix4d(*A.T.ravel().tolist()).ExtractRotation().GetQuat(), Usd.TimeCode(f))
    stage.GetRootLayer().Save()
    shift = np.array([5.0, 0.0, 0.0])
    for rest in (0, 5):
        bodies = load_rigid(tmp_path / "stack.usda", rest_frame=rest)
        assert bodies.rest_index == rest and len(bodies.times) == len(motion)
        for k in range(len(pieces)):
            X = bodies.pieces[k].vertices
            A0 = motion[rest, k]
            local = ((X - shift) / 2.0 - A0[:3, 3]) @ A0[:3, :3]  # R^T (x - t), row-wise
            assert np.abs(local - np.round(local * 2) / 2).max() < 1e-5  # box corners at rest
            for f in range(len(motion)):
                want = 2.0 * (local @ motion[f, k, :3, :3].T + motion[f, k, :3, 3]) + shift
                assert np.abs(bodies.world(k, X, f) - want).max() < 1e-5
    anim = rigid_to_lowres(load_rigid(tmp_path / "stack.usda", rest_frame=5), tets=1200).anim
    assert anim.meta["rest_frame"] == 5 and anim.frame_count == len(motion)


def test_union_surface_is_the_whole_object():
    pieces = box_pieces()
    motion = throw(pieces, frames=3)
    from fracref.lowres.rbd import RigidBodies
    from fracref.surface import Surface

    bodies = RigidBodies(
        tuple(str(k) for k in range(4)), tuple(Surface.from_arrays(V, F) for V, F in pieces), np.arange(3.0), motion, 0, "boxes"
    )
    E = union_surface(bodies)  # the outer faces: the boxes share their cut faces exactly
    assert E.problems(self_intersections=True) == [] and abs(E.volume() - 4.0) < 1e-12
    assert len(E.faces) == 32  # the outside only: 16 unit squares, 2 triangles each


def _open_piece(pieces):  # noqa: ANN001
    V, F = pieces[0]
    return [(V, F[1:])] + pieces[1:]


def _overlapping(shift):  # noqa: ANN001
    def make(pieces):  # noqa: ANN001
        V, F = pieces[1]
        return pieces[:1] + [(V + shift, F)] + pieces[2:]

    return make


@pytest.mark.parametrize(
    ("make", "animate", "fragment"),
    [
        (_open_piece, True, "is not a closed surface"),
        (_overlapping([0.25, -0.3, 0.1]), True, "overlap"),  # a corner deep inside another piece
        (_overlapping([0.0, -0.3, 0.0]), True, "overlap"),  # corners on the other's faces
        (lambda p: p, False, "no time samples"),
        (lambda p: p[:1], True, "one piece only"),
    ],
)
def test_bad_input_is_one_line_exit_2_nothing_written(tmp_path, capsys, make, animate, fragment):
    pieces = make(box_pieces())
    usd = write_blender_usd(tmp_path / "bad.usda", pieces, throw(pieces, frames=5), animate=animate)
    out, E = tmp_path / "out.lowres.npz", tmp_path / "E.obj"
    code = main(["convert", str(usd), str(out), "--tets", "1500", "--surface-out", str(E)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and fragment in err and len(err.splitlines()) == 1, err
    assert str(usd) in err
    assert not out.exists() and not E.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.usda"]


def test_rigid_options_refused_for_a_lowres_input(tmp_path, capsys):
    pieces = box_pieces()
    folder = tmp_path / "pieces"
    folder.mkdir()
    for k, (V, F) in enumerate(pieces):
        trimesh.Trimesh(V, F, process=False).export(folder / f"p{k}.obj")
    np.savez(folder / "m.npz", transforms=throw(pieces, frames=4), times=np.arange(4.0))
    a = tmp_path / "a.lowres.npz"
    assert main(["convert", str(folder), str(a), "--tets", "1200", "--rest-frame", "2"]) == 0
    assert load_lowres(a).meta["rest_frame"] == 2
    assert main(["convert", str(a), str(tmp_path / "b.npz"), "--tets", "100"]) == 2
    assert "apply to rigid-body input" in capsys.readouterr().err
    assert main(["convert", str(folder), str(a), "--rest-frame", "9"]) == 2
    assert "outside the 4 frames" in capsys.readouterr().err


def test_unreadable_usd_and_a_one_piece_folder_are_refused(tmp_path, capsys):
    bad = tmp_path / "bad.usda"
    bad.write_text("#usda 1.0\ndef Xform \"root\" {\n")
    out = tmp_path / "out.lowres.npz"
    assert main(["convert", str(bad), str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "not a readable USD file" in err and len(err.splitlines()) == 1
    folder = tmp_path / "one"
    folder.mkdir()
    V, F = box_pieces()[0]
    trimesh.Trimesh(V, F, process=False).export(folder / "p0.obj")
    np.savez(folder / "m.npz", transforms=np.tile(np.eye(4), (3, 1, 1, 1)), times=np.arange(3.0))
    assert main(["convert", str(folder), str(out)]) == 2
    assert "one piece only" in capsys.readouterr().err
    for k, (V, F) in enumerate(box_pieces()[1:], start=1):
        trimesh.Trimesh(V, F, process=False).export(folder / f"p{k}.obj")
    T = np.tile(np.eye(4), (3, 4, 1, 1))
    T[2, 1, :3, :3] *= 1.5  # piece 1 grows: not a rigid motion
    np.savez(folder / "m.npz", transforms=T, times=np.arange(3.0))
    assert main(["convert", str(folder), str(out)]) == 2
    assert "p1.obj scales, shears or mirrors between the rest pose and frame 2" in capsys.readouterr().err
    assert not out.exists()


def test_a_piece_thinner_than_the_lattice_is_refused(tmp_path, capsys):
    big = trimesh.creation.box(bounds=[[0.0, 0.0, 0.0], [1.98, 2.0, 1.0]])
    sliver = trimesh.creation.box(bounds=[[1.98, 0.0, 0.0], [2.0, 2.0, 1.0]])
    pieces = [(np.asarray(m.vertices, float), np.asarray(m.faces, np.int64)) for m in (big, sliver)]
    usd = write_blender_usd(tmp_path / "thin.usda", pieces, throw(pieces, frames=4))
    out = tmp_path / "out.lowres.npz"
    assert main(["convert", str(usd), str(out), "--tets", "1200"]) == 2
    err = capsys.readouterr().err
    assert "piece /root/piece_001/mesh holds no lattice tet" in err and not out.exists()
