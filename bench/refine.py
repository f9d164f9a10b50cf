"""Stage ③ benchmark (issue #5): the crack of a bunny drop refined to about 100,000 vertices.

    python bench/refine.py [--budget 100000] [--repeats 3] [--anim ANIM.lowres.npz --surface MESH]

By default: the hole-filled bunny from ../shared/data/meshes (E), dropped with the built-in
simulator (brittle, ~3,000 tets, seed 0), its crack refined under the pipeline's rock field
(strength preset × stress proxy, as ``fracref refine`` builds it) with the pipeline's schedule
(target edge and rounds from the budget). Without the shared meshes, a procedural 3,072-tet block
in three pieces with no E. Reports the median over ``--repeats`` runs after a warm-up of each
phase (flow, remeshing, collision guard), the vertex count, the exact self-intersection check and
the area-weighted mean strength inside E; writes ``bench/results/refine.json``.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import MESHES, print_table, write_json  # noqa: E402

from fracref import pipeline  # noqa: E402
from fracref.config import Settings  # noqa: E402
from fracref.field import separation_field  # noqa: E402
from fracref.lowres import extract_crack, load_animation, split_block  # noqa: E402
from fracref.refine import crack_intersections, refine_crack  # noqa: E402
from fracref.sim import simulate  # noqa: E402
from fracref.surface import load_surface  # noqa: E402

BUNNY = MESHES / "bunny_watertight_quartet.obj"


def block():  # noqa: ANN201
    def thirds(c: np.ndarray) -> np.ndarray:
        return np.where(c[:, 0] >= 2.0, 2, np.where(c[:, 1] >= 2.0, 1, 0))

    return split_block((8, 8, 8), spacing=0.5, label=thirds, frames=5, separate_at=[0.2, 0.4, 0.6])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--budget", type=int, default=100_000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--anim", help="a .lowres.npz or .pvd instead of the bunny drop")
    ap.add_argument("--surface", help="its exterior surface E (with --anim)")
    args = ap.parse_args()

    if args.anim:
        anim = load_animation(args.anim)
        surface = load_surface(args.surface) if args.surface else None
        case = Path(args.anim).name
    elif BUNNY.exists():
        surface = load_surface(str(BUNNY))
        anim = simulate(surface, scenario="drop", material="brittle", tets=3000, duration=2.0, fps=30.0, seed=0)
        case = "bunny drop"
    else:
        anim, surface, case = block(), None, "procedural block (shared meshes absent)"
    crack = extract_crack(anim)
    settings = Settings()
    settings.strength.preset = "rock"
    settings.refine.vertex_budget = args.budget
    E = surface if surface is not None else pipeline.cage_surface(anim)
    strength = pipeline._strength_field(settings, crack)
    psi = separation_field(strength, crack, width=settings.field.band_width or None, surface=surface)
    target, rounds = pipeline._schedule(crack, E, settings)

    def run(sweeps: int = settings.refine.travel_sweeps):  # noqa: ANN202
        t = time.perf_counter()
        out = refine_crack(anim, psi, surface=surface, target_edge=target, vertex_budget=args.budget,
                           iterations=rounds, candidates=settings.refine.candidates, travel_sweeps=sweeps,
                           seed=settings.refine.seed, return_stats=True)
        return time.perf_counter() - t, out

    run()  # warm-up (fills the field's lazy band blocks)
    # Interleaved with the flow alone (no travel, the scheme before it), so both see one load.
    runs, alone = [], []
    for _ in range(max(args.repeats, 1)):
        runs.append(run())
        alone.append(run(0)[0])
    wall = statistics.median(r[0] for r in runs)
    wall_alone = statistics.median(alone)
    crack_out, stats = runs[-1][1]
    phases = {
        "flow": statistics.median(r[1][1].flow_seconds for r in runs),
        "remesh": statistics.median(r[1][1].remesh_seconds for r in runs),
        "guard": statistics.median(r[1][1].guard_seconds for r in runs),
        "travel": statistics.median(r[1][1].travel_seconds for r in runs),
    }
    remesh = {
        "split": statistics.median(r[1][1].split_seconds for r in runs),
        "insert": statistics.median(r[1][1].insert_seconds for r in runs),
        "flip": statistics.median(r[1][1].flip_seconds for r in runs),
    }
    t = time.perf_counter()
    hits = len(crack_intersections(crack_out.vertices, crack_out.faces))
    check = time.perf_counter() - t
    crack_out.validate()
    s_low = pipeline.mean_strength(strength, E, crack.vertices, crack.faces)
    s_ref = pipeline.mean_strength(strength, E, crack_out.vertices, crack_out.faces)

    print_table(
        f"refine: {case}, {len(anim.tets)} tets, {stats.vertices_in} -> {stats.vertices_out} crack vertices "
        f"(median of {len(runs)} after a warm-up)",
        ["phase", "seconds"],
        [[k, f"{v:.3f}"] for k, v in phases.items()]
        + [[f"  of remesh: {k}", f"{v:.3f}"] for k, v in remesh.items()]
        + [["total (wall)", f"{wall:.3f}"], ["without travel (same run)", f"{wall_alone:.3f}"],
           ["exact intersection check", f"{check:.3f}"]],
    )
    print(f"faces {stats.faces_out}, splits {stats.splits}, insertions {stats.insertions}, flips {stats.flips}, "
          f"refused {stats.refused}, rejected steps {stats.rejected}, rounds {rounds}, target edge {target:.4g}, "
          f"intersecting pairs {hits}, "
          f"mean strength inside E {s_low:.3f} -> {s_ref:.3f}")
    write_json("refine", {
        "case": case,
        "tets": int(len(anim.tets)),
        "vertex_budget": args.budget,
        "vertices_in": stats.vertices_in,
        "vertices_out": stats.vertices_out,
        "faces_out": stats.faces_out,
        "rounds": rounds,
        "target_edge": target,
        "seconds": {**phases, "remesh_parts": remesh, "total": wall, "without_travel": wall_alone,
                    "intersection_check": check},
        "travel_over_flow_alone": wall / wall_alone,
        "repeats": len(runs),
        "intersecting_pairs": hits,
        "mean_strength": {"lowres": s_low, "refined": s_ref},
        "goal_seconds": 1.0,
    })


if __name__ == "__main__":
    main()
