"""Stage ② from Python: narrow-band build time and ψ + ∇ψ samples per second through ``Field.sample``.

    python bench/field.py [--preset rock] [--cells 12] [--points 2000000] [--json out.json]

The crack is that of ``fracref.lowres.split_block`` (cells³ Kuhn cubes, 6 tets each) broken
into four pieces by two wavy surfaces — a stand-in for a bunny drop until the simulator lands.
Prints a table (machine: the CPU count seen by rayon; build: the installed wheel, release).
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np
from rich.console import Console
from rich.table import Table

from fracref.field import preset, separation_field
from fracref.lowres import extract_crack, split_block


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", default="rock")
    ap.add_argument("--cells", type=int, default=12)
    ap.add_argument("--points", type=int, default=2_000_000)
    ap.add_argument("--json", help="also write the numbers here")
    args = ap.parse_args()
    n = args.cells
    h = 2.0 / n

    def label(c: np.ndarray) -> np.ndarray:
        a = c[:, 0] > 1.0 + 0.15 * np.sin(3.0 * c[:, 1])
        b = c[:, 2] > 1.0 + 0.15 * np.cos(2.0 * c[:, 0])
        return a.astype(int) + 2 * b.astype(int)

    anim = split_block((n, n, n), spacing=h, label=label, frames=2)
    crack = extract_crack(anim)
    strength = preset(args.preset)
    rows = []
    rng = np.random.default_rng(0)
    for voxel in (None, 0.01):
        t = time.perf_counter()
        psi = separation_field(strength, crack, voxel=voxel)
        build = time.perf_counter() - t
        V = crack.vertices[rng.integers(0, len(crack.vertices), args.points)]
        pts = np.ascontiguousarray(V + rng.uniform(-0.15, 0.15, size=V.shape))
        psi.sample(pts[:100_000])
        t = time.perf_counter()
        values, _ = psi.sample(pts)
        rate = len(pts) / (time.perf_counter() - t)
        assert values.min() > 0
        rows.append({"voxel": voxel, "field": repr(psi), "build_s": build, "samples_per_s": rate})
    table = Table(title=f"fracref field bench: {anim.tet_count} tets, {len(crack.faces)} crack faces, {os.cpu_count()} CPUs, release wheel")
    for col in ("voxel", "band", "build (s)", "ψ+∇ψ samples/s"):
        table.add_column(col)
    for r in rows:
        table.add_row("default" if r["voxel"] is None else f"{r['voxel']}", r["field"].split("narrow band")[-1].rstrip(")"), f"{r['build_s']:.2f}", f"{r['samples_per_s'] / 1e6:.1f} M")
    Console().print(table)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"tets": anim.tet_count, "crack_faces": len(crack.faces), "cpus": os.cpu_count(), "rows": rows}, fh, indent=2)


if __name__ == "__main__":
    main()
