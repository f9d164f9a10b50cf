"""``fracref convert IN OUT``: between ``.lowres.npz`` and PVD/VTU series."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import InputError
from ..lowres import load_animation, save_lowres, save_pvd


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "convert",
        help="convert a low-res animation between .lowres.npz and .pvd (+ VTU frames)",
        description="Read IN (.npz or .pvd), validate it, and write OUT (.npz or .pvd) atomically.",
    )
    p.add_argument("input", help="a .lowres.npz file or a .pvd series")
    p.add_argument("output", help="a .npz file, or a .pvd (its VTU frames go in a folder of the same name)")
    p.add_argument("--force", action="store_true", help="write the VTU frames into an existing non-empty folder, replacing only files of the same name")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from ..atomic import allow_merge, protect
    from . import checks

    out = Path(args.output)
    suffix = out.suffix.lower()
    if suffix not in (".npz", ".pvd"):
        raise InputError(f"{out}: unknown output format; use .lowres.npz or .pvd")
    inputs = [args.input]
    if Path(args.input).suffix.lower() == ".pvd":
        inputs.append(str(Path(args.input).with_suffix("")))  # its frames folder
    inputs = [x for x in inputs if Path(x).exists()]
    checks.output_file("output", out, inputs=inputs)
    if suffix == ".pvd":
        checks.output_folder("output", out.with_suffix(""), force=args.force, inputs=inputs)
    anim = load_animation(args.input)
    with protect(inputs), allow_merge(args.force):
        written = save_pvd(anim, out) if suffix == ".pvd" else save_lowres(anim, out)
    print(f"wrote {written} ({anim.node_count:,} nodes, {anim.tet_count:,} tets, {anim.frame_count} frames)")
    return 0
