"""Today's industry approach beside ours: noise on the low-res crack faces.

    python bench/baseline_noise.py [--cases bunny,tree,jello,clay] [--quick]

NVIDIA Blast, Unreal Chaos and Houdini make interior faces look detailed by displacing them with
noise. The baseline here does the same with the low-res crack: subdivide it uniformly (midpoint
4-to-1 splits) to at least our refined crack's vertex count, displace every vertex along its
normal by fractal noise (fBm) scaled to the RMS distance between our refined crack and the
low-res one, then cut E with our own assembly stage. For both, per case: time, self-intersecting
triangle pairs of the crack (exact test), whether assembly gave valid fragments, and the
area-weighted mean strength along the crack inside E (lower = the crack found the weak material).
Results go to ``bench/results/baseline_noise.json``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from common import print_table, write_json  # noqa: E402
from noisecrack import deviation, noise_crack  # noqa: E402
from paper_table import CASES  # noqa: E402

from fracref.assemble import assemble, validate_fragments  # noqa: E402
from fracref.config import Settings  # noqa: E402
from fracref.lowres import extract_crack  # noqa: E402
from fracref.pipeline import _strength_field, mean_strength, refine  # noqa: E402
from fracref.refine import crack_intersections  # noqa: E402
from fracref.sim import simulate  # noqa: E402
from fracref.surface import load_surface  # noqa: E402


def run_case(name: str, quick: bool) -> dict:
    surface_path, scenario, material, strength, _, _, budget = CASES[name]
    if quick:
        budget //= 4
    out: dict = {"case": name}
    try:
        E = load_surface(surface_path)
    except Exception as exc:
        return {**out, "error": f"{type(exc).__name__}: {exc}"}
    anim = simulate(E, scenario=scenario, material=material, tets=3000, duration=2.0, fps=30.0, seed=0)
    crack = extract_crack(anim)
    settings = Settings()
    settings.strength.preset = strength
    settings.refine.vertex_budget = budget
    s_field = _strength_field(settings, crack)
    ours: dict = {}
    t = time.perf_counter()
    try:
        result = refine(anim, surface=E, settings=settings)
        ours["seconds"] = time.perf_counter() - t
        refined = result.refined
        ours["crack_vertices"] = len(refined.vertices)
        ours["self_intersecting_pairs"] = len(crack_intersections(refined.vertices, refined.faces))
        ours["valid_fragments"] = bool(result.report["validation"]["all_closed"] and result.report["validation"]["all_manifold"])
        ours["mean_strength"] = result.report["mean_strength"]["refined"]
        amplitude = deviation(refined, crack)
        target = len(refined.vertices)
    except Exception as exc:
        ours["error"] = f"{type(exc).__name__}: {exc}"
        amplitude = float(np.mean(np.linalg.norm(np.diff(crack.vertices[crack.faces], axis=1), axis=2))) * 0.1
        target = budget
    out["ours"] = ours
    base: dict = {"noise_rms": amplitude}
    t = time.perf_counter()
    noisy = noise_crack(anim, E, amplitude, target)
    base["crack_vertices"] = len(noisy.vertices)
    base["self_intersecting_pairs"] = len(crack_intersections(noisy.vertices, noisy.faces))
    try:
        fragments = assemble(E, noisy, anim, crack=crack)
        base["valid_fragments"] = validate_fragments(fragments, E).ok
    except Exception as exc:
        base["valid_fragments"] = False
        base["assembly_error"] = f"{type(exc).__name__}: {str(exc)[:160]}"
    base["seconds"] = time.perf_counter() - t
    base["mean_strength"] = mean_strength(s_field, E, noisy.vertices, noisy.faces)
    out["baseline"] = base
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    results = [run_case(c, args.quick) for c in args.cases.split(",")]
    rows = []
    for r in results:
        if "error" in r:
            rows.append([r["case"], "skipped: " + r["error"][:50], "", "", "", "", "", "", ""])
            continue
        o, b = r["ours"], r["baseline"]
        fmt = lambda x: "n/a" if x is None else (f"{x:.3f}" if isinstance(x, float) else str(x))  # noqa: E731
        rows.append([
            r["case"], fmt(o.get("seconds")), fmt(b["seconds"]),
            fmt(o.get("self_intersecting_pairs", o.get("error", "")[:30])), fmt(b["self_intersecting_pairs"]),
            fmt(o.get("valid_fragments")), fmt(b["valid_fragments"]),
            fmt(o.get("mean_strength")), fmt(b["mean_strength"]),
        ])
    print_table(
        "ours vs noise-displaced low-res crack (same vertex count, same noise amplitude as our deviation)",
        ["case", "ours s", "noise s", "ours ∩ pairs", "noise ∩ pairs", "ours valid", "noise valid", "ours mean s", "noise mean s"],
        rows,
    )
    print(f"wrote {write_json('baseline_noise', {'quick': args.quick, 'cases': results})}")


if __name__ == "__main__":
    main()
