"""``fracref batch`` benchmark (issue #19): 4 small shots on 2 Dask workers vs one after another.

    python bench/batch.py [--shots 4] [--workers 2] [--tets 800] [--budget 15000] [--repeats 2]

The shots: a ball (icosphere, 0.2 m) broken by the built-in simulator's drop with a different
seed each, refined with the rock field to ``--budget`` crack vertices and written as USD. Each
round runs every shot in this process, one after the other (native threads: all cores), then the
same shots as one batch (``fracref.batch.run(force=True)``) on a
local cluster of ``--workers`` processes, each with cores / workers native threads, started and
warmed (one shot on each worker) before the clock starts. The two are interleaved for
``--repeats`` rounds (the machine may be shared: interleaving keeps both under the same load).
Reports the median wall times and their ratio (the goal is ≤ 0.65 with 2 workers), the ratio with
the cluster's start-up counted too, and the cores each actually had (CPU seconds / wall seconds:
on a busy machine neither gets its cores and the ratio says little); writes
``bench/results/batch.json``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import print_table, write_json  # noqa: E402

from fracref import batch  # noqa: E402
from fracref.config import Settings  # noqa: E402
from fracref.lowres import save_lowres  # noqa: E402
from fracref.shapes import icosphere  # noqa: E402
from fracref.sim import MATERIALS, simulate, tetmesh  # noqa: E402
from fracref.surface import Surface  # noqa: E402


def make_shots(folder: Path, count: int, tets: int, budget: int) -> list[batch.Shot]:
    V, F = icosphere(3)
    ball = Surface.from_arrays(V * 0.1, F, name="ball")
    obj = folder / "ball.obj"
    obj.write_text("".join(f"v {x:.17g} {y:.17g} {z:.17g}\n" for x, y, z in ball.vertices)
                   + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in ball.faces))
    mesh = tetmesh(ball, tets=tets)
    shots = []
    for i in range(count):
        anim = simulate(mesh, duration=0.6, fps=15, substeps=20, material=MATERIALS["brittle"].replace(strength=5e4), seed=i)
        lowres = save_lowres(anim, folder / f"shot{i}.lowres.npz")
        settings = Settings()
        settings.refine.vertex_budget = budget
        shots.append(batch.Shot(f"shot{i}", str(lowres), str(obj), settings))
    return shots


def into(shots: list[batch.Shot], folder: Path) -> list[batch.Shot]:
    """The same shots writing their USD into ``folder``."""
    import copy

    folder.mkdir(exist_ok=True)
    out = []
    for s in shots:
        s = copy.deepcopy(s)
        s.settings.output.usd = str(folder / f"{s.name}.usdc")
        out.append(s)
    return out


def sequential_round(shots: list[batch.Shot]) -> tuple[float, list[float], float]:
    """Every shot in this process, one after the other: wall time, each shot's seconds, and the
    CPU seconds used (all threads)."""
    start, cpu = time.perf_counter(), time.process_time()
    seconds = []
    for shot in shots:
        rec = batch.run_shot(shot, force=True)
        assert rec["status"] == "done", rec
        seconds.append(rec["seconds"])
    return time.perf_counter() - start, seconds, time.process_time() - cpu


def workers_cpu(client) -> float:  # noqa: ANN001
    """CPU seconds the worker processes have used so far, summed."""
    return sum(client.run(time.process_time).values())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--shots", type=int, default=4)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--tets", type=int, default=800)
    ap.add_argument("--budget", type=int, default=15000)
    ap.add_argument("--repeats", type=int, default=2, help="rounds of (one after another, batch), interleaved")
    args = ap.parse_args()

    with tempfile.TemporaryDirectory(prefix="fracref-bench-batch-") as tmp:
        root = Path(tmp)
        shots = make_shots(root, args.shots, args.tets, args.budget)
        started = time.perf_counter()
        with batch.local_cluster(args.workers, dashboard=False) as client:
            startup = time.perf_counter() - started
            # Warm-up: one shot here and one on each worker (imports, first-use costs), untimed.
            sequential_round(into(shots[:1], root / "warm"))
            workers = list(client.scheduler_info()["workers"])
            warm = [client.submit(batch.run_shot, s, True, workers=[w], pure=False)
                    for w, s in zip(workers, into(shots[: len(workers)], root / "warm-workers"))]
            assert all(f.result()["status"] == "done" for f in warm)
            rounds = []
            for r in range(args.repeats):
                seq_wall, seq, seq_cpu = sequential_round(into(shots, root / f"sequential{r}"))
                cpu = workers_cpu(client)
                report = batch.run(into(shots, root / f"batch{r}"), client, force=True)
                batch_cpu = workers_cpu(client) - cpu
                assert report.ok, [s.error for s in report.shots]
                rounds.append({"sequential_seconds": seq_wall, "sequential_per_shot": seq,
                               "batch_seconds": report.wall_seconds, "batch_per_shot": [s.seconds for s in report.shots],
                               "ratio": report.wall_seconds / seq_wall,
                               # cores actually had: CPU seconds / wall seconds (a shared machine gives less)
                               "sequential_cores_used": seq_cpu / seq_wall, "batch_cores_used": batch_cpu / report.wall_seconds})
                print(f"round {r + 1}: one after another {seq_wall:.2f} s ({seq_cpu / seq_wall:.2f} cores used), "
                      f"batch {report.wall_seconds:.2f} s ({batch_cpu / report.wall_seconds:.2f} cores used), "
                      f"ratio {report.wall_seconds / seq_wall:.3f}")

    sequential_wall = statistics.median(r["sequential_seconds"] for r in rounds)
    batch_wall = statistics.median(r["batch_seconds"] for r in rounds)
    ratio = batch_wall / sequential_wall
    ratio_cold = (batch_wall + startup) / sequential_wall
    last = rounds[-1]
    rows = [[s.name, last["sequential_per_shot"][i], s.seconds, s.fragments, s.worker] for i, s in enumerate(report.shots)]
    print_table(f"{args.shots} shots ({args.tets} tets, {args.budget} crack vertices), {args.workers} workers, last round",
                ["shot", "alone s", "in batch s", "fragments", "worker"], rows)
    print(f"median of {args.repeats}: one after another {sequential_wall:.2f} s; batch on {args.workers} workers "
          f"{batch_wall:.2f} s → ratio {ratio:.3f} (goal ≤ 0.65); with the cluster's start-up ({startup:.2f} s): {ratio_cold:.3f}")
    had = statistics.median(r["batch_cores_used"] for r in rounds)
    busy = had < 0.75 * min(args.workers, os.cpu_count() or 1)
    if busy:
        # Linux shares the CPU between sessions (autogroups): while others are busy, a batch
        # gets its session's share, not a core per worker, and the ratio measures the load.
        print(f"note: the batch had {had:.2f} of {args.workers} cores (the machine is shared and busy); "
              "this ratio measures the machine's load, not the batch")
    try:
        load = os.getloadavg()
    except OSError:
        load = None
    path = write_json("batch", {
        "case": {"shots": args.shots, "tets": args.tets, "vertex_budget": args.budget, "workers": args.workers,
                 "threads_per_worker": sorted(set(report.threads_per_worker.values())), "repeats": args.repeats},
        "sequential_seconds": sequential_wall,
        "batch_seconds": batch_wall,
        "cluster_startup_seconds": startup,
        "ratio": ratio,
        "ratio_with_startup": ratio_cold,
        "goal": 0.65,
        "rounds": rounds,
        "batch_cores_used": had,
        "machine_busy": busy,
        "load_average_at_end": load,
    })
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
