"""Export speed and size on the bunny case: USD, rest fragments (+ glTF), OBJ/PLY sequences by
the old Python writer and the native one, in the same run. Writes bench/results/export.json.

    python bench/export.py [--budget 58000] [--cache /tmp/fracref-export-scene] [--no-python]

The scene (bunny drop, 3000 tets, 2 s at 30 fps, rock strength) is built once with the
pipeline; ``--cache DIR`` keeps it between runs, so re-measuring the writers is quick.
"""

from __future__ import annotations

import argparse
import os
import pickle
import shutil
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import MESHES, write_json  # noqa: E402

from fracref.config import Settings  # noqa: E402
from fracref.export import write_fragments, write_sequence, write_usd  # noqa: E402
from fracref.export.normals import CornerNormals, NormalMotion  # noqa: E402
from fracref.pipeline import refine  # noqa: E402
from fracref.sim import simulate  # noqa: E402
from fracref.surface import load_surface  # noqa: E402


def scene(budget: int, cache: Path | None):  # noqa: ANN201
    """(fragments, rig, anim, pipeline stage seconds), from ``cache`` (a folder) when it has them."""
    from fracref.lowres import load_animation, save_lowres
    from fracref.rig import load_rig

    if cache and (cache / "fragments.pkl").is_file():
        frags, stages = pickle.loads((cache / "fragments.pkl").read_bytes())
        return frags, load_rig(cache / "scene.rig.npz"), load_animation(cache / "scene.lowres.npz"), stages
    surface = load_surface(MESHES / "bunny_watertight_quartet.obj")
    anim = simulate(surface, scenario="drop", material="brittle", tets=3000, duration=2.0, fps=30.0, seed=0)
    settings = Settings()
    settings.refine.vertex_budget = budget
    r = refine(anim, surface=surface, settings=settings)
    if cache:
        cache.mkdir(parents=True, exist_ok=True)
        save_lowres(r.anim, cache / "scene.lowres.npz")
        r.rig.save(cache / "scene.rig.npz")
        (cache / "fragments.pkl").write_bytes(pickle.dumps((r.fragments, r.report["stages"])))
    return r.fragments, r.rig, r.anim, r.report["stages"]


def size(path: Path) -> int:
    return path.stat().st_size if path.is_file() else sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def rss_mib() -> float:
    """Resident memory of this process now, in MiB (Linux)."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def timed(fn, path: Path) -> dict:  # noqa: ANN001
    """Seconds, MiB and MB/s of ``fn()`` writing ``path``, from scratch (no cached normals), and
    how far the resident memory rose above its level before the call (sampled every 5 ms)."""
    from fracref.export import normals

    normals._CACHE.clear()
    before = rss_mib()
    peak = [before]
    done = threading.Event()

    def sample() -> None:
        while not done.wait(0.005):
            peak[0] = max(peak[0], rss_mib())

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    t = time.perf_counter()
    fn()
    s = time.perf_counter() - t
    done.set()
    sampler.join()
    b = size(path)
    return {"seconds": s, "mib": b / 2**20, "mb_per_s": b / 1e6 / s, "rss_rise_mib": max(peak[0], rss_mib()) - before}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--budget", type=int, default=58_000)
    ap.add_argument("--cache", type=Path, default=None)
    ap.add_argument("--no-python", action="store_true", help="skip the (slow) Python sequence writer")
    args = ap.parse_args()
    if not (MESHES / "bunny_watertight_quartet.obj").is_file():
        sys.exit(f"no {MESHES / 'bunny_watertight_quartet.obj'}: set FRACREF_MESHES")
    fragments, rig, anim, stages = scene(args.budget, args.cache)
    out: dict = {
        "case": {"mesh": "bunny_watertight_quartet.obj", "vertex_budget": args.budget, "fragments": len(fragments),
                 "vertices": fragments.vertex_count, "faces": fragments.face_count, "frames": anim.frame_count},
        "pipeline_stages": stages,
    }
    t = time.perf_counter()
    CornerNormals.build(fragments, rig.offsets)
    out["normals_grouping_seconds"] = time.perf_counter() - t
    motion = NormalMotion(CornerNormals.build(fragments, rig.offsets), rig, anim)
    t = time.perf_counter()
    for k in range(anim.frame_count):
        motion.values(anim.frames[k], anim.times[k])
    out["normals_per_frame_seconds"] = (time.perf_counter() - t) / anim.frame_count
    tmp = Path(tempfile.mkdtemp(prefix="fracref-export-"))
    try:
        out["usd"] = timed(lambda: write_usd(tmp / "a.usdc", fragments, rig, anim), tmp / "a.usdc")
        out["usd_without_normals"] = timed(lambda: write_usd(tmp / "b.usdc", fragments, rig, anim, normals=False), tmp / "b.usdc")
        out["rest_fragments_obj_glb"] = timed(lambda: write_fragments(tmp / "rest", fragments, rig=rig, anim=anim), tmp / "rest")
        out["rest_glb_mib"] = size(tmp / "rest" / "fragments.glb") / 2**20
        for fmt in ("obj", "ply"):
            out[f"{fmt}_sequence_native"] = timed(lambda: write_sequence(tmp / f"n_{fmt}", fragments, rig, anim, format=fmt), tmp / f"n_{fmt}")
            shutil.rmtree(tmp / f"n_{fmt}")
            if not args.no_python:
                out[f"{fmt}_sequence_python"] = timed(lambda: write_sequence(tmp / f"p_{fmt}", fragments, rig, anim, format=fmt, native=False), tmp / f"p_{fmt}")
                shutil.rmtree(tmp / f"p_{fmt}")
                out[f"{fmt}_native_speedup"] = out[f"{fmt}_sequence_python"]["seconds"] / out[f"{fmt}_sequence_native"]["seconds"]
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    for k, v in out.items():
        if isinstance(v, dict) and "seconds" in v:
            print(f"{k:28s} {v['seconds']:7.2f} s {v['mib']:9.1f} MiB {v['mb_per_s']:8.1f} MB/s  RSS +{v['rss_rise_mib']:.0f} MiB")
        elif k.endswith("speedup") or k.endswith("seconds"):
            print(f"{k:28s} {v:7.2f}")
    print(write_json("export", out))


if __name__ == "__main__":
    main()
