"""One fracture refined with four strength fields, side by side: the README's gallery.

    python examples/gallery.py [--out docs/images] [--tets 3000] [--vertex-budget 20000]

The built-in rock is smashed by a sphere (the built-in simulator, seed 0), then the same low-res
animation is refined with the ``uniform``, ``rock``, ``wood`` and ``marble`` strength presets
(their defaults, seed 0). Written into ``--out``:

- ``gallery.png``: one column per field (the low-res pieces first), the rest-pose fragments pulled
  apart on top, below them close-ups of the two largest fragments, every column from the same
  cameras (so the columns compare crack for crack);
- ``gallery_<preset>.png``: each field's exploded view beside the low-res one (``fracref preview
  --exploded --before-after``).

Deterministic (same seeds, same pictures) and quick (about a minute on two cores).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from fracref.config import Settings
from fracref.pipeline import refine
from fracref.preview import render_exploded, render_gallery
from fracref.sim import simulate
from fracref.surface import load_surface

PRESETS = ("uniform", "rock", "wood", "marble")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="docs/images", help="folder for the PNGs (default docs/images)")
    ap.add_argument("--tets", type=int, default=3000, help="low-res tets (default 3000, the simulator's)")
    ap.add_argument("--vertex-budget", type=int, default=20000, help="refined crack vertices (default 20000)")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    surface = load_surface("builtin:rock")
    anim = simulate(surface, scenario="smash", tets=args.tets, seed=0)
    print(f"simulated: {anim.tet_count} tets, {anim.frame_count} frames ({time.perf_counter() - started:.1f} s)")
    with tempfile.TemporaryDirectory() as tmp:
        results = []
        for name in PRESETS:
            settings = Settings()
            settings.strength.preset = name
            settings.refine.vertex_budget = args.vertex_budget
            settings.output.usd = str(Path(tmp) / f"{name}.usdc")
            report = refine(anim, surface=surface, settings=settings).report
            s = report["mean_strength"]
            print(
                f"refined with {name:8s}: {report['fragments']} fragments, {report['crack_vertices']:,} crack vertices, "
                f"mean strength on the crack {s['lowres']:.3f} -> {s['refined']:.3f}"
            )
            results.append((name, settings.output.usd))
        pictures = [render_gallery(results, out / "gallery.png", lowres=anim, size=(400, 320))]
        for name, usd in results:
            pictures.append(render_exploded(usd, out / f"gallery_{name}.png", lowres=anim, close_ups=4, size=(300, 225)))
        for path in pictures:
            print(f"wrote {path} ({path.stat().st_size / 1024:.0f} KiB)")
    print(f"done in {time.perf_counter() - started:.1f} s")


if __name__ == "__main__":
    main()
