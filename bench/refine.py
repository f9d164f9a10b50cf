"""Stage ③ benchmark from Python: refine a crack and report the time per phase.

    python bench/refine.py [ANIM.lowres.npz|.pvd] [--surface MESH] [--budget 100000]
                           [--target-edge 0.01] [--max-edge 0.028] [--json out.json]

Without an animation it uses a procedural split_block of 8 × 8 × 8 cubes (3,072 tets) in three
pieces meeting at a junction. The field is uniform (ψ = 1: area-minimising flow) until the field
presets land; the Rust bench (`cargo bench -p fracref-core --bench refine`) uses a rock-like
analytic field. Prints a table (rich) and writes JSON with the machine and build it ran on.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np
from rich.console import Console
from rich.table import Table

from fracref._core import Field
from fracref.atomic import atomic_file
from fracref.lowres import load_animation, split_block
from fracref.refine import crack_intersections, refine_crack


def default_animation():
    def thirds(c: np.ndarray) -> np.ndarray:
        return np.where(c[:, 0] >= 2.0, 2, np.where(c[:, 1] >= 2.0, 1, 0))

    return split_block((8, 8, 8), spacing=0.5, label=thirds, frames=5, separate_at=[0.2, 0.4, 0.6])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("anim", nargs="?", help="a .lowres.npz or .pvd (default: a procedural block)")
    ap.add_argument("--surface", help="the exterior surface E (any format meshio reads)")
    ap.add_argument("--budget", type=int, default=100_000)
    ap.add_argument("--target-edge", type=float, default=0.01)
    ap.add_argument("--max-edge", type=float, default=0.028)
    ap.add_argument("--json", help="write the results here")
    args = ap.parse_args()

    anim = load_animation(args.anim) if args.anim else default_animation()
    surface = None
    if args.surface:
        import meshio

        m = meshio.read(args.surface)
        surface = (m.points[:, :3], m.cells_dict["triangle"])
    t = time.perf_counter()
    crack, stats = refine_crack(anim, Field.uniform(1.0), surface=surface, target_edge=args.target_edge,
                                max_edge=args.max_edge, vertex_budget=args.budget, return_stats=True)
    wall = time.perf_counter() - t
    t = time.perf_counter()
    hits = len(crack_intersections(crack.vertices, crack.faces))
    check = time.perf_counter() - t
    crack.validate()

    table = Table(title=f"refine: {len(anim.tets)} tets, {stats.vertices_in} -> {stats.vertices_out} crack vertices")
    table.add_column("phase")
    table.add_column("seconds", justify="right")
    for name, value in [("flow", stats.flow_seconds), ("remesh", stats.remesh_seconds),
                        ("guard", stats.guard_seconds), ("total (wall)", wall),
                        ("exact intersection check", check)]:
        table.add_row(name, f"{value:.3f}")
    Console().print(table)
    print(f"faces {stats.faces_out}, splits {stats.splits}, insertions {stats.insertions}, flips {stats.flips}, "
          f"refused {stats.refused}, intersecting pairs {hits}")
    if args.json:
        record = {
            "machine": f"{os.cpu_count()}-core {platform.machine()}",
            "build": "release (maturin)",
            "tets": int(len(anim.tets)),
            "vertices_in": stats.vertices_in,
            "vertices_out": stats.vertices_out,
            "faces_out": stats.faces_out,
            "flow_s": stats.flow_seconds,
            "remesh_s": stats.remesh_seconds,
            "guard_s": stats.guard_seconds,
            "total_s": wall,
            "intersecting_pairs": hits,
        }
        with atomic_file(args.json) as tmp:
            tmp.write_text(json.dumps(record, indent=2))


if __name__ == "__main__":
    main()
