"""Benchmark of stages ⑤–⑦: bind, evaluate every frame, write a .usdc.

Target (issue 7): 174,000 output vertices, 240 frames: evaluation of all frames ≤ 0.5 s, the
``.usdc`` written in ≤ 3 s. The fragments are built procedurally (the boundary of each piece of
a block, finely subdivided; ``tests/blockfragments.py``) from a ``split_block`` animation in
four pieces separating at staggered times while the whole block falls, so every frame moves.

    python bench/rig.py [--levels 4] [--frames 240] [--json bench/results/rig.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from blockfragments import block_fragments  # noqa: E402

from fracref.export import usd_problems, write_usd  # noqa: E402
from fracref.lowres import extract_crack, split_block  # noqa: E402
from fracref.refine import RefinedCrack  # noqa: E402
from fracref.rig import bind  # noqa: E402


CELLS = (10, 10, 6)
SPACING = 0.1


def quadrants(c: np.ndarray) -> np.ndarray:
    """Four pieces: the block cut in half along x and along y."""
    return (c[:, 0] > CELLS[0] * SPACING / 2).astype(int) + 2 * (c[:, 1] > CELLS[1] * SPACING / 2).astype(int)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--levels", type=int, default=4, help="1→4 subdivisions of the fragment surfaces")
    ap.add_argument("--frames", type=int, default=240)
    ap.add_argument("--json", type=Path, default=Path(__file__).resolve().parent / "results" / "rig.json")
    args = ap.parse_args()

    fps = 24.0
    base = split_block(
        CELLS, spacing=SPACING, label=quadrants, frames=args.frames, duration=(args.frames - 1) / fps,
        separate_at=[1.0, 2.0, 3.0, 4.0], speed=0.2,
    )
    t = base.times[:, None, None]
    anim = base.replace(frames=base.frames + np.array([0.0, 0.0, -0.5])[None, None] * t**2 * 0.1)
    crack = extract_crack(anim)
    refined = RefinedCrack.unrefined(anim)
    frags = block_fragments(anim, crack, levels=args.levels)

    rows = []

    def timed(name, fn):  # noqa: ANN001, ANN202
        w, c = time.perf_counter(), time.process_time()
        out = fn()
        rows.append((name, time.perf_counter() - w, time.process_time() - c))
        return out

    rig = timed("bind", lambda: bind(frags, refined, crack, anim))
    timed("evaluate all frames (float64, streamed)", lambda: sum(float(x[0, 0]) for _, _, x in rig.frames(anim)))
    timed("evaluate all frames (float32 + extents, export path)", lambda: sum(float(x[0, 0]) for _, _, x, _ in rig.frames_f32(anim)))

    with tempfile.TemporaryDirectory(dir=os.environ.get("FRACREF_BENCH_DIR")) as d:
        path = Path(d) / "bench.usdc"
        timed("write .usdc (evaluation included)", lambda: write_usd(path, frags, rig, anim))
        size = path.stat().st_size
        t0 = time.perf_counter()
        problems = usd_problems(path)
        check = time.perf_counter() - t0

    jumps = rig.switch_jumps(anim)
    result = {
        "machine": f"{os.cpu_count()}-core {platform.machine()} ({platform.node()})",
        "build": "release (maturin, profile.release: thin LTO)",
        "vertices": len(rig),
        "faces": frags.face_count,
        "fragments": len(frags),
        "frames": anim.frame_count,
        "low_res_tets": anim.tet_count,
        "load_average_1min": os.getloadavg()[0],
        "wall_seconds": {name: round(w, 4) for name, w, _ in rows},
        "cpu_seconds": {name: round(c, 4) for name, _, c in rows},
        "usdc_bytes": size,
        "usd_problems": problems,
        "usd_check_seconds": round(check, 3),
        "largest_switch_jump": float(jumps.max()),
    }
    table = Table(title=f"rig + USD export, {result['machine']}, {result['build']}, load {result['load_average_1min']:.1f}")
    table.add_column("step")
    table.add_column("wall s", justify="right")
    table.add_column("cpu s (all threads)", justify="right")
    for name, w, c in rows:
        table.add_row(name, f"{w:.3f}", f"{c:.3f}")
    console = Console()
    console.print(table)
    console.print(
        f"{len(rig):,} vertices, {frags.face_count:,} faces, {len(frags)} fragments, {anim.frame_count} frames; "
        f".usdc {size / 1e6:.1f} MB; validity problems: {len(problems)}; largest jump at a switch {jumps.max():.4g}"
    )
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
