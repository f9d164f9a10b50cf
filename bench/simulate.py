"""Benchmark of the built-in simulator: each scenario on a ~3,000-tet mesh, 2 s at 30 fps.

For every case (the five built-in scenarios and real meshes from ../shared/data/meshes dropped
and smashed) prints and writes to ``bench/results/simulate.json``: pieces, pieces with at least
1 % of the volume, the volume in smaller ones, the largest edge stretch over all frames, the
deepest penetration into the ground and into other pieces (fractions of the object's size, the
latter checked exactly on every frame), inverted tets, radial cracks (squash), and the lattice
and simulation wall times. Targets (issue 14): drop 4-40 big pieces, smash 5-60, tear 2-6, bend
2-5, squash ≥ 3 radial cracks with max stretch ≤ 4; dust ≤ 5 %; ≤ 10 s per scenario. Run from
the repository root with the package importable::

    python bench/simulate.py [--tets 3000] [--duration 2] [--fps 30] [--meshes DIR]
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

from fracref.errors import InputError
from fracref.sim import DEFAULT_MATERIAL, simulate, tetmesh
from fracref.sim.stats import lowres_stats, radial_cracks
from fracref.surface import load_surface

BUILTIN = [("drop", "builtin:pot"), ("smash", "builtin:rock"), ("tear", "builtin:jello"), ("bend", "builtin:branch"), ("squash", "builtin:clay")]
REAL = [("drop", "bunny_odedstein.obj"), ("drop", "armadillo_libigl.obj"), ("smash", "spot_crane.obj"), ("smash", "bunny_watertight_quartet.obj")]
TARGET = {"drop": (4, 40), "smash": (5, 60), "tear": (2, 6), "bend": (2, 5), "squash": (1, None)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tets", type=int, default=3000)
    ap.add_argument("--duration", type=float, default=2.0)
    ap.add_argument("--fps", type=float, default=30.0)
    ap.add_argument("--meshes", default=os.environ.get("FRACREF_MESHES", str(Path(__file__).resolve().parents[2] / "shared" / "data" / "meshes")))
    ap.add_argument("--only", default=None, help="comma-separated scenario names to run")
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent / "results" / "simulate.json"))
    args = ap.parse_args()
    cases = list(BUILTIN)
    meshes = Path(args.meshes)
    cases += [(s, str(meshes / m)) for s, m in REAL if (meshes / m).is_file()]
    if args.only:
        keep = set(args.only.split(","))
        cases = [c for c in cases if c[0] in keep]
    rows = []
    for scenario, shape in cases:
        try:
            surface = load_surface(shape)
        except InputError as e:  # a shared mesh that is not a closed surface: say so, go on
            print(f"skipped {shape}: {e}", flush=True)
            continue
        t0 = time.perf_counter()
        mesh = tetmesh(surface, tets=args.tets)
        t1 = time.perf_counter()
        anim = simulate(mesh, scenario=scenario, duration=args.duration, fps=args.fps, seed=0)
        t2 = time.perf_counter()
        s = lowres_stats(anim)
        lo, hi = TARGET[scenario]
        row = {
            "scenario": scenario,
            "shape": shape if shape.startswith("builtin:") else Path(shape).name,
            "material": DEFAULT_MATERIAL[scenario],
            **s.as_dict(),
            "radial_cracks": radial_cracks(anim) if scenario == "squash" else None,
            "target_big_pieces": [lo, hi],
            "lattice_s": round(t1 - t0, 3),
            "simulate_s": round(t2 - t1, 3),
        }
        rows.append(row)
        print(json.dumps(row), flush=True)
    machine = {
        "machine": os.environ.get("FRACREF_MACHINE", "2-core"),
        "cpus": os.cpu_count(),
        "platform": platform.platform(),
        "load_average": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
    }
    table = Table(title=f"fracref simulate: {args.duration:g} s at {args.fps:g} fps, ~{args.tets} tets (load {machine['load_average']:.1f})")
    cols = ("scenario", "shape", "material", "tets", "pieces", "big", "target", "dust %", "max stretch",
            "ground %", "inter-piece %", "inverted", "radial", "simulate s")
    for col in cols:
        table.add_column(col, justify="left" if col in ("scenario", "shape", "material") else "right")
    for r in rows:
        lo, hi = r["target_big_pieces"]
        table.add_row(r["scenario"], r["shape"], r["material"], f"{r['tets']:,}", str(r["pieces"]), str(r["big_pieces"]),
                      f"{lo}-{hi if hi else ''}", f"{100 * r['dust_volume']:.1f}", f"{r['max_stretch']:.2f}",
                      f"{100 * r['ground_penetration']:.2f}", f"{100 * r['piece_penetration']:.2f}", str(r["inverted_tets"]),
                      "" if r["radial_cracks"] is None else str(r["radial_cracks"]), f"{r['simulate_s']:.2f}")
    Console(width=200).print(table)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".json.tmp")
    tmp.write_text(json.dumps({"machine": machine, "args": vars(args), "rows": rows}, indent=2))
    tmp.replace(out)


if __name__ == "__main__":
    main()
