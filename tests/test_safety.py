"""Issue 20: never lose a user's files, stop when asked, refuse bad input before computing.

Fuzzing (hypothesis) for the folder writer, the settings checks and low-res arrays; each file
case of the issue as a regression test; interrupt tests that send SIGINT and SIGTERM at several
points of small runs and look for leftovers and exit codes 130/143.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import fracref
from fracref import _core
from fracref.atomic import allow_merge, atomic_dir, atomic_file, check_folder, protect, remove_temporaries
from fracref.cli import main
from fracref.cli.checks import vertex_budget_cap
from fracref.cli.refine import check_settings
from fracref.config import Settings
from fracref.errors import InputError
from fracref.export import usd_problems
from fracref.lowres import load_animation, save_lowres, save_pvd, split_block
from fracref.surface import Surface
from regions import thirds

# Where this test process found fracref (an installed package or an editable checkout with its
# built module): the interrupted subprocesses import the same one.
PYTHON = Path(fracref.__file__).resolve().parent.parent

BOX_FACES = np.array(
    [[0, 2, 1], [1, 2, 3], [4, 5, 6], [5, 7, 6], [0, 1, 4], [1, 5, 4],
     [2, 6, 3], [3, 6, 7], [0, 4, 2], [2, 4, 6], [1, 3, 5], [3, 7, 5]]
)


def write_box_obj(path: Path, lo, hi) -> Path:
    V = np.array([[x, y, z] for z in (lo[2], hi[2]) for y in (lo[1], hi[1]) for x in (lo[0], hi[0])], dtype=float)
    path.write_text("".join(f"v {float(x)!r} {float(y)!r} {float(z)!r}\n" for x, y, z in V) + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in BOX_FACES))
    return path


def temporaries(folder: Path) -> list[Path]:
    """Anything a writer left behind: hidden temporaries, ``.tmp``/``.old`` names."""
    return [p for p in folder.rglob("*") if p.name.startswith(".") or ".tmp" in p.name or p.name.endswith(".old")]


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def one_line_error(capsys, code: int, expected: int = 2) -> str:
    err = capsys.readouterr().err.strip()
    assert code == expected, err
    assert err.count("\n") == 0 and "Traceback" not in err, err
    return err


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    """Three pieces of a 2 × 2 × 1 block, its .lowres.npz and a box E inside the cage (OBJ)."""
    anim = split_block((8, 8, 4), spacing=0.25, label=thirds, frames=9, separate_at=[0.3, 0.4, 0.5])
    folder = tmp_path_factory.mktemp("scene")
    path = save_lowres(anim, folder / "three.lowres.npz")
    mesh = write_box_obj(folder / "inner.obj", [0.1, 0.1, 0.1], [1.9, 1.9, 0.9])
    return anim, path, mesh


@pytest.fixture(scope="module")
def rock(tmp_path_factory) -> Path:
    """A small rock smash (the issue's ok.lowres.npz, shorter)."""
    from fracref.sim import simulate

    anim = simulate("builtin:rock", scenario="smash", tets=800, duration=0.6, fps=30.0, seed=0)
    return save_lowres(anim, tmp_path_factory.mktemp("rock") / "ok.lowres.npz")


# ---------------------------------------------------------------- the folder writer (fuzzed)

names = st.builds(lambda a, b: a + b, st.text(alphabet="abcdefgh_0123", min_size=1, max_size=6), st.sampled_from(["", ".obj", ".json"]))


@settings(max_examples=60, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    existing=st.dictionaries(names, st.binary(max_size=8), max_size=5),
    written=st.dictionaries(names, st.binary(min_size=1, max_size=8), min_size=1, max_size=5),
    merge=st.booleans(),
    fail=st.booleans(),
    exists=st.booleans(),
)
def test_folder_writer_never_deletes_or_overwrites_what_it_did_not_create(tmp_path, existing, written, merge, fail, exists):
    case = tmp_path / f"case{len(list(tmp_path.iterdir()))}"
    case.mkdir()
    target = case / "out"
    if exists or existing:
        target.mkdir()
        for name, data in existing.items():
            (target / name).write_bytes(data)
    before = snapshot(case)
    refused = bool(existing) and not merge
    try:
        with atomic_dir(target, merge=merge) as tmp:
            for name, data in written.items():
                (tmp / name).write_bytes(data)
            if fail:
                raise RuntimeError("writer failed")
    except InputError:
        assert refused
    except RuntimeError:
        assert fail and not refused
    else:
        assert not fail and not refused
    after = snapshot(case)
    assert not temporaries(case)
    if refused or fail:
        assert after == before
    else:
        for name, data in existing.items():  # the user's files: untouched unless fracref writes that name
            assert after[f"out/{name}"] == (written[name] if name in written else data)
        for name, data in written.items():
            assert after[f"out/{name}"] == data
        assert set(after) == {f"out/{n}" for n in {*existing, *written}}


def test_outputs_get_the_umask_permissions(tmp_path):
    old = os.umask(0o027)
    try:
        with atomic_file(tmp_path / "a.txt") as tmp:
            tmp.write_text("x")
        with atomic_dir(tmp_path / "d") as tmp:
            (tmp / "f.txt").write_text("x")
    finally:
        os.umask(old)
    assert (tmp_path / "a.txt").stat().st_mode & 0o777 == 0o640
    assert (tmp_path / "d").stat().st_mode & 0o777 == 0o750
    assert (tmp_path / "d" / "f.txt").stat().st_mode & 0o777 == 0o640


def test_nothing_commits_after_a_cancel_request_and_inputs_are_protected(tmp_path):
    try:
        with pytest.raises(KeyboardInterrupt):
            with atomic_file(tmp_path / "a.txt") as tmp:
                tmp.write_text("x")
                _core.cancel_request()
        with pytest.raises(KeyboardInterrupt):
            with atomic_dir(tmp_path / "d") as tmp:
                (tmp / "f").write_text("x")
    finally:
        _core.cancel_reset()
    assert sorted(p.name for p in tmp_path.iterdir()) == []
    (tmp_path / "in.txt").write_text("input")
    with protect([tmp_path / "in.txt"]):
        with pytest.raises(InputError, match="input of this run"):
            with atomic_file(tmp_path / "in.txt") as tmp:
                tmp.write_text("output")
        (tmp_path / "d").mkdir()
        os.symlink(tmp_path / "in.txt", tmp_path / "d" / "f")
        with allow_merge(), pytest.raises(InputError, match="input of this run"):
            with atomic_dir(tmp_path / "d") as tmp:
                (tmp / "f").write_text("output")
    assert (tmp_path / "in.txt").read_text() == "input"
    assert not temporaries(tmp_path) and remove_temporaries() == []


def test_current_folder_is_refused_or_merged_in_place(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    Path("mine.txt").write_text("keep")
    with pytest.raises(InputError, match="not empty"):
        check_folder(".")
    with atomic_dir(".", merge=True) as tmp:
        (tmp / "frame_0000.obj").write_text("o")
    assert sorted(os.listdir(".")) == ["frame_0000.obj", "mine.txt"]
    assert not list(tmp_path.parent.glob(".*old*"))


# ---------------------------------------------------------------- options (fuzzed)

floats = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([0.0, -0.0, 1.0, -1.0, 1e-300, 1e300]))
ints = st.one_of(st.integers(min_value=-(2**70), max_value=2**70), st.sampled_from([0, 1, -1, 2**64, 10**9]))


@settings(max_examples=200, deadline=None, derandomize=True)
@given(
    scale=floats, contrast=floats, s_min=floats, band=floats, target=floats, mpu=floats,
    budget=ints, iterations=ints, candidates=ints, seed=ints, sseed=ints,
    up=st.sampled_from(["", "y", "Z", "x", "up", "Y "]), preset=st.sampled_from(["rock", "glass", "granite", "", "x.npy"]),
)
def test_settings_are_accepted_only_in_their_documented_range(scale, contrast, s_min, band, target, mpu, budget, iterations, candidates, seed, sseed, up, preset):
    s = Settings()
    s.strength.scale, s.strength.contrast, s.strength.s_min, s.strength.seed, s.strength.preset = scale, contrast, s_min, sseed, preset
    s.field.band_width, s.refine.target_edge, s.output.meters_per_unit, s.output.up_axis = band, target, mpu, up
    s.refine.vertex_budget, s.refine.iterations, s.refine.candidates, s.refine.seed = budget, iterations, candidates, seed
    try:
        check_settings(s, lambda section, key: f"--{section}-{key}")
    except InputError as exc:
        msg = str(exc)
        assert "\n" not in msg and msg.startswith("--")
        return
    finite = np.isfinite([scale, contrast, s_min, band, target, mpu]).all()
    assert finite and scale >= 0 and 0 <= contrast <= 1 and 0 < s_min <= 1 and band >= 0 and target >= 0 and mpu >= 0
    assert 1 <= budget and 0 <= iterations <= 64 and 0 <= candidates <= 1000 and 0 <= seed < 2**64 and 0 <= sseed < 2**32
    assert up.upper() in ("", "Y", "Z") and preset in ("rock", "glass")


def test_vertex_budget_cap_from_memory():
    vertex_budget_cap("--vertex-budget", 10_000, available=4 * 2**30)
    with pytest.raises(InputError, match=r"--vertex-budget 1,000,000,000: would need about .* GiB .* at most about [\d,]+ crack vertices"):
        vertex_budget_cap("--vertex-budget", 10**9, available=4 * 2**30)


# ---------------------------------------------------------------- low-res arrays (fuzzed)


@settings(max_examples=25, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    data=st.data(),
    nodes=st.integers(0, 6),
    tets=st.integers(0, 3),
    frames=st.integers(0, 3),
    poison=st.sampled_from([None, np.nan, np.inf, 1e39]),
)
def test_any_lowres_arrays_give_exit_0_or_one_line_exit_2(tmp_path, capsys, data, nodes, tets, frames, poison):
    rest = np.asarray(data.draw(st.lists(st.floats(-2, 2), min_size=3 * nodes, max_size=3 * nodes)), dtype=float).reshape(nodes, 3)
    T = np.asarray(data.draw(st.lists(st.integers(-1, nodes), min_size=4 * tets, max_size=4 * tets)), dtype=np.int64).reshape(tets, 4)
    times = np.sort(np.asarray(data.draw(st.lists(st.floats(0, 1), min_size=frames, max_size=frames)), dtype=float))
    X = np.broadcast_to(rest, (frames, nodes, 3)).copy()
    if poison is not None and X.size:
        X.flat[data.draw(st.integers(0, X.size - 1))] = poison
    path = tmp_path / f"f{len(list(tmp_path.iterdir()))}.lowres.npz"
    np.savez(path, rest_positions=rest, tets=T, times=times, frames=X)
    code = main(["info", str(path)])
    out = capsys.readouterr()
    assert code in (0, 2) and "Traceback" not in out.err
    if code == 2 and out.err:
        assert out.err.strip().count("\n") == 0


# ---------------------------------------------------------------- the file cases


def test_fragments_into_a_folder_holding_the_input_is_refused_then_merged_with_force(scene, tmp_path, capsys):
    _, path, mesh = scene
    proj = tmp_path / "proj"
    proj.mkdir()
    shot = proj / "shot.lowres.npz"
    shot.write_bytes(path.read_bytes())
    (proj / "notes.txt").write_text("x\n")
    before = snapshot(tmp_path)
    argv = ["refine", str(shot), "--surface", str(mesh), "--vertex-budget", "800", "-o", str(tmp_path / "a.usdc"), "--fragments", str(proj)]
    err = one_line_error(capsys, main(argv))
    assert "not empty" in err and "--force" in err
    assert snapshot(tmp_path) == before
    old = os.umask(0o022)
    try:
        assert main([*argv, "--force"]) == 0
    finally:
        os.umask(old)
    capsys.readouterr()
    assert shot.read_bytes() == path.read_bytes() and (proj / "notes.txt").read_text() == "x\n"
    assert json.loads((proj / "fragments.json").read_text())["fragments"]
    assert (tmp_path / "a.usdc").stat().st_mode & 0o777 == 0o644
    assert proj.stat().st_mode & 0o777 == 0o755  # the user's folder keeps its own mode
    assert not temporaries(tmp_path)


def test_convert_does_not_wipe_an_existing_folder(scene, tmp_path, capsys):
    _, path, _ = scene
    (tmp_path / "proj2").mkdir()
    (tmp_path / "proj2" / "notes.txt").write_text("x")
    err = one_line_error(capsys, main(["convert", str(path), str(tmp_path / "proj2.pvd")]))
    assert "proj2" in err and "not empty" in err
    assert not (tmp_path / "proj2.pvd").exists()
    assert main(["convert", str(path), str(tmp_path / "proj2.pvd"), "--force"]) == 0
    assert (tmp_path / "proj2" / "notes.txt").read_text() == "x"
    assert len(list((tmp_path / "proj2").glob("frame_*.vtu"))) == 9
    assert not temporaries(tmp_path)


def test_report_equal_to_the_input_and_obj_seq_dot_are_refused(scene, tmp_path, capsys, monkeypatch):
    _, path, mesh = scene
    shot = tmp_path / "shot.lowres.npz"
    shot.write_bytes(path.read_bytes())
    err = one_line_error(capsys, main(["refine", str(shot), "--surface", str(mesh), "-o", str(tmp_path / "a.usdc"), "--report", str(shot)]))
    assert "input" in err and shot.read_bytes() == path.read_bytes()
    monkeypatch.chdir(tmp_path)
    err = one_line_error(capsys, main(["refine", str(shot), "--surface", str(mesh), "-o", "b.usdc", "--obj-seq", "."]))
    assert sorted(os.listdir(".")) == ["shot.lowres.npz"]


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (["--target-edge", "nan"], "--target-edge nan"),
        (["--target-edge", "-1"], "--target-edge -1"),
        (["--refine-iterations", "-3"], "--refine-iterations -3"),
        (["--strength-contrast", "7"], "--strength-contrast 7"),
        (["--strength-s-min", "-0.1"], "--strength-s-min -0.1"),
        (["--vertex-budget", "1000000000"], "GiB"),
        (["--vertex-budget", "0"], "--vertex-budget 0"),
        (["--output-up-axis", "Q"], "--output-up-axis 'Q'"),
        (["--output-meters-per-unit", "-2"], "--output-meters-per-unit -2"),
        (["--strength", "nosuch"], "unknown strength preset 'nosuch'"),
        (["-o", "{tmp}/x.txt"], "-o {tmp}/x.txt: must end in .usd"),
        (["-o", "/proc/o.usdc"], "cannot write in the folder /proc"),
        (["-o", "{tmp}/missing/o.usdc"], "does not exist"),
        (["-o", "{tmp}/dir.usdc"], "is a folder"),
        (["--fragments", "{tmp}/a.usdc"], "and --fragments"),
        (["-o", None], "nothing to write"),
    ],
)
def test_bad_options_are_refused_before_any_work(scene, tmp_path, capsys, argv, fragment):
    _, path, mesh = scene
    (tmp_path / "dir.usdc").mkdir()
    args = ["refine", str(path), "--surface", str(mesh)]
    rest = [a.format(tmp=tmp_path) if a else a for a in argv]
    if "-o" not in rest:
        rest += ["-o", str(tmp_path / "a.usdc")]
    if rest[-1] is None:
        rest = rest[:-2]
    err = one_line_error(capsys, main(args + rest))
    assert fragment.format(tmp=tmp_path) in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dir.usdc"]


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (["simulate", "--mesh", "builtin:rock", "--tets", "-5", "-o", "{tmp}/y.lowres.npz"], "--tets -5"),
        (["simulate", "--mesh", "builtin:rock", "--fps", "nan", "-o", "{tmp}/y.lowres.npz"], "--fps nan"),
        (["simulate", "--mesh", "builtin:rock", "-o", "{tmp}/y.txt"], "must end in .npz"),
        (["tetmesh", "builtin:rock", "--tets", "-1", "-o", "{tmp}/y.vtu"], "--tets -1"),
        (["tetmesh", "builtin:rock", "-o", "/proc/y.vtu"], "cannot write"),
        (["convert", "{anim}", "{anim}"], "input of this run"),
    ],
)
def test_other_commands_refuse_bad_options(scene, tmp_path, capsys, argv, fragment):
    _, path, _ = scene
    err = one_line_error(capsys, main([a.format(tmp=tmp_path, anim=path) for a in argv]))
    assert fragment in err
    assert list(tmp_path.iterdir()) == []


def _variant(anim, tmp_path: Path, name: str, **changes) -> Path:
    arrays = {k: getattr(anim, k) for k in ("rest_positions", "tets", "times", "frames", "crack_tets", "crack_times")}
    arrays.update(changes)
    path = tmp_path / name
    np.savez(path, **{k: v for k, v in arrays.items() if v is not None})
    return path


def test_animations_that_cannot_be_refined_are_refused_up_front(rock, tmp_path, capsys):
    anim = load_animation(rock)
    mesh = "builtin:rock"
    out = tmp_path / "o.usda"
    cases = {
        "zero.lowres.npz": (dict(tets=np.zeros((0, 4), dtype=np.int64), crack_tets=None, crack_times=None), "no tets"),
        "one.lowres.npz": (dict(times=anim.times[:1], frames=anim.frames[:1], crack_times=np.minimum(anim.crack_times, anim.times[0])), "1 frame"),
        "late.lowres.npz": (dict(crack_times=anim.crack_times + 10.0), "after the last frame"),
        "huge.lowres.npz": (dict(frames=anim.frames * 1e39), "float32"),
    }
    for name, (changes, fragment) in cases.items():
        path = _variant(anim, tmp_path, name, **changes)
        code = main(["refine", str(path), "--surface", str(mesh), "-o", str(out)])
        err = capsys.readouterr().err.strip()
        assert fragment in err, (name, err)
        assert code == 2 and err.count("\n") == 0 and "Traceback" not in err, (name, err)
        assert not out.exists()
    zero = tmp_path / "zero.lowres.npz"
    assert main(["info", str(zero)]) == 2
    assert "no tets" in capsys.readouterr().out


def test_surface_far_smaller_than_the_animation_is_refused(scene, tmp_path, capsys):
    _, path, _ = scene
    tiny = write_box_obj(tmp_path / "tiny.obj", [0.001, 0.001, 0.001], [0.0019, 0.0019, 0.0019])
    err = one_line_error(capsys, main(["refine", str(path), "--surface", str(tiny), "-o", str(tmp_path / "o.usda")]))
    assert "smaller than the animation" in err and not (tmp_path / "o.usda").exists()


def test_truncated_vtu_frame_is_one_line(scene, tmp_path, capsys):
    anim, _, _ = scene
    pvd = save_pvd(anim, tmp_path / "s.pvd")
    frame = tmp_path / "s" / "frame_0003.vtu"
    frame.write_bytes(frame.read_bytes()[:2000])
    err = one_line_error(capsys, main(["info", str(pvd)]))
    assert "frame_0003.vtu" in err and "not a readable VTU" in err


def test_usd_problems_catches_non_finite_points(tmp_path):
    from pxr import Usd, UsdGeom, Vt

    path = tmp_path / "inf.usda"
    stage = Usd.Stage.CreateNew(str(path))
    root = UsdGeom.Xform.Define(stage, "/r")
    stage.SetDefaultPrim(root.GetPrim())
    mesh = UsdGeom.Mesh.Define(stage, "/r/m")
    mesh.CreateFaceVertexCountsAttr([3])
    mesh.CreateFaceVertexIndicesAttr([0, 1, 2])
    p = np.array([[0, 0, 0], [1, 0, 0], [np.inf, 1, 0]], dtype=np.float32)
    mesh.CreatePointsAttr().Set(Vt.Vec3fArray.FromNumpy(p), 1.0)
    mesh.CreateExtentAttr().Set(Vt.Vec3fArray.FromNumpy(np.array([p.min(0), p.max(0)])), 1.0)
    stage.GetRootLayer().Save()
    assert any("not finite" in x for x in usd_problems(path))


def test_messages_point_at_what_the_user_wrote(scene, tmp_path, capsys):
    _, path, _ = scene
    obj = tmp_path / "nan.obj"
    obj.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv nan 0 1\nv 0 0 0\nf 1 2 3\nf 1 3 4\nf 1 4 2\nf 2 4 3\n")
    err = one_line_error(capsys, main(["refine", str(path), "--surface", str(obj), "-o", str(tmp_path / "o.usda")]))
    assert "vertex 4 " in err
    for target, fragment in ((tmp_path, "is a folder"), (Path("/dev/null"), "is not a regular file")):
        assert fragment in one_line_error(capsys, main(["info", str(target)]))
    text = tmp_path / "text.lowres.npz"
    text.write_text("hello\n")
    err = one_line_error(capsys, main(["info", str(text)]))
    assert "pickled" not in err and "zip archive" in err
    anim = split_block((5, 5, 5), spacing=0.25, frames=3)
    bad = _variant(anim, tmp_path, "ids.lowres.npz", tets=np.where(anim.tets == anim.tets.max(), anim.node_count, anim.tets))
    assert main(["info", "--json", str(bad)]) == 2
    problems = json.loads(capsys.readouterr().out)["problems"]
    assert any(f"only {anim.node_count} nodes (valid ids are 0 to {anim.node_count - 1})" in p["message"] for p in problems), problems
    open_box = Surface.from_arrays(np.eye(3).tolist() + [[0, 0, 0]], [[0, 1, 2], [0, 3, 1]])
    assert not any("use repair" in p for p in open_box.problems())


def test_refine_without_surface_assembles_the_rock_smash(rock, tmp_path, capsys):
    out = tmp_path / "nos.usda"
    assert main(["refine", str(rock), "--vertex-budget", "2000", "-o", str(out)]) == 0, capsys.readouterr().err
    assert usd_problems(out) == []


# ---------------------------------------------------------------- interrupts


def _start(argv: list[str], cwd: Path) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(PYTHON), PYTHONUNBUFFERED="1", COLUMNS="200")
    code = "import sys; from fracref.cli import main; print('ready', flush=True); sys.exit(main(sys.argv[1:]))"
    return subprocess.Popen([sys.executable, "-c", code, *argv], cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _interrupt_after(proc: subprocess.Popen, marker: str, sig: int, delay: float = 0.0) -> tuple[int, float, str]:
    """Send ``sig`` ``delay`` seconds after ``marker`` appears on stdout (empty: after the
    process has imported fracref, just before its handlers are installed); returns
    (exit code, seconds from the signal to the exit, stderr)."""
    for line in proc.stdout:
        if (marker or "ready") in line:
            break
    time.sleep(delay)
    sent = time.perf_counter()
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=30)
    return proc.returncode, time.perf_counter() - sent, err


@pytest.mark.parametrize(
    ("marker", "sig"),
    [
        ("✓ extract", signal.SIGINT),  # in the field, then refinement
        ("✓ field", signal.SIGTERM),  # refinement (native, cancel flag)
        ("✓ refine", signal.SIGINT),  # assembly
        ("✓ animate", signal.SIGTERM),  # export (USD loading and writing)
        ("✓ animate", signal.SIGINT),  # USD's loader used to swallow it and print tracebacks
    ],
)
def test_interrupted_refine_leaves_nothing_and_exits_128_plus_signal(rock, tmp_path, marker, sig):
    proc = _start(["refine", str(rock), "--surface", "builtin:rock", "--vertex-budget", "3000", "-o", "a.usdc", "--obj-seq", "seq", "--fragments", "frags"], tmp_path)
    code, _seconds, err = _interrupt_after(proc, marker, sig)
    if code == 0:
        pytest.skip("the run finished before the signal arrived")  # pragma: no cover - a very fast machine
    assert code == 128 + sig, err
    assert "Traceback" not in err and "Warning" not in err, err
    assert err.strip().splitlines()[-1] == f"fracref refine: stopped by {signal.Signals(sig).name}; no partial or temporary file was left"
    assert not temporaries(tmp_path)
    left = {p.name for p in tmp_path.iterdir()}
    assert left <= {"a.usdc", "seq", "frags"}
    if "a.usdc" in left:  # written whole before the signal
        assert usd_problems(tmp_path / "a.usdc") == []


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_interrupted_simulate_and_convert_leave_nothing(rock, tmp_path, sig):
    proc = _start(["simulate", "--mesh", "builtin:rock", "--scenario", "smash", "--tets", "3000", "-o", "s.lowres.npz", "--vtu", "vtu", "--quiet"], tmp_path)
    code, _, err = _interrupt_after(proc, "", sig, delay=1.0)
    assert code == 128 + sig, err
    assert not any(tmp_path.iterdir()) or not temporaries(tmp_path)
    assert not (tmp_path / "s.lowres.npz").exists()
    proc = _start(["convert", str(rock), "c.pvd"], tmp_path)
    code, _, err = _interrupt_after(proc, "", sig, delay=0.2)
    if code in (0, -sig):  # finished first (the signal came after main returned): complete
        assert load_animation(tmp_path / "c.pvd").frame_count > 0
    else:
        assert code == 128 + sig, err
        assert not (tmp_path / "c.pvd").exists()
    assert not temporaries(tmp_path)


def test_native_loops_stop_on_the_cancel_flag(scene):
    """Refinement, assembly and the simulator check the flag and raise KeyboardInterrupt; once
    reset, the same calls run to the end."""
    from fracref.assemble import assemble
    from fracref.field import preset, separation_field
    from fracref.lowres import extract_crack
    from fracref.refine import refine_crack
    from fracref.sim import simulate
    from fracref.surface import load_surface

    anim, _, mesh = scene
    E = load_surface(mesh)
    crack = extract_crack(anim)
    psi = separation_field(preset("uniform"), crack, surface=E)
    refined = refine_crack(anim, psi, surface=E, vertex_budget=500, iterations=2)
    calls = {
        "refine": lambda: refine_crack(anim, psi, surface=E, vertex_budget=500, iterations=2),
        "assemble": lambda: assemble(E, refined, anim, crack=crack),
        "simulate": lambda: simulate("builtin:rock", scenario="smash", tets=300, duration=0.1),
    }
    for name, call in calls.items():
        _core.cancel_request()
        try:
            with pytest.raises(KeyboardInterrupt):
                call()
        finally:
            _core.cancel_reset()
        assert call() is not None, name
