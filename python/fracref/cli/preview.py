"""``fracref preview FILE.usd -o preview.mp4|preview.png [--exploded]``: offscreen previews."""

from __future__ import annotations

import argparse

from ..errors import InputError


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "preview",
        help="render a fracref USD file to an MP4 or a PNG contact sheet (offscreen)",
        description=(
            "Render every mesh of a USD file offscreen (pyvista/VTK with EGL; no display or GPU "
            "needed): fracture faces in a different colour from the exterior, on a ground plane, "
            "framed on the object. With --exploded: the rest-pose fragments pulled apart, with "
            "close-ups of the largest fragments' fracture faces, to judge the crack. "
            'Needs the preview extra: pip install "fracref[preview]".'
        ),
    )
    p.add_argument("file", help="a .usd, .usda or .usdc file written by fracref")
    p.add_argument("-o", "--output", required=True, help="preview.mp4 (every frame) or preview.png (contact sheet)")
    p.add_argument("--frames", help="comma-separated frame indices, or START:STOP[:STEP] (default: all for MP4, 8 for PNG)")
    p.add_argument("--before-after", metavar="LOWRES", help="show this low-res animation (.lowres.npz / .pvd) beside the refined one")
    p.add_argument("--size", default="640x480", help="size of one view in pixels, WxH (default 640x480; an exploded overview is twice that)")
    p.add_argument(
        "--exploded", action="store_true",
        help="a PNG of the rest-pose fragments pulled apart from their centre (fracture faces in their own colour) and close-ups of the largest",
    )
    p.add_argument("--spread", type=float, help="--exploded: how far apart, × each centroid's offset from the centre (default 0.6)")
    p.add_argument("--close-ups", type=int, help="--exploded: close-ups of the N largest fragments, 0 to 8 (default 4)")
    p.set_defaults(run=run)


def parse_frames(text: str | None) -> list[int] | None:
    """``"0,5,9"`` or ``"0:40:10"`` → frame indices; None stays None."""
    if text is None:
        return None
    try:
        if ":" in text:
            parts = [int(x) for x in text.split(":")]
            return list(range(*parts))
        return [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise InputError(f"--frames {text!r}: give indices like 0,5,9 or a range like 0:40:10") from None


def run(args: argparse.Namespace) -> int:
    from . import checks

    inputs = [x for x in (args.file, args.before_after) if x]
    checks.output_file("-o", args.output, suffixes=(".png", ".mp4"), inputs=inputs)
    from ..preview import render_exploded, render_preview

    try:
        w, h = (int(x) for x in args.size.lower().split("x"))
    except ValueError:
        raise InputError(f"--size {args.size!r}: give WxH, e.g. 640x480") from None
    if not (16 <= w <= 4096 and 16 <= h <= 4096):
        raise InputError(f"--size {args.size!r}: give each side between 16 and 4096 pixels")
    if args.exploded:
        if args.frames is not None:
            raise InputError("--frames does not apply to --exploded (it draws the rest pose); drop one of them")
        if not args.output.lower().endswith(".png"):
            raise InputError(f"{args.output}: --exploded writes a .png")
        spread = 0.6 if args.spread is None else args.spread
        close_ups = 4 if args.close_ups is None else args.close_ups
        if not spread >= 0:
            raise InputError(f"--spread {spread}: give a number >= 0 (0 draws the pieces in place)")
        if not 0 <= close_ups <= 8:
            raise InputError(f"--close-ups {close_ups}: give 0 to 8")
    elif args.spread is not None or args.close_ups is not None:
        raise InputError("--spread and --close-ups only apply to --exploded; add it or drop them")
    lowres = None
    if args.before_after:
        from ..lowres import load_animation

        lowres = load_animation(args.before_after)
    if args.exploded:
        out = render_exploded(args.file, args.output, lowres=lowres, spread=spread, close_ups=close_ups, size=(w, h))
    else:
        out = render_preview(args.file, args.output, frames=parse_frames(args.frames), lowres=lowres, size=(w, h))
    print(f"wrote {out}")
    return 0
