"""Render one slice per strength preset (and one of ψ) into docs/images/, for the README.

    python examples/field_presets.py [--out docs/images] [--resolution 192]

Each preset is shown with its default parameters (seed 1) on the plane z = 0.5 over
[0, 2] × [0, 2]; wood's axis is turned to +y and lies in the slice, so the rings show as
stripes crossed by fibres. The ψ image adds the stress proxy of a procedural block split into three pieces.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from fracref.field import PRESETS, preset, render_png, separation_field, slice_image
from fracref.lowres import split_block


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="docs/images", help="folder for the PNGs (default docs/images)")
    ap.add_argument("--resolution", type=int, default=192, help="samples per side (default 192)")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    bounds = (0.0, 2.0, 0.0, 2.0)
    for name in PRESETS:
        kwargs = {} if name == "uniform" else {"seed": 1}
        if name == "wood":
            kwargs["axis"] = (0.0, 1.0, 0.0)
            kwargs["center"] = (1.0, 0.0, 0.5)
        field = preset(name, **kwargs)
        img = slice_image(field, axis="z", value=0.5, bounds=bounds, resolution=args.resolution)
        path = render_png(img, out / f"field_{name}.png", label="s", title=f"{name}, z=0.5", vmin=0.0, vmax=1.0)
        print(f"wrote {path} ({path.stat().st_size / 1024:.0f} KiB)")

    def thirds(c):
        return (c[:, 0] >= 1.0).astype(int) + (c[:, 1] >= 1.0).astype(int) * (c[:, 0] < 1.0)

    anim = split_block((8, 8, 4), spacing=0.25, label=thirds, frames=5)
    psi = separation_field(preset("rock", seed=1), anim, voxel=0.01)
    img = slice_image(psi, axis="z", value=0.5, bounds=bounds, resolution=args.resolution)
    path = render_png(img, out / "field_psi_rock.png", label="ψ", title="ψ: rock + stress, z=0.5")
    print(f"wrote {path} ({path.stat().st_size / 1024:.0f} KiB); {psi!r}")


if __name__ == "__main__":
    main()
