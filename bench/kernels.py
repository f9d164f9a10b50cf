"""The kernel ladders of the criterion benchmarks as one table: kernel, size, median, throughput.

The ladders live in ``crates/fracref-core/benches/{field,refine,assemble,rig}.rs`` (groups listed
in ``LADDERS``). With ``--run`` this script runs them first (``cargo bench -p fracref-core --bench
NAME -- REGEX``, release profile), noting the load average before and after each, since the
machine may be shared; without it, it reads the last results criterion left in
``target/criterion``. Prints the table and writes ``bench/results/kernels.md``.

    python bench/kernels.py [--run] [--out bench/results/kernels.md]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CRITERION = ROOT / "target" / "criterion"

# (bench file, criterion group, what the group times): the order of the table.
LADDERS = [
    ("field", "field_composed", "ψ + ∇ψ of a composition (min of rock and wood presets), direct"),
    ("field", "field_band", "ψ + ∇ψ of the narrow band (rock preset), from the filled blocks"),
    ("refine", "flow_step", "one flow step (`refine::flow::flow`, steps = 1)"),
    ("refine", "remesh_split", "split the network at twice the edge down to the edge"),
    ("refine", "remesh_insert", "candidate insertion (4 per face, quota V/8)"),
    ("refine", "remesh_flip", "the edge flips of one remeshing round (two passes)"),
    ("refine", "guard_step", "collision guard on a flow step's move, fresh BVH"),
    ("refine", "guard_refit", "the same with the BVH kept from the last step (refit)"),
    ("refine", "intersecting_pairs", "exact self-intersection check of the network"),
    ("assemble", "assemble_ladder", "assembly: icosphere E cut by a 12.5k-vertex junction crack"),
    ("rig", "rig_evaluate", "one frame of `Rig::evaluate_into`"),
]


def run_benches() -> dict[str, tuple[float, float]]:
    """Run every ladder; per bench file, the 1-minute load average before and after."""
    loads = {}
    for bench in dict.fromkeys(b for b, _, _ in LADDERS):
        groups = "|".join(g for b, g, _ in LADDERS if b == bench)
        before = os.getloadavg()[0]
        cmd = ["cargo", "bench", "-p", "fracref-core", "--bench", bench, "--", f"^({groups})/"]
        subprocess.run(cmd, cwd=ROOT, check=True)
        loads[bench] = (before, os.getloadavg()[0])
    return loads


def seconds(ns: float) -> str:
    """A duration with a unit that keeps three significant digits."""
    for unit, scale in (("s", 1e9), ("ms", 1e6), ("µs", 1e3)):
        if ns >= scale:
            return f"{ns / scale:.3g} {unit}"
    return f"{ns:.3g} ns"


def rate(per_s: float) -> str:
    """Elements per second with a K/M/G prefix."""
    for unit, scale in (("G", 1e9), ("M", 1e6), ("K", 1e3)):
        if per_s >= scale:
            return f"{per_s / scale:.3g} {unit}/s"
    return f"{per_s:.3g} /s"


def rows() -> list[list[str]]:
    """One row per benchmark of the ladders, smallest size first; fails naming what is missing."""
    out = []
    for _, group, _ in LADDERS:
        found = []
        for bench_json in (CRITERION / group).glob("*/*/new/benchmark.json"):
            meta = json.loads(bench_json.read_text())
            est = json.loads((bench_json.parent / "estimates.json").read_text())
            median_ns = est["median"]["point_estimate"]
            elements = meta["throughput"]["Elements"]
            found.append((meta["function_id"], int(meta["value_str"]), median_ns, elements))
        if not found:
            raise SystemExit(f"no results for {group} in {CRITERION}: run with --run, or cargo bench -p fracref-core first")
        for unit, size, median_ns, elements in sorted(found, key=lambda r: (r[0], r[1])):
            out.append([group, f"{size:,} {unit}" if unit in ("vertices", "faces", "triangles") else f"{size:,} points, {unit}", seconds(median_ns), rate(elements / (median_ns * 1e-9))])
    return out


def machine() -> str:
    """CPU model, core count, commit: what produced the numbers."""
    cpu = "unknown"
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            cpu = line.split(":", 1)[1].strip()
            break
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    dirty = subprocess.run(["git", "status", "--porcelain", "crates"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    return f"{cpu}, {os.cpu_count()} cores; criterion `bench` profile (release, thin LTO); commit {commit}{'-dirty' if dirty else ''}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--run", action="store_true", help="run the ladders first (a few minutes)")
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "kernels.md")
    args = parser.parse_args()
    loads = run_benches() if args.run else {}
    table = rows()
    lines = [
        "# Kernel ladders (criterion)",
        "",
        f"Machine: {machine()}. {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}.",
        "Load average (1 min) before → after each bench: "
        + (", ".join(f"{b} {x:.1f} → {y:.1f}" for b, (x, y) in loads.items()) if loads else f"not recorded (table read at load {os.getloadavg()[0]:.1f})")
        + ". Medians of 10 samples; throughput is elements (the size column) per second.",
        "",
        "| kernel | what it times |",
        "|---|---|",
        *(f"| `{g}` | {what} |" for _, g, what in LADDERS),
        "",
        "| kernel | size | median | throughput |",
        "|---|---|---|---|",
        *("| " + " | ".join(r) + " |" for r in table),
        "",
    ]
    text = "\n".join(lines)
    print(text)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_suffix(".md.tmp")
    tmp.write_text(text)
    os.replace(tmp, args.out)


if __name__ == "__main__":
    main()
