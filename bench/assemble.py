"""Stage ④ end to end from Python: the hole-filled bunny (~70k triangles) cut by a dense
procedural crack network of ~100,000 vertices (three wavy sheets meeting at a junction; the
refined crack of stage ③ is not available yet).

    python bench/assemble.py [--repeat 5] [--json bench/assemble.json]

Prints a table (machine, build, timings, output sizes, validity) and writes it as JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

from fracref.assemble import assemble, validate_fragments
from fracref.lowres import LowresAnimation, split_block
from fracref.refine import RefinedCrack
from fracref.surface import load_surface

ROOT = Path(__file__).resolve().parent.parent
MESHES = Path(os.environ.get("FRACREF_MESHES", ROOT.parent / "shared" / "data" / "meshes"))


def junction_network(c: np.ndarray, r: float, n: int) -> RefinedCrack:
    """Three wavy half-sheets around a vertical axis through ``c`` (axis vertices shared)."""
    ts = np.linspace(0.0, 1.0, n + 1)
    up = np.array([0.0, 0.0, 1.0])
    V = [c + np.outer(2 * ts - 1, up) * r]
    F, P = [], []
    base = n + 1
    si, tj = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    si, tj = si.ravel(), tj.ravel()
    for i in range(3):
        a = 2 * np.pi * i / 3 + 0.2
        d, perp = np.array([np.cos(a), np.sin(a), 0.0]), np.array([-np.sin(a), np.cos(a), 0.0])
        s, t = np.meshgrid(ts[1:], ts, indexing="ij")
        s, t = s.ravel(), t.ravel()
        wave = 0.04 * r * s * np.sin(7 * s + 1.3 * i) * np.cos(5 * t)
        V.append(c + np.outer(s * r, d) + np.outer(wave, perp) + np.outer((2 * t - 1) * r, up))

        def vid(a_: np.ndarray, b_: np.ndarray, base: int = base) -> np.ndarray:
            return np.where(a_ == 0, b_, base + (a_ - 1) * (n + 1) + b_)

        q = [vid(si, tj), vid(si + 1, tj), vid(si + 1, tj + 1), vid(si, tj + 1)]
        F += [np.stack([q[0], q[1], q[2]], 1), np.stack([q[0], q[2], q[3]], 1)]
        P.append(np.tile([i, (i - 1) % 3], (2 * len(si), 1)))
        base += n * (n + 1)
    V, F, P = np.concatenate(V), np.concatenate(F), np.concatenate(P)
    m, nv = len(F), len(V)
    return RefinedCrack.from_dict(
        {
            "vertices": V, "faces": F.astype(np.int64), "face_pieces": P.astype(np.int64),
            "face_tets": np.zeros((m, 2), dtype=np.int64), "face_times": np.zeros(m),
            "face_source": np.arange(m, dtype=np.int64), "vertex_source_face": np.zeros(nv, dtype=np.int64),
            "vertex_source_bary": np.tile([1.0, 0, 0], (nv, 1)), "vertex_kind": np.zeros(nv, dtype=np.uint8),
        }
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    path = MESHES / "bunny_watertight_quartet.obj"
    if not path.is_file():
        raise SystemExit(f"{path} not found (set FRACREF_MESHES)")
    surface = load_surface(path)
    lo, hi = surface.bounds()
    diag = float(np.linalg.norm(hi - lo))
    refined = junction_network((lo + hi) / 2 + 0.013 * (hi - lo), diag, 182)
    size = diag * 4
    base = split_block((1, 1, 1), spacing=size, label=lambda c: np.zeros(len(c), dtype=np.int64), frames=2)
    shift = (lo + hi) / 2 - size / 2
    anim = LowresAnimation.from_arrays(base.rest_positions + shift, base.tets, base.times, base.frames + shift)
    times, core_times = [], []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        frags = assemble(surface, refined, anim, validate=False)
        times.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        assemble(surface, refined, anim, validate=False, check_self_intersections=False)
        core_times.append(time.perf_counter() - t0)
    t0 = time.perf_counter()
    report = validate_fragments(frags, surface)
    t_validate = time.perf_counter() - t0
    row = {
        "machine": f"{os.cpu_count()}-core {platform.machine()}",
        "load_average": os.getloadavg()[0],
        "build": "release wheel (maturin)",
        "E_triangles": int(len(surface.faces)),
        "crack_vertices": int(len(refined.vertices)),
        "crack_faces": int(len(refined.faces)),
        "assemble_s_min": min(times),
        "assemble_s_median": float(np.median(times)),
        "assemble_without_self_intersection_check_s_min": min(core_times),
        "validate_s": t_validate,
        "fragments": len(frags),
        "out_vertices": frags.vertex_count,
        "out_faces": frags.face_count,
        "intersection_points": frags.intersection_points,
        "valid": report.ok,
        "volume_rel_error": abs(report.total_volume - surface.volume()) / surface.volume(),
    }
    width = max(map(len, row))
    for k, v in row.items():
        print(f"{k:<{width}}  {v:.4g}" if isinstance(v, float) else f"{k:<{width}}  {v}")
    if args.json:
        args.json.write_text(json.dumps(row, indent=2) + "\n")


if __name__ == "__main__":
    main()
