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
from common import print_table, write_json  # noqa: E402
from paper_table import CASES  # noqa: E402

from fracref.assemble import assemble, validate_fragments  # noqa: E402
from fracref.config import Settings  # noqa: E402
from fracref.field import preset  # noqa: E402
from fracref.lowres import extract_crack  # noqa: E402
from fracref.pipeline import _strength_field, mean_strength, refine  # noqa: E402
from fracref.refine import RefinedCrack, crack_intersections  # noqa: E402
from fracref.sim import simulate  # noqa: E402
from fracref.surface import load_surface  # noqa: E402


def subdivide(crack: RefinedCrack, target: int) -> RefinedCrack:
    """Midpoint 4-to-1 subdivision until at least ``target`` vertices; faces keep their sides,
    time and source; new vertices take the correspondence of an end of their edge's face."""
    V, F = crack.vertices, crack.faces
    fp, ft, fti, fs = crack.face_pieces, crack.face_tets, crack.face_times, crack.face_source
    while len(V) < target:
        e = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
        uniq, inv = np.unique(e, axis=0, return_inverse=True)
        mid = len(V) + inv.reshape(3, -1).T  # (F, 3): midpoints of edges 01, 12, 20
        V = np.concatenate([V, 0.5 * (V[uniq[:, 0]] + V[uniq[:, 1]])])
        a, b, c = F[:, 0], F[:, 1], F[:, 2]
        m01, m12, m20 = mid[:, 0], mid[:, 1], mid[:, 2]
        F = np.concatenate([np.stack(x, 1) for x in ((a, m01, m20), (m01, b, m12), (m20, m12, c), (m01, m12, m20))])
        fp, ft, fti, fs = (np.tile(x, (4,) + (1,) * (x.ndim - 1)) for x in (fp, ft, fti, fs))
    n = len(V)
    # Correspondence: the low-res face of one face using the vertex (barycentric: its nearest
    # point is not needed by assembly, which is all the baseline is cut with).
    source_face = np.zeros(n, dtype=np.int64)
    source_face[F.ravel()] = np.repeat(fs, 3)
    return RefinedCrack(
        vertices=V, faces=F.astype(np.int64), face_pieces=fp, face_tets=ft, face_times=fti, face_source=fs,
        vertex_source_face=source_face, vertex_source_bary=np.tile([1.0, 0.0, 0.0], (n, 1)),
        vertex_kind=np.zeros(n, dtype=np.uint8),
    )


def vertex_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    out = np.zeros_like(V)
    for k in range(3):
        np.add.at(out, F[:, k], n)
    return out / np.maximum(np.linalg.norm(out, axis=1, keepdims=True), 1e-300)


def deviation(refined: RefinedCrack, crack) -> float:  # noqa: ANN001
    """RMS distance of refined vertices from their low-res correspondence points."""
    tri = crack.vertices[crack.faces[refined.vertex_source_face]]  # (V, 3, 3)
    p = np.einsum("vk,vkd->vd", refined.vertex_source_bary, tri)
    return float(np.sqrt(np.mean(np.sum((refined.vertices - p) ** 2, axis=1))))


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
    sub = subdivide(RefinedCrack.unrefined(anim), target)
    lo, hi = E.bounds()
    noise_field = preset("clay", scale=float(np.linalg.norm(hi - lo)) / 16, seed=1)
    s = np.asarray(noise_field.strength(np.ascontiguousarray(sub.vertices)))
    s = (s - s.mean()) / max(s.std(), 1e-12)
    displaced = sub.vertices + (amplitude * s)[:, None] * vertex_normals(sub.vertices, sub.faces)
    noisy = RefinedCrack(**{**{k: getattr(sub, k) for k in RefinedCrack.__dataclass_fields__}, "vertices": displaced})
    base["crack_vertices"] = len(displaced)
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
