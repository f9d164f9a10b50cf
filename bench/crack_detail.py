"""Crack detail, measured from the outputs alone: how far the refined crack leaves the low-res
faces, whether it finds weak material, and whether the strength field controls its roughness.

    python bench/crack_detail.py [--budget N] [--quick]

Per case: simulate (built-in simulator, default parameters), `fracref refine` to a USD with each
strength preset, then read the USD back (fracture subset, `rest` primvar) and the `.lowres.npz`:

- departure: distances of the fracture-face centroids to the low-res crack faces (a dense
  sampling of them), RMS / 90th percentile / max, in ℓ = the mean low-res crack edge;
- mean strength: area-weighted over the fracture faces (each side once), refined / low-res;
- area: the fracture area (one side), and rock / uniform;
- wood only: area-weighted mean |n · axis|, refined / low-res near it.

Writes bench/results/crack_detail.json. Cases: the built-in rock smash, a drop of a real mesh
from ../shared/data/meshes (skipped when absent), the built-in branch bend (wood, along its axis),
and a procedural wavy block (one clean sheet, the easiest case).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from common import MESHES, print_table, write_json

import fracref
from fracref.config import Settings
from fracref.lowres import extract_crack, load_animation, save_lowres, split_block
from fracref.pipeline import _strength_field
from fracref.shapes import icosphere


def lowres_crack(path: Path) -> tuple[np.ndarray, np.ndarray, float]:
    """The low-res crack faces (V, F) of the .lowres.npz (read by fracref's loader; crack data
    derived when the file has none), and ℓ, the mean length of its distinct edges."""
    crack = extract_crack(load_animation(path))
    V, F = crack.vertices, crack.faces
    e = np.unique(np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1), axis=0)
    return V, F, float(np.linalg.norm(V[e[:, 0]] - V[e[:, 1]], axis=1).mean())


def fracture_faces(usd: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centroids, areas and unit normals of the fracture faces in the USD's rest pose."""
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.Open(str(usd))
    C, A, N = [], [], []
    for prim in stage.Traverse():
        if not prim.IsA(UsdGeom.Mesh):
            continue
        mesh = UsdGeom.Mesh(prim)
        F = np.array(mesh.GetFaceVertexIndicesAttr().Get()).reshape(-1, 3)
        R = np.array(UsdGeom.PrimvarsAPI(mesh).GetPrimvar("rest").Get(), float)
        for s in UsdGeom.Subset.GetAllGeomSubsets(mesh):
            if s.GetPrim().GetName() != "fracture":
                continue
            p = R[F[np.array(s.GetIndicesAttr().Get(), int)]]
            n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
            a = 0.5 * np.linalg.norm(n, axis=1)
            C.append(p.mean(axis=1))
            A.append(a)
            N.append(n / np.maximum(2 * a, 1e-300)[:, None])
    return np.concatenate(C), np.concatenate(A), np.concatenate(N)


def sample_triangles(V: np.ndarray, F: np.ndarray, n: int, seed: int = 2) -> np.ndarray:
    rng = np.random.default_rng(seed)
    p = V[F]
    area = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
    k = rng.choice(len(F), n, p=area / area.sum())
    r1, r2 = np.sqrt(rng.random(n)), rng.random(n)
    return (1 - r1)[:, None] * p[k, 0] + (r1 * (1 - r2))[:, None] * p[k, 1] + (r1 * r2)[:, None] * p[k, 2]


def measure(usd: Path, lowres: Path, strength, axis: np.ndarray | None) -> dict:  # noqa: ANN001
    V, F, ell = lowres_crack(lowres)
    C, A, N = fracture_faces(usd)
    p = V[F]
    low_area = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
    S = sample_triangles(V, F, int(min(3e6, max(2e5, low_area.sum() / (ell / 30) ** 2))))
    d = cKDTree(S).query(C, workers=-1)[0] / ell
    s_ref = np.asarray(strength.strength(np.ascontiguousarray(C)))
    # The low-res crack inside E: its faces near a fracture face (within ℓ/2 of one).
    centres = p.mean(axis=1)
    near = cKDTree(C).query(centres, workers=-1)[0] <= 0.5 * ell
    s_low = np.asarray(strength.strength(np.ascontiguousarray(centres)))
    out = {
        "ell": ell,
        "rms_over_ell": float(np.sqrt(np.mean(d**2))),
        "p90_over_ell": float(np.quantile(d, 0.9)),
        "max_over_ell": float(d.max()),
        "fracture_area": float(A.sum() / 2),
        "lowres_area_inside": float(low_area[near].sum()),
        "strength_refined": float((s_ref * A).sum() / A.sum()),
        "strength_lowres": float((s_low * low_area)[near].sum() / max(low_area[near].sum(), 1e-300)),
    }
    out["strength_ratio"] = out["strength_refined"] / out["strength_lowres"]
    if axis is not None:
        n_low = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
        n_low /= np.linalg.norm(n_low, axis=1)[:, None]
        out["n_axis_refined"] = float((np.abs(N @ axis) * A).sum() / A.sum())
        out["n_axis_lowres"] = float((np.abs(n_low @ axis) * low_area)[near].sum() / low_area[near].sum())
        out["n_axis_ratio"] = out["n_axis_refined"] / out["n_axis_lowres"]
    return out


def fracref_cli(*args: str) -> float:
    t = time.perf_counter()
    subprocess.run([sys.executable, "-c", "import sys; from fracref.cli import main; sys.exit(main())", *args], check=True, capture_output=True, text=True)
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--budget", type=int, default=30_000, help="crack vertex budget (default 30000)")
    ap.add_argument("--quick", action="store_true", help="only the wavy block and the rock smash, budget 6000")
    args = ap.parse_args()
    budget = 6000 if args.quick else args.budget
    work = Path(tempfile.mkdtemp(prefix="fracref-crack-"))
    cases: list[tuple[str, str, str, str, list[str], np.ndarray | None]] = []
    # The wavy block: one clean sheet through a unit block, a ball E inside.
    anim = split_block((12, 12, 12), spacing=1 / 12, label=lambda c: (c[:, 0] + 0.15 * np.sin(6 * c[:, 1]) >= 0.5).astype(int),
                       frames=5, separate_at=0.5, speed=0.3)
    save_lowres(anim, work / "wavy.lowres.npz")
    Vb, Fb = icosphere(4)
    Vb = Vb * 0.42 + 0.5
    (work / "ball.obj").write_text("".join(f"v {x} {y} {z}\n" for x, y, z in Vb) + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in Fb))
    cases.append(("wavy block", str(work / "wavy.lowres.npz"), str(work / "ball.obj"), "", ["rock", "uniform", "marble"], None))
    cases.append(("rock smash", "", "builtin:rock", "smash", ["rock", "uniform", "marble"], None))
    if not args.quick:
        real = MESHES / "bunny_odedstein.obj"
        if real.is_file():
            cases.append(("bunny drop", "", str(real), "drop", ["rock", "uniform", "marble"], None))
        cases.append(("branch bend", "", "builtin:branch", "bend", ["wood", "uniform"], np.array([0.0, 0.0, 1.0])))
    rows, results = [], {}
    for name, lowres, surface, scenario, presets, axis in cases:
        tag = name.replace(" ", "_")
        if not lowres:
            lowres = str(work / f"{tag}.lowres.npz")
            fracref_cli("simulate", "--mesh", surface, "--scenario", scenario, "-o", lowres, "--quiet")
        anim_case = load_animation(lowres)
        crack = extract_crack(anim_case)
        case: dict = {"lowres": anim_case.tet_count}
        for preset in presets:
            usd = work / f"{tag}_{preset}.usdc"
            seconds = fracref_cli("refine", lowres, "--surface", surface, "--strength", preset, "--vertex-budget", str(budget), "-o", str(usd))
            s = Settings()
            s.strength.preset = preset
            strength = _strength_field(s, crack)
            m = measure(usd, Path(lowres), strength, axis if preset == "wood" else None)
            m["seconds"] = seconds
            case[preset] = m
            rows.append([name, preset, f"{m['rms_over_ell']:.3f}", f"{m['p90_over_ell']:.3f}", f"{m['strength_ratio']:.3f}",
                         f"{m['fracture_area'] / m['lowres_area_inside']:.3f}", f"{m.get('n_axis_ratio', float('nan')):.3f}", f"{seconds:.1f}"])
        if "rock" in case and "uniform" in case:
            case["rock_over_uniform_area"] = case["rock"]["fracture_area"] / case["uniform"]["fracture_area"]
        results[name] = case
    print_table(f"crack detail at {budget:,} crack vertices (from the USD and .lowres.npz alone)",
                ["case", "strength", "RMS/ℓ", "p90/ℓ", "strength ratio", "area / low-res", "|n·axis| ratio", "refine s"], rows)
    for name, case in results.items():
        if "rock_over_uniform_area" in case:
            print(f"{name}: rock area / uniform area = {case['rock_over_uniform_area']:.3f}")
    print(write_json("crack_detail", {"budget": budget, "fracref": fracref.__version__, "cases": results}))


if __name__ == "__main__":
    main()
