"""fracref batch: shots files, one Dask task per shot on a LocalCluster, resumable and safe."""

from __future__ import annotations

import json
import os
import signal
from pathlib import Path

import pytest

from fracref import batch
from fracref.cli import main
from fracref.errors import InputError
from fracref.export import usd_problems
from fracref.lowres import save_lowres
from fracref.shapes import icosphere
from fracref.sim import MATERIALS, simulate, tetmesh
from fracref.surface import Surface

SHOTS = ("crash_010", "crash_020", "crash_030")


@pytest.fixture(scope="session")
def sims(tmp_path_factory) -> Path:
    """Three tiny low-res animations of a breaking ball (the built-in simulator) and its mesh."""
    folder = tmp_path_factory.mktemp("sims")
    V, F = icosphere(3)
    ball = Surface.from_arrays(V * 0.1, F, name="ball")
    (folder / "ball.obj").write_text(
        "".join(f"v {x:.17g} {y:.17g} {z:.17g}\n" for x, y, z in ball.vertices)
        + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in ball.faces)
    )
    mesh = tetmesh(ball, tets=400)
    for seed, name in enumerate(SHOTS):
        anim = simulate(mesh, duration=0.6, fps=15, substeps=20, material=MATERIALS["brittle"].replace(strength=1e5), seed=seed)
        save_lowres(anim, folder / f"{name}.lowres.npz")
    return folder


@pytest.fixture(scope="module")
def client():
    """Two worker processes on 127.0.0.1, one task thread each."""
    with batch.local_cluster(2, dashboard=False) as c:
        yield c


def write_shots(folder: Path, sims: Path, *, overrides: dict[str, str] | None = None, lowres: dict[str, str] | None = None,
                budget: dict[str, int] | None = None) -> Path:
    """A shots file in ``folder`` with relative paths to ``sims`` and outputs in folder/out."""
    (folder / "out").mkdir(exist_ok=True)
    rel = os.path.relpath(sims, folder)
    lines = ["[refine]", "vertex_budget = 3000", "[strength]", 'preset = "rock"', ""]
    for name in SHOTS:
        lines += [
            "[[shot]]",
            f'name = "{name}"',
            f'lowres = "{(lowres or {}).get(name, f"{rel}/{name}.lowres.npz")}"',
            f'surface = "{rel}/ball.obj"',
            f'usd = "out/{name}.usdc"',
        ]
        if name == "crash_030":
            lines.append(f'obj_seq = "out/{name}_obj"')  # a folder output carries its stamp beside it too
        if overrides and name in overrides:
            lines += ["[shot.strength]", f'preset = "{overrides[name]}"']
        if budget and name in budget:
            lines += ["[shot.refine]", f"vertex_budget = {budget[name]}"]
        lines.append("")
    path = folder / "shots.toml"
    path.write_text("\n".join(lines))
    return path


def leftovers(folder: Path) -> list[str]:
    """Temporary files of the atomic writers."""
    return sorted(p.name for p in folder.iterdir() if ".tmp" in p.name or p.name.endswith(".old"))


# --------------------------------------------------------------------------- the shots file


def test_shots_file_defaults_overrides_and_relative_paths(tmp_path, sims):
    path = write_shots(tmp_path, sims, overrides={"crash_020": "marble"})
    shots = batch.load_shots(path)
    assert [s.name for s in shots] == list(SHOTS)
    a, b, _ = shots
    assert a.settings.refine.vertex_budget == 3000 == b.settings.refine.vertex_budget
    assert a.settings.strength.preset == "rock" and b.settings.strength.preset == "marble"
    assert Path(a.lowres) == (sims / "crash_010.lowres.npz").resolve()
    assert Path(a.surface).resolve() == (sims / "ball.obj").resolve()
    assert a.outputs() == [tmp_path.resolve() / "out" / "crash_010.usdc"]
    # the defaults object is not shared between shots
    assert a.settings is not b.settings and a.settings.strength is not b.settings.strength


@pytest.mark.parametrize(
    "text, message",
    [
        ('[[shot]]\nname = "a"\nusd = "a.usdc"\n', "give its low-res animation"),
        ('[[shot]]\nname = "a"\nlowres = "a.npz"\n', "writes nothing"),
        ('[[shot]]\nname = "a"\nlowres = "a.npz"\nusd = "x.usdc"\ncolour = 3\n', "unknown key 'colour'"),
        ('[[shot]]\nname = "a"\nlowres = "a.npz"\nusd = "x.usdc"\n[shot.refine]\nbudget = 3\n', "unknown key [refine] budget"),
        ('[[shot]]\nname = "a"\nlowres = "a.npz"\nusd = "x.usdc"\n[[shot]]\nname = "a"\nlowres = "b.npz"\nusd = "y.usdc"\n', "names must be unique"),
        ('[[shot]]\nname = "a"\nlowres = "a.npz"\nusd = "x.usdc"\n[[shot]]\nname = "b"\nlowres = "b.npz"\nusd = "x.usdc"\n', "also written by shot 'a'"),
        ('[render]\nx = 1\n[[shot]]\nname = "a"\nlowres = "a.npz"\nusd = "x.usdc"\n', "unknown top-level key 'render'"),
        ('[refine]\nvertex_budget = "many"\n', "must be an integer"),
        ("[refine]\nvertex_budget = 3\n", "no shots"),
        ("[[shot]\n", "not valid TOML"),
    ],
)
def test_bad_shots_file_is_one_line_and_exit_code_2(tmp_path, capsys, text, message):
    path = tmp_path / "shots.toml"
    path.write_text(text)
    with pytest.raises(InputError, match="shots.toml") as err:
        batch.load_shots(path)
    assert message in str(err.value)
    assert main(["batch", str(path)]) == 2
    out = capsys.readouterr()
    assert message in out.err and len(out.err.strip().splitlines()) == 1 and "Traceback" not in out.err


def test_hash_follows_inputs_and_settings(tmp_path, sims):
    shots = batch.load_shots(write_shots(tmp_path, sims))
    again = batch.load_shots(write_shots(tmp_path, sims))
    assert batch.shot_hash(shots[0]) == batch.shot_hash(again[0])
    assert len({batch.shot_hash(s) for s in shots}) == 3  # different low-res files
    changed = batch.load_shots(write_shots(tmp_path, sims, overrides={"crash_010": "marble"}))
    assert batch.shot_hash(changed[0]) != batch.shot_hash(shots[0])
    assert batch.shot_hash(changed[1]) == batch.shot_hash(shots[1])
    copy = tmp_path / "copy.lowres.npz"
    data = bytearray((sims / "crash_010.lowres.npz").read_bytes())
    copy.write_bytes(bytes(data))
    moved = batch.load_shots(write_shots(tmp_path, sims, lowres={"crash_010": str(copy)}))
    assert batch.shot_hash(moved[0]) == batch.shot_hash(shots[0])  # the bytes count, not the name's folder
    data[-40] ^= 0xFF
    copy.write_bytes(bytes(data))
    assert batch.shot_hash(moved[0]) != batch.shot_hash(shots[0])


def test_an_unreachable_scheduler_is_one_clear_line():
    with pytest.raises(InputError, match="cannot reach the scheduler.*dask scheduler"):
        batch.connect("tcp://127.0.0.1:9", timeout="1s")
    with pytest.raises(InputError, match="give local or a scheduler address"):
        batch.connect("127.0.0.1:9")


# --------------------------------------------------------------------------- on the cluster


def test_native_threads_times_workers_match_the_cores(client):
    threads = batch.plan_threads(client)
    assert len(threads) == 2
    expected = max(1, (os.cpu_count() or 1) // 2)
    assert set(threads.values()) == {expected}
    env = client.run(lambda: os.environ.get("RAYON_NUM_THREADS"))
    assert set(env.values()) == {str(expected)}


def test_all_done_then_skipped_then_only_the_changed_shot_reruns(tmp_path, sims, client):
    path = write_shots(tmp_path, sims)
    first = batch.run(path, client)
    assert first.ok and first.counts() == {"done": 3, "skipped": 0, "failed": 0}, [s.error for s in first.shots]
    report = json.loads((tmp_path / "batch_report.json").read_text())
    assert report["ok"] and [s["name"] for s in report["shots"]] == list(SHOTS)
    assert set(report["threads_per_worker"]) == set(client.scheduler_info()["workers"])
    workers = set()
    for s in report["shots"]:
        assert s["status"] == "done" and s["error"] is None and s["attempts"] == 1 and s["seconds"] > 0
        assert s["fragments"] >= 2 and s["validation"]["all_closed"] and s["validation"]["all_manifold"]
        usd = tmp_path / "out" / f"{s['name']}.usdc"
        assert s["outputs"][0] == str(usd) and usd_problems(usd) == []
        for out in s["outputs"]:
            stamp = json.loads(batch.stamp_path(out).read_text())
            assert stamp["hash"] == s["hash"] and stamp["fragments"] == s["fragments"]
        workers.add(s["worker"])
    assert len(workers) == 2  # the shots were spread over both workers
    assert leftovers(tmp_path / "out") == []
    objs = sorted((tmp_path / "out" / "crash_030_obj").glob("*.obj"))
    assert report["shots"][2]["outputs"][1] == str(tmp_path / "out" / "crash_030_obj") and len(objs) >= 2
    mtimes = {n: (tmp_path / "out" / f"{n}.usdc").stat().st_mtime_ns for n in SHOTS}

    second = batch.run(path, client)
    assert [s.status for s in second.shots] == ["skipped"] * 3 and second.ok
    assert [s.fragments for s in second.shots] == [s.fragments for s in first.shots]
    assert {n: (tmp_path / "out" / f"{n}.usdc").stat().st_mtime_ns for n in SHOTS} == mtimes

    write_shots(tmp_path, sims, overrides={"crash_020": "marble"})
    # Outputs without their stamp (a worker killed between the two): that shot is not done.
    batch.stamp_path(tmp_path / "out" / "crash_030.usdc").unlink()
    third = batch.run(path, client)
    assert [s.status for s in third.shots] == ["skipped", "done", "done"]
    assert third.shots[1].hash != first.shots[1].hash and third.shots[2].hash == first.shots[2].hash
    after = {n: (tmp_path / "out" / f"{n}.usdc").stat().st_mtime_ns for n in SHOTS}
    assert after["crash_010"] == mtimes["crash_010"]
    assert after["crash_020"] != mtimes["crash_020"] and after["crash_030"] != mtimes["crash_030"]

    forced = batch.run(batch.load_shots(path)[:1], client, force=True)
    assert [s.status for s in forced.shots] == ["done"]


def test_a_bad_shot_fails_alone_with_its_message(tmp_path, sims, client, capsys):
    bad = tmp_path / "broken.lowres.npz"
    bad.write_text("not an animation\n")
    path = write_shots(tmp_path, sims, lowres={"crash_020": str(bad)})
    address = client.scheduler.address
    assert address.startswith("tcp://127.0.0.1:")
    assert main(["batch", str(path), "--scheduler", address, "--quiet"]) == 1
    out = capsys.readouterr().out
    report = json.loads((tmp_path / "batch_report.json").read_text())
    status = {s["name"]: s for s in report["shots"]}
    assert [status[n]["status"] for n in SHOTS] == ["done", "failed", "done"] and not report["ok"]
    error = status["crash_020"]["error"]
    assert "broken.lowres.npz" in error and "not a readable .npz" in error and "\n" not in error
    assert "broken.lowres.npz" in out and "failed" in out
    assert not (tmp_path / "out" / "crash_020.usdc").exists()

    # Again: the done shots are printed as skipped, the bad one fails again.
    assert main(["batch", str(path), "--scheduler", address, "--quiet"]) == 1
    out = capsys.readouterr().out
    assert out.count("skipped") >= 2 and "crash_020  failed" in out


def test_a_killed_worker_is_retried_and_leaves_no_partial_output(tmp_path, sims, client):
    path = write_shots(tmp_path, sims, budget={"crash_010": 12000})
    # What a writer killed earlier left behind; the next attempt clears it.
    stale = tmp_path / "out" / ".crash_010.usdc.k3x9.tmp.usdc"
    stale.write_text("half a file")
    killed: list[int] = []

    def kill_during_refine(event: str, shot: str, info: dict) -> None:
        if event == "stage" and shot == "crash_010" and info["stage"] == "refine" and not killed:
            killed.append(info["pid"])
            os.kill(info["pid"], signal.SIGKILL)

    result = batch.run(path, client, retries=1, progress=kill_during_refine)
    assert killed, "the shot never reached refinement"
    shot = result.shots[0]
    assert shot.status == "done" and shot.attempts == 2, shot
    assert all(s.status == "done" for s in result.shots)
    usd = tmp_path / "out" / "crash_010.usdc"
    assert usd_problems(usd) == []
    assert json.loads(batch.stamp_path(usd).read_text())["hash"] == shot.hash
    assert leftovers(tmp_path / "out") == []


def test_retries_zero_reports_the_lost_worker(tmp_path, sims, client):
    path = write_shots(tmp_path, sims, budget={"crash_010": 12000})
    shots = batch.load_shots(path)[:1]

    def kill(event: str, shot: str, info: dict) -> None:
        if event == "stage" and info["stage"] == "refine":
            os.kill(info["pid"], signal.SIGKILL)

    result = batch.run(shots, client, retries=0, progress=kill)
    (shot,) = result.shots
    assert shot.status == "failed" and shot.attempts == 1 and "worker was lost" in shot.error
    assert not (tmp_path / "out" / "crash_010.usdc").exists()
    assert not batch.stamp_path(tmp_path / "out" / "crash_010.usdc").exists()
