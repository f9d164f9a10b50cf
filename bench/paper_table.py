"""The paper's table, on this machine: four cases end to end through the public API.

    python bench/paper_table.py [--repeats 3] [--cases bunny,tree,jello,clay] [--quick]

Each case is simulated once (timed apart), then refined end to end (``fracref.pipeline.refine``)
``1 + repeats`` times: a warm-up, then the median of ``repeats``. *Generation* is what the paper
times: extract + field + refine + assemble + bind + evaluating every frame in memory; the disk
export is timed separately (one ``.usdc``). The core's fixed reference kernel
(``_core.reference_kernel_seconds``, a single-threaded float chain) is timed in the same run, and
every generation time is also given in its units (u), which compare across machines. Results go to ``bench/results/paper_table.json`` with
the machine, the build and the commit. A case that fails is reported as failed, with its error.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
import traceback
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import MESHES, peak_rss_mib, print_table, write_json  # noqa: E402

from fracref.config import Settings  # noqa: E402
from fracref.export import write_usd  # noqa: E402
from fracref.pipeline import refine  # noqa: E402
from fracref.sim import simulate  # noqa: E402
from fracref.surface import load_surface  # noqa: E402

CASES = {
    # name: (surface, scenario, material, strength preset, paper vertices, paper seconds, vertex budget)
    # The crack-vertex budgets are the smallest round numbers whose output (E cut into fragments,
    # each crack vertex twice) reaches the paper's vertex count; the table prints both counts.
    "bunny": (str(MESHES / "bunny_watertight_quartet.obj"), "drop", "brittle", "rock", 174_000, 11.7, 58_000),
    "tree": ("builtin:branch", "bend", "wood", "wood", 123_000, 5.1, 52_000),
    "jello": ("builtin:jello", "tear", "jello", "clay", 32_000, 3.0, 10_000),
    "clay": ("builtin:clay", "squash", "clay", "clay", 40_000, 3.0, 16_000),
}
GENERATION = ("extract", "field", "refine", "assemble", "bind", "animate")


def run_case(name: str, repeats: int, quick: bool) -> dict:
    surface_path, scenario, material, preset, paper_vertices, paper_seconds, budget = CASES[name]
    if quick:
        budget //= 4
    out: dict = {"case": name, "paper_vertices": paper_vertices, "paper_seconds": paper_seconds, "vertex_budget": budget}
    try:
        surface = load_surface(surface_path)
    except Exception as exc:  # a missing shared mesh skips the case
        out["error"] = f"{type(exc).__name__}: {exc}"
        return out
    t = time.perf_counter()
    anim = simulate(surface, scenario=scenario, material=material, tets=3000, duration=2.0, fps=30.0, seed=0)
    out["simulate_seconds"] = time.perf_counter() - t
    out["lowres"] = {"tets": anim.tet_count, "frames": anim.frame_count, "pieces": int(anim.meta.get("pieces", 0))}
    settings = Settings()
    settings.strength.preset = preset
    settings.refine.vertex_budget = budget
    runs = []
    try:
        for _ in range(1 + repeats):
            result = refine(anim, surface=surface, settings=settings)
            runs.append(result.report)
    except Exception as exc:
        out["error"] = f"{type(exc).__name__}: {exc}"
        out["traceback"] = traceback.format_exc(limit=3)
        return out
    timed = runs[1:] or runs
    gen = [sum(r["stages"][s] for s in GENERATION) for r in timed]
    out["generation_seconds"] = statistics.median(gen)
    out["stages"] = {s: statistics.median(r["stages"][s] for r in timed) for s in GENERATION}
    last = timed[-1]
    for key in ("fragments", "output_vertices", "output_faces", "crack_vertices", "validation", "mean_strength"):
        out[key] = last[key]
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        path = write_usd(Path(tmp) / f"{name}.usdc", result.fragments, result.rig, result.anim)
        out["export_usdc_seconds"] = time.perf_counter() - t
        out["usdc_mib"] = path.stat().st_size / 2**20
    out["ratio_to_paper"] = out["generation_seconds"] / paper_seconds
    out["peak_rss_mib"] = peak_rss_mib()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--quick", action="store_true", help="a quarter of the vertex budgets (a smoke run)")
    args = ap.parse_args()
    from fracref import _core

    # The reference kernel before and after the cases (median of five), in this same run: every
    # time is also given in its units, which machines of different speed share.
    kernel = [_core.reference_kernel_seconds() for _ in range(5)]
    results = [run_case(c, args.repeats, args.quick) for c in args.cases.split(",")]
    kernel += [_core.reference_kernel_seconds() for _ in range(5)]
    unit = statistics.median(kernel)
    for r in results:
        if "generation_seconds" in r:
            r["generation_units"] = r["generation_seconds"] / unit
    rows = []
    for r in results:
        if "error" in r:
            rows.append([r["case"], r["paper_seconds"], "FAILED", "", "", "", "", r["error"][:60]])
            continue
        v = r["validation"]
        rows.append([
            r["case"], r["paper_seconds"], f"{r['generation_seconds']:.2f} ({r['generation_units']:.0f} u)", f"{r['ratio_to_paper']:.2f}",
            f"{r['output_vertices']:,} / {r['paper_vertices']:,}", r["fragments"],
            f"{r['simulate_seconds']:.1f} / {r['export_usdc_seconds']:.1f}",
            f"closed {v['all_closed']} vol.err {v['volume_relative_error']:.1e} gap {v['max_gap_before_fracture']:.1e} "
            f"crack ∩ {v['crack_intersecting_pairs']}",
        ])
    print_table(
        f"paper table (generation = extract+field+refine+assemble+bind+animate; median of runs; "
        f"u = the reference kernel, {unit:.3f} s here)",
        ["case", "paper s", "ours s", "ratio", "vertices ours/paper", "fragments", "sim/export s", "validation"],
        rows,
    )
    path = write_json("paper_table", {"repeats": args.repeats, "quick": args.quick, "reference_kernel_seconds": unit,
                                      "reference_kernel_runs": kernel, "cases": results})
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
