"""Benchmark of the built-in simulator: each scenario on a ~3,000-tet mesh, 2 s at 30 fps.

Prints a table (scenario, shape, material, tets, frames, pieces, separated faces, lattice and
simulation wall time) and writes ``bench/results/simulate.json``. Target: ≤ 10 s wall per scenario on
the project's 2-core machine. Run from the repository root after ``pip install .`` (release
build)::

    python bench/simulate.py [--tets 3000] [--duration 2] [--fps 30]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

from rich.console import Console
from rich.table import Table

from fracref.lowres import extract_crack
from fracref.sim import DEFAULT_MATERIAL, simulate, tetmesh
from fracref.surface import load_surface

CASES = [("drop", "pot"), ("smash", "rock"), ("tear", "jello"), ("bend", "branch"), ("squash", "clay")]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tets", type=int, default=3000)
    ap.add_argument("--duration", type=float, default=2.0)
    ap.add_argument("--fps", type=float, default=30.0)
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent / "results" / "simulate.json"))
    args = ap.parse_args()
    rows = []
    for scenario, shape in CASES:
        surface = load_surface(f"builtin:{shape}")
        t0 = time.perf_counter()
        mesh = tetmesh(surface, tets=args.tets)
        t1 = time.perf_counter()
        anim = simulate(mesh, scenario=scenario, duration=args.duration, fps=args.fps, seed=0)
        t2 = time.perf_counter()
        crack = extract_crack(anim)
        rows.append(
            {
                "scenario": scenario,
                "shape": f"builtin:{shape}",
                "material": DEFAULT_MATERIAL[scenario],
                "tets": anim.tet_count,
                "frames": anim.frame_count,
                "pieces": crack.piece_count,
                "pieces_over_10_tets": int((crack.piece_tet_counts > 10).sum()),
                "separated_faces": len(anim.crack_tets),
                "lattice_s": round(t1 - t0, 3),
                "simulate_s": round(t2 - t1, 3),
                "wall_s": round(t2 - t0, 3),
            }
        )
    machine = {
        "machine": os.environ.get("FRACREF_MACHINE", "2-core"),
        "cpus": os.cpu_count(),
        "platform": platform.platform(),
        "build": "release (maturin, pip install)",
        "load_average": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
    }
    table = Table(title=f"fracref simulate: {args.duration:g} s at {args.fps:g} fps, ~{args.tets} tets ({machine['machine']}, {machine['build']})")
    for col in ("scenario", "shape", "material", "tets", "frames", "pieces", "pieces >10 tets", "separated faces", "lattice s", "simulate s", "wall s"):
        table.add_column(col, justify="right" if col not in ("scenario", "shape", "material") else "left")
    for r in rows:
        table.add_row(r["scenario"], r["shape"], r["material"], f"{r['tets']:,}", str(r["frames"]), str(r["pieces"]),
                      str(r["pieces_over_10_tets"]), f"{r['separated_faces']:,}", f"{r['lattice_s']:.2f}",
                      f"{r['simulate_s']:.2f}", f"{r['wall_s']:.2f}")
    Console(width=170).print(table)
    Path(args.out).write_text(json.dumps({"machine": machine, "args": vars(args), "rows": rows}, indent=2))


if __name__ == "__main__":
    main()
