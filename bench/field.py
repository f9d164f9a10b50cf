"""Stage ② from Python: narrow-band build, fill and memory, and ψ + ∇ψ samples per second.

    python bench/field.py [--points 4000000] [--tets 3000] [--no-json]

The case is the crack of a bunny drop, as the pipeline builds it: ``fracref.sim.simulate`` of
``bunny_watertight_quartet.obj`` (about 3,000 tets), ``extract_crack``, the rock preset at a
scale of 1/8 of the bounding-box diagonal, and ψ with the exterior surface E (the bunny itself;
the cage of the low-res mesh for the fallback). Without the mesh (see ``bench/common.py``: ``FRACREF_MESHES``) it falls back to a
procedural block (``split_block``, 12³ Kuhn cubes broken by two wavy surfaces).

Sample points: crack vertices jittered by up to ±w/2 (the band the refined crack lives in), in
random order and sorted into cells of side w (a mesh's vertex order is spatially coherent). For
each voxel, the band is built lazily and sampled (the first pass fills the blocks it touches),
then filled up front as an eager build would. Writes ``bench/results/field.json``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import MESHES, machine, print_table, write_json  # noqa: E402

from fracref.field import mean_edge_length, preset, separation_field  # noqa: E402
from fracref.field.mesh import as_surface  # noqa: E402
from fracref.lowres import extract_crack, split_block  # noqa: E402
from fracref.pipeline import cage_surface  # noqa: E402

BUNNY = MESHES / "bunny_watertight_quartet.obj"


def bunny_case(tets: int):  # noqa: ANN201
    from fracref.sim import simulate

    anim = simulate(str(BUNNY), scenario="drop", tets=tets, seed=0)
    return "bunny drop", anim


def block_case():  # noqa: ANN201
    n = 12

    def label(c: np.ndarray) -> np.ndarray:
        a = c[:, 0] > 1.0 + 0.15 * np.sin(3.0 * c[:, 1])
        b = c[:, 2] > 1.0 + 0.15 * np.cos(2.0 * c[:, 0])
        return a.astype(int) + 2 * b.astype(int)

    return "procedural block", split_block((n, n, n), spacing=2.0 / n, label=label, frames=2)


def rate(psi, pts: np.ndarray) -> float:  # noqa: ANN001
    t = time.perf_counter()
    values, _ = psi.sample(pts)
    secs = time.perf_counter() - t
    assert values.min() > 0
    return len(pts) / secs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--points", type=int, default=4_000_000)
    ap.add_argument("--tets", type=int, default=3000, help="lattice tets of the bunny drop")
    ap.add_argument("--no-json", action="store_true", help="print only")
    args = ap.parse_args()
    t = time.perf_counter()
    name, anim = bunny_case(args.tets) if BUNNY.exists() else block_case()
    sim_s = time.perf_counter() - t
    crack = extract_crack(anim)
    t = time.perf_counter()
    E = as_surface(str(BUNNY), "surface") if BUNNY.exists() else cage_surface(anim).validate()
    surface_load_s = time.perf_counter() - t
    lo, hi = anim.rest_positions.min(0), anim.rest_positions.max(0)
    strength = preset("rock", scale=float(np.linalg.norm(hi - lo)) / 8.0)
    edge = mean_edge_length(crack)
    w = 1.5 * edge
    rng = np.random.default_rng(0)
    V = crack.vertices[rng.integers(0, len(crack.vertices), args.points)]
    pts = np.ascontiguousarray(V + rng.uniform(-0.5 * w, 0.5 * w, size=V.shape))
    order = np.lexsort(tuple(np.floor(pts[:, a] / w).astype(np.int64) for a in (2, 1, 0)))
    coherent = np.ascontiguousarray(pts[order])
    t = time.perf_counter()
    direct = separation_field(strength, crack, surface=E, narrow_band=False)
    direct_build_s = time.perf_counter() - t
    direct_rate = rate(direct, pts[:100_000])
    rows = []
    for voxel in (None, edge / 8.0, edge / 16.0):
        t = time.perf_counter()
        psi = separation_field(strength, crack, surface=E, voxel=voxel)
        build = time.perf_counter() - t
        t = time.perf_counter()
        psi.sample(pts)
        first = time.perf_counter() - t
        touched = psi.band_info()
        random_rate = rate(psi, pts)
        coherent_rate = rate(psi, coherent)
        t = time.perf_counter()
        psi.fill_band()
        fill_rest = time.perf_counter() - t
        info = psi.band_info()
        t = time.perf_counter()
        eager = separation_field(strength, crack, surface=E, voxel=voxel, eager=True)
        eager_s = time.perf_counter() - t
        check = rng.integers(0, len(pts), 10_000)
        assert np.array_equal(eager.sample(pts[check])[0], psi.sample(pts[check])[0])
        rows.append({
            "voxel": info["voxel"],
            "voxel_rule": "default" if voxel is None else ("ℓ/8" if voxel == edge / 8.0 else "ℓ/16"),
            "blocks": info["blocks"],
            "nodes": info["blocks"] * 729,
            "build_lazy_s": build,
            "first_pass_s": first,
            "blocks_touched": touched["filled"],
            "memory_touched_mib": touched["bytes"] / 2**20,
            "memory_filled_mib": info["bytes"] / 2**20,
            "fill_rest_s": fill_rest,
            "build_eager_s": eager_s,
            "samples_per_s_random": random_rate,
            "samples_per_s_coherent": coherent_rate,
        })
    print_table(
        f"fracref field bench: {name}, {anim.tet_count} tets, {len(crack.faces)} crack faces, ℓ = {edge:.4f}, "
        f"w = {w:.4f}; {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.1f}; release wheel",
        ["voxel", "rule", "blocks", "lazy build s", "1st pass s", "touched", "MiB touched", "MiB all",
         "eager build s", "M/s random", "M/s coherent"],
        [[r["voxel"], r["voxel_rule"], r["blocks"], r["build_lazy_s"], r["first_pass_s"], r["blocks_touched"],
          r["memory_touched_mib"], r["memory_filled_mib"], r["build_eager_s"], r["samples_per_s_random"] / 1e6,
          r["samples_per_s_coherent"] / 1e6] for r in rows],
    )
    print(f"E: {surface_load_s:.2f} s to load and check; ψ without a band (crack BVH + E's distance grid): {direct_build_s:.2f} s, "
          f"{direct_rate / 1e6:.2f} M samples/s; {args.points} points, the first pass includes the lazy fill")
    if not args.no_json:
        m = machine()
        path = write_json("field", {
            "case": name,
            "simulate_s": sim_s,
            "tets": anim.tet_count,
            "crack_faces": len(crack.faces),
            "mean_crack_edge": edge,
            "width": w,
            "points": args.points,
            "load_average": os.getloadavg()[0],
            "surface_load_s": surface_load_s,
            "direct_build_s": direct_build_s,
            "direct_samples_per_s": direct_rate,
            "rows": rows,
        })
        print(f"wrote {path} ({m['cores']} cores)")


if __name__ == "__main__":
    main()
