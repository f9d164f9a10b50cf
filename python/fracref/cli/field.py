"""``fracref field PRESET|FILE --slice AXIS=VALUE -o slice.png``: look at a separation field."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from rich.console import Console

from ..errors import InputError
from ..field import PRESETS, load_volume, preset, render_png, separation_field, slice_image, voxelized
from ..field.mesh import as_surface
from ..surface import SUFFIXES as SURFACE_SUFFIXES


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "field",
        help="render a slice of a strength field (or of ψ, with --lowres) as a PNG with a colour bar",
        description=(
            "SOURCE is a preset name (" + ", ".join(PRESETS) + "), a volume (.npy with a .json sidecar, "
            ".nrrd) or a closed mesh (" + ", ".join(SURFACE_SUFFIXES) + ": weak inside, a transition 5 %% of its size). With --lowres, "
            "the slice shows ψ = s·(1 + (d/w)²) for that animation's crack instead of s."
        ),
    )
    p.add_argument("source", metavar="PRESET|FILE", help="a preset name, a volume file or a mesh file")
    p.add_argument("--slice", required=True, metavar="AXIS=VALUE", help="the plane, e.g. z=0.5")
    p.add_argument("-o", "--output", required=True, help="the .png to write")
    p.add_argument("--lowres", metavar="ANIM", help="a .lowres.npz or .pvd: show ψ with its crack's stress proxy")
    p.add_argument("--width", type=float, help="with --lowres: the stress band width w (default 1.5 × the mean crack edge length)")
    p.add_argument("--voxel", type=float, help="with --lowres: the narrow band's cell size (default: from w and the strength's features, within ~32 MiB)")
    p.add_argument("--bounds", metavar="U0,U1,V0,V1", help="the slice's extent along its two other axes (default: the animation's, the volume's or the mesh's box, else -1,1,-1,1)")
    p.add_argument("--resolution", type=int, default=384, help="samples along the longer side (default 384)")
    g = p.add_argument_group("preset parameters")
    g.add_argument("--scale", type=float, help="feature size in scene units")
    g.add_argument("--s-min", type=float, help="strength of the weakest material, in (0, 1]")
    g.add_argument("--contrast", type=float, default=1.0, help="sharpness of the weak features (default 1)")
    g.add_argument("--seed", type=int, default=0, help="the random pattern (default 0)")
    g.add_argument("--axis", metavar="X,Y,Z", help="wood: trunk axis; marble: vein-layer normal")
    g.add_argument("--center", metavar="X,Y,Z", help="wood: a point on the axis; others: pattern origin")
    g.add_argument("--strength", type=float, help="uniform: the constant strength")
    p.set_defaults(run=run)


def _numbers(name: str, text: str | None, count: int) -> list[float] | None:
    if text is None:
        return None
    try:
        values = [float(x) for x in text.split(",")]
    except ValueError:
        values = []
    if len(values) != count or not np.all(np.isfinite(values)):
        raise InputError(f"--{name} {text!r}: give {count} comma-separated numbers")
    return values


def _plane(text: str) -> tuple[str, float]:
    axis, sep, value = text.partition("=")
    axis = axis.strip().lower()
    try:
        v = float(value)
    except ValueError:
        v = float("nan")
    if not sep or axis not in ("x", "y", "z") or not np.isfinite(v):
        raise InputError(f"--slice {text!r}: write the plane as x=VALUE, y=VALUE or z=VALUE")
    return axis, v


def _box_bounds(lo: np.ndarray, hi: np.ndarray, axis: str, pad: float = 0.05) -> tuple[float, float, float, float]:
    others = [k for k in range(3) if "xyz"[k] != axis]
    size = np.maximum(hi - lo, 1e-9)
    lo, hi = lo - pad * size, hi + pad * size
    return (float(lo[others[0]]), float(hi[others[0]]), float(lo[others[1]]), float(hi[others[1]]))


def run(args: argparse.Namespace) -> int:
    console = Console(stderr=True, highlight=False)
    axis, value = _plane(args.slice)
    from . import checks

    out = Path(args.output)
    if out.suffix.lower() != ".png":
        raise InputError(f"{out}: the slice is written as .png")
    inputs = [x for x in (args.source, args.lowres) if x and Path(x).exists()]
    checks.output_file("-o", out, suffixes=(".png",), inputs=inputs)
    checks.integer("--resolution", args.resolution, low=2, high=8192)
    checks.number("--width", args.width, low=0.0, low_open=True)
    checks.number("--voxel", args.voxel, low=0.0, low_open=True)
    checks.number("--contrast", args.contrast, low=0.0)
    bounds = _numbers("bounds", args.bounds, 4)
    box = None
    source = args.source
    suffix = Path(source).suffix.lower()
    if source in PRESETS:
        kwargs = dict(scale=args.scale, s_min=args.s_min, contrast=args.contrast, seed=args.seed,
                      axis=_numbers("axis", args.axis, 3), center=_numbers("center", args.center, 3),
                      strength=args.strength)
        if source == "uniform":
            kwargs = {"strength": 1.0 if args.strength is None else args.strength}
        strength = preset(source, **kwargs)
    elif suffix in (".npy", ".nrrd", ".nhdr"):
        strength = load_volume(source, **({"s_min": args.s_min} if args.s_min is not None else {}))
    elif suffix in SURFACE_SUFFIXES:
        V, F = as_surface(source)
        box = (V.min(axis=0), V.max(axis=0))
        width = 0.05 * float(np.max(box[1] - box[0]))  # the transition: 5 % of the mesh's size
        strength = voxelized((V, F), width=width, s_min=args.s_min if args.s_min is not None else 0.1)
    elif Path(source).exists():
        raise InputError(f"{source}: unknown file type; use a volume (.npy, .nrrd) or a mesh ({', '.join(SURFACE_SUFFIXES)})")
    else:
        raise InputError(f"{source!r} is neither a preset ({', '.join(PRESETS)}) nor an existing file")

    field, label, what = strength, "s", f"strength {source}"
    if args.lowres:
        from ..lowres import extract_crack, load_animation

        anim = load_animation(args.lowres)
        crack = extract_crack(anim)
        box = (anim.rest_positions.min(axis=0), anim.rest_positions.max(axis=0))
        with console.status("building the narrow band of ψ around the low-res crack…"):
            field = separation_field(strength, crack, width=args.width, voxel=args.voxel)
        label, what = "ψ", f"ψ for {source} and {Path(args.lowres).name}"
    if bounds is None:
        if box is not None:
            bounds = _box_bounds(np.asarray(box[0]), np.asarray(box[1]), axis)
        else:
            bounds = (-1.0, 1.0, -1.0, 1.0)
    with console.status("sampling the slice…"):
        image = slice_image(field, axis=axis, value=value, bounds=tuple(bounds), resolution=args.resolution)
    render_png(image, out, label=label, title=f"{what}, {axis}={value:g}")
    print(f"wrote {out} ({image.shape[1]}×{image.shape[0]} samples, {label} in [{image.min():.3g}, {image.max():.3g}])")
    return 0
