"""Stages ①–⑦ chained: fracref.pipeline.refine, fracref refine, fracref demo."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest

from fracref.cli import main
from fracref.config import Settings
from fracref.export import usd_problems
from fracref.lowres import save_lowres, split_block
from fracref.pipeline import STAGES, cage_surface, refine
from fracref.surface import Surface
from noisecrack import deviation, noise_crack
from regions import thirds

BOX_FACES = np.array(
    [[0, 2, 1], [1, 2, 3], [4, 5, 6], [5, 7, 6], [0, 1, 4], [1, 5, 4],
     [2, 6, 3], [3, 6, 7], [0, 4, 2], [2, 4, 6], [1, 3, 5], [3, 7, 5]]
)


def box(lo, hi, name="inner box") -> Surface:
    V = np.array([[x, y, z] for z in (lo[2], hi[2]) for y in (lo[1], hi[1]) for x in (lo[0], hi[0])], dtype=float)
    return Surface.from_arrays(V, BOX_FACES, name=name)


def usd_fragment_meshes(path) -> list[tuple[np.ndarray, np.ndarray]]:  # noqa: ANN001
    """Every mesh of a written USD file, read back with pxr: (rest positions, triangles)."""
    from pxr import Usd, UsdGeom

    meshes, stage = [], Usd.Stage.Open(str(path))
    for prim in stage.Traverse():
        if prim.IsA(UsdGeom.Mesh):
            mesh = UsdGeom.Mesh(prim)
            assert mesh.GetOrientationAttr().Get() == UsdGeom.Tokens.rightHanded, prim.GetPath()
            counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get())
            assert len(counts) and np.all(counts == 3), prim.GetPath()
            F = np.asarray(mesh.GetFaceVertexIndicesAttr().Get(), dtype=np.int64).reshape(-1, 3)
            rest = np.asarray(UsdGeom.PrimvarsAPI(prim).GetPrimvar("rest").Get(), dtype=np.float64)
            meshes.append((rest, F))
    return meshes


def assert_fragments_tile(path, volume: float | None) -> int:  # noqa: ANN001
    """The USD file's fragments, from the file alone: each closed and consistently oriented
    (every directed edge once, its reverse once: every edge in exactly two faces, traversed
    oppositely), of positive volume, and (given E's ``volume``) their volumes summing to it.
    Returns the fragment count."""
    meshes = usd_fragment_meshes(path)
    total = 0.0
    for k, (V, F) in enumerate(meshes):
        directed = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
        assert np.all(directed[:, 0] != directed[:, 1]), f"fragment {k}: degenerate face"
        edges = {tuple(e) for e in directed.tolist()}
        assert len(edges) == len(directed), f"fragment {k}: a directed edge in two faces (orientation flips or > 2 faces)"
        assert edges == {(b, a) for a, b in edges}, f"fragment {k}: an edge in one face only (a hole)"
        vol = float(np.einsum("ij,ij->i", V[F[:, 0]], np.cross(V[F[:, 1]], V[F[:, 2]])).sum() / 6)
        assert vol > 0, f"fragment {k}: volume {vol}"
        total += vol
    if volume is not None:
        assert total == pytest.approx(volume, rel=1e-5)  # rest positions are float32
    return len(meshes)


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    """Three pieces meeting at a junction in a 2 × 2 × 1 block, and a box E inside the cage."""
    anim = split_block((8, 8, 4), spacing=0.25, label=thirds, frames=9, separate_at=[0.3, 0.4, 0.5])
    folder = tmp_path_factory.mktemp("scene")
    path = save_lowres(anim, folder / "three.lowres.npz")
    surface = box([0.1, 0.1, 0.1], [1.9, 1.9, 0.9])
    mesh = folder / "inner.obj"
    V, F = surface.vertices, surface.faces
    mesh.write_text("".join(f"v {x} {y} {z}\n" for x, y, z in V) + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in F))
    return anim, path, surface, mesh


def small() -> Settings:
    s = Settings()
    s.refine.vertex_budget = 3000
    s.refine.iterations = 3
    return s


def test_refine_report_and_validity(scene, tmp_path):
    anim, _, surface, _ = scene
    s = small()
    s.output.usd = str(tmp_path / "out.usda")
    seen = []
    start = time.perf_counter()
    result = refine(anim, surface=surface, settings=s, progress=lambda stage, msg: seen.append(stage))
    wall = time.perf_counter() - start
    r = result.report
    # Every stage ran and was timed; the stages fit in the total, the total in this call's time.
    assert set(r["stages"]) == set(STAGES) and all(v > 0 for v in r["stages"].values())
    assert sum(r["stages"].values()) <= r["total_seconds"] <= wall
    assert r["fragments"] == 3 == len(result.fragments)
    assert r["output_vertices"] == result.fragments.vertex_count and r["output_faces"] == result.fragments.face_count
    assert r["crack_vertices"] == len(result.refined.vertices) > len(result.crack.vertices)
    v = r["validation"]
    assert v["all_closed"] and v["all_manifold"] and v["problems"] == []
    assert v["volume_relative_error"] < 1e-6
    assert v["max_gap_before_fracture"] == 0.0
    assert v["crack_intersecting_pairs"] == 0
    assert 0 < r["mean_strength"]["refined"] <= 1 and 0 < r["mean_strength"]["lowres"] <= 1
    assert seen[::2] == list(STAGES)  # each stage reports its start, then its end
    assert usd_problems(result.outputs["usd"]) == []
    assert assert_fragments_tile(result.outputs["usd"], 1.8 * 1.8 * 0.8) == 3


def test_same_seed_same_result(scene):
    anim, _, surface, _ = scene
    a = refine(anim, surface=surface, settings=small())
    b = refine(anim, surface=surface, settings=small())
    assert np.array_equal(a.refined.vertices, b.refined.vertices)
    assert all(np.array_equal(x.vertices, y.vertices) for x, y in zip(a.fragments, b.fragments))


def test_cli_refine_writes_every_format_and_the_report(scene, tmp_path, capsys):
    _, path, _, mesh = scene
    out = tmp_path / "shot"
    out.mkdir()
    code = main([
        "refine", str(path), "--surface", str(mesh), "-o", str(out / "a.usdc"),
        "--obj-seq", str(out / "obj"), "--ply-seq", str(out / "ply"), "--fragments", str(out / "frag"),
        "--vertex-budget", "2000", "--refine-iterations", "2", "--report", str(out / "report.json"),
    ])
    assert code == 0, capsys.readouterr().err
    report = json.loads((out / "report.json").read_text())
    for key in ("stages", "total_seconds", "fragments", "output_vertices", "output_faces", "crack_vertices", "validation", "mean_strength"):
        assert key in report
    assert set(report["stages"]) == set(STAGES)
    assert report["settings"]["refine"]["vertex_budget"] == 2000
    assert usd_problems(out / "a.usdc") == []
    assert assert_fragments_tile(out / "a.usdc", 1.8 * 1.8 * 0.8) == report["fragments"] == 3
    assert len(list((out / "obj").glob("frame_*.obj"))) == 9 and len(list((out / "ply").glob("frame_*.ply"))) == 9
    assert (out / "frag" / "fragments.json").is_file()


def test_config_precedence(scene, tmp_path, capsys):
    _, path, _, _ = scene
    cfg = tmp_path / "shot.toml"
    cfg.write_text('[refine]\nvertex_budget = 1234\nseed = 7\n[strength]\npreset = "wood"\n')
    assert main(["refine", "--config", str(cfg), "--vertex-budget", "999", "--dump-config"]) == 0
    text = capsys.readouterr().out
    assert "vertex_budget = 999" in text and "seed = 7" in text and 'preset = "wood"' in text
    assert main(["refine", "--dump-config"]) == 0
    assert "vertex_budget = 100000" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["{missing}"], "no such file"),
        (["{anim}", "--surface", "{missing_mesh}"], "no such file"),
        (["{anim}", "--surface", "{bad_mesh}"], "contains no triangles"),
        (["{anim}", "--surface", "{far_mesh}"], "does not fit the animation's rest pose"),
        (["{anim}", "--strength", "granite"], "unknown strength preset 'granite'"),
        (["{anim}", "--config", "{bad_config}"], "unknown key [refine] budget"),
    ],
)
def test_bad_input_is_one_line_exit_2_nothing_written(scene, tmp_path, capsys, args, fragment):
    _, path, _, _ = scene
    (tmp_path / "bad.obj").write_text("this is not a mesh\n")
    far = box([10, 10, 10], [11, 11, 11], name="far")
    (tmp_path / "far.obj").write_text("".join(f"v {x} {y} {z}\n" for x, y, z in far.vertices) + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in far.faces))
    (tmp_path / "bad.toml").write_text("[refine]\nbudget = 3\n")
    names = {
        "missing": tmp_path / "none.lowres.npz", "anim": path, "missing_mesh": tmp_path / "none.obj",
        "bad_mesh": tmp_path / "bad.obj", "far_mesh": tmp_path / "far.obj", "bad_config": tmp_path / "bad.toml",
    }
    argv = ["refine"] + [a.format(**names) for a in args] + ["-o", str(tmp_path / "out.usda")]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert fragment in err and err.count("\n") == 0 and "Traceback" not in err
    assert not (tmp_path / "out.usda").exists()


def test_default_surface_gives_no_zero_area_face(scene):
    """With the default E (the tet boundary moved inward), a crack edge along the bisector of a
    cage edge passes a hair from E's crease there: the cut leaves a needle beside three cut
    points on one line. The sliver flip must not join those three into a face that is flat
    in float64 (it looked fine in float32), which blocked the needle's collapse and left a
    zero-area face (issue #21)."""
    anim, _, _, _ = scene
    result = refine(anim, settings=small())
    assert result.report["validation"]["problems"] == []
    for f in result.fragments:
        V, F = np.asarray(f.vertices), np.asarray(f.faces)
        for W in (V, V.astype(np.float32).astype(np.float64)):
            p = W[F]
            area2 = np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
            assert (area2 > 1e-12 * np.ptp(W, axis=0).max() ** 2).all()


def test_default_surface_is_the_tet_boundary(scene):
    anim, _, _, _ = scene
    cage = cage_surface(anim).validate()
    assert cage.volume() == pytest.approx(4.0)


def test_the_tet_boundary_given_as_the_surface_is_cut_cleanly(scene, tmp_path):
    """E given as the tet mesh's own boundary (``--surface shot.msh``): the crack's boundary
    would slide on E itself; E is taken slightly inside, said in the report, and the fragments
    are valid in the written file."""
    anim, path, _, _ = scene
    cage = cage_surface(anim).validate()
    s = Settings()
    s.refine.vertex_budget = 3000
    s.output.usd = str(tmp_path / "cage.usdc")
    result = refine(path, surface=cage, settings=s)
    assert result.report["validation"]["problems"] == []
    assert any("tet boundary itself" in n for n in result.report["surface"]["notes"])
    assert result.surface.volume() < cage.volume()
    assert assert_fragments_tile(s.output.usd, result.surface.volume()) == 3


def test_an_animation_that_never_breaks_gives_the_surface_whole(tmp_path):
    """Nothing separated (a drop too gentle to break the object): E comes out whole, as one
    fragment that follows the low-res motion, and the report says why."""
    anim = split_block((4, 4, 4), spacing=0.25, label=lambda c: np.zeros(len(c), dtype=int), frames=5, separate_at=0.5)
    path = save_lowres(anim, tmp_path / "whole.lowres.npz")
    surface = box([0.1, 0.1, 0.1], [0.9, 0.9, 0.9])
    s = Settings()
    s.output.usd = str(tmp_path / "whole.usdc")
    result = refine(path, surface=surface, settings=s)
    assert result.report["validation"]["problems"] == []
    assert len(result.refined.faces) == 0
    assert any("never breaks" in n for n in result.report["surface"]["notes"])
    assert assert_fragments_tile(s.output.usd, surface.volume()) == 1


def test_demo_end_to_end(tmp_path, capsys):
    out = tmp_path / "demo"
    code = main(["demo", "-o", str(out), "--scene", "clay", "--tets", "400", "--vertex-budget", "3000",
                 "--duration", "0.5", "--fps", "12", "--no-preview", "--obj-seq"])
    assert code == 0, capsys.readouterr().err
    report = json.loads((out / "report.json").read_text())
    assert report["validation"]["max_gap_before_fracture"] == 0.0
    assert usd_problems(out / "clay.usdc") == []
    assert assert_fragments_tile(out / "clay.usdc", None) == report["fragments"] >= 1
    assert len(list((out / "obj").glob("frame_*.obj"))) == report["lowres"]["frames"]  # asked for
    assert not (out / "ply").exists()  # not asked for
    assert (out / "fragments" / "fragments.glb").is_file() and (out / "fragments" / "fragments.json").is_file()
    printed = capsys.readouterr().out
    assert str(out) in printed and "clay.usdc" in printed


def _noise_baseline_strength(result, settings: Settings, surface: Surface) -> float:
    """Mean strength of today's industry crack (tests/noisecrack.py): the low-res crack
    subdivided to our vertex count and displaced along its normals by fractal noise of our
    crack's RMS deviation, measured like ours."""
    from fracref.pipeline import _strength_field, mean_strength

    noisy = noise_crack(result.anim, surface, deviation(result.refined, result.crack), len(result.refined.vertices))
    return mean_strength(_strength_field(settings, result.crack), surface, noisy.vertices, noisy.faces)


@pytest.mark.parametrize("seed", [1, 2])
def test_refined_crack_finds_the_weak_rock_within_the_stress_band(scene, seed):
    anim, _, surface, _ = scene
    s = Settings()
    s.strength.preset = "rock"
    s.strength.seed = seed
    s.refine.vertex_budget = 3000
    result = refine(anim, surface=surface, settings=s)
    m = result.report["mean_strength"]
    # Clearly weaker than the low-res crack and than noise of the same amplitude on it.
    assert m["refined"] < m["lowres"] - 0.05
    assert m["refined"] < _noise_baseline_strength(result, s, surface) - 0.05
    # Within the stress band: no vertex farther than w from its point on the low-res crack.
    from fracref.field.separation import default_width

    refined, crack = result.refined, result.crack
    corr = np.einsum("vk,vkd->vd", refined.vertex_source_bary, crack.vertices[crack.faces[refined.vertex_source_face]])
    assert np.linalg.norm(refined.vertices - corr, axis=1).max() < default_width(crack)
    assert result.report["validation"]["problems"] == []
