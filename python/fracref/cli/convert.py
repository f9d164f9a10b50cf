"""``fracref convert IN OUT``: between ``.lowres.npz`` and PVD/VTU series, and from a rigid-body
fracture (USD, or a folder of pieces + transforms) to a ``.lowres.npz``."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..errors import InputError
from ..lowres import load_animation, save_lowres, save_pvd


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "convert",
        help="convert a low-res animation between .lowres.npz and .pvd (+ VTU frames), or a rigid-body fracture (USD, pieces folder) to .lowres.npz",
        description="Read IN (.npz or .pvd; or a rigid-body fracture: .usd/.usda/.usdc/.usdz, or a folder of piece "
        "meshes with a transforms .npz), validate it, and write OUT (.npz or .pvd) atomically.",
    )
    p.add_argument("input", help="a .lowres.npz file, a .pvd series, a rigid-body USD file or a folder of piece meshes + transforms .npz")
    p.add_argument("output", help="a .npz file, or a .pvd (its VTU frames go in a folder of the same name)")
    rbd = p.add_argument_group("rigid-body input")
    rbd.add_argument("--tets", type=int, default=None, metavar="N", help="about N lattice tets over the pieces (default 2000 per piece, within 3000 … 40000)")
    rbd.add_argument("--rest-frame", type=float, default=None, metavar="K",
                     help="the rest pose: a USD time code (default the first), or a frame index for a folder (default 0)")
    rbd.add_argument("--surface-out", default=None, metavar="E.obj",
                     help="also write the union of the pieces at rest (OBJ/PLY), to give refine as --surface")
    p.add_argument("--force", action="store_true", help="write the VTU frames into an existing non-empty folder, replacing only files of the same name")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from ..atomic import allow_merge, protect
    from . import checks

    out = Path(args.output)
    suffix = out.suffix.lower()
    if suffix not in (".npz", ".pvd"):
        raise InputError(f"{out}: unknown output format; use .lowres.npz or .pvd")
    from ..lowres.rbd import is_rigid_input

    if is_rigid_input(args.input):
        checks.output_file("output", out, inputs=[args.input])
        if suffix == ".pvd":
            checks.output_folder("output", out.with_suffix(""), force=args.force, inputs=[args.input])
        with protect([args.input]), allow_merge(args.force):
            return _run_rigid(args, out, suffix)
    if args.tets is not None or args.rest_frame is not None or args.surface_out is not None:
        raise InputError(f"{args.input}: --tets, --rest-frame and --surface-out apply to rigid-body input (USD or a folder) only")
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


def _run_rigid(args: argparse.Namespace, out: Path, suffix: str) -> int:
    """Rigid bodies → low-res animation; everything is built before anything is written."""
    from ..atomic import check_writable
    from ..lowres.rbd import load_rigid, rigid_to_lowres, union_surface

    surface_out = Path(args.surface_out) if args.surface_out else None
    if surface_out is not None and surface_out.suffix.lower() not in (".obj", ".ply"):
        raise InputError(f"{surface_out}: unknown surface format; use .obj or .ply")
    for target in (out, surface_out):
        if target is not None:
            check_writable(target)
    bodies = load_rigid(args.input, rest_frame=args.rest_frame)
    result = rigid_to_lowres(bodies, tets=args.tets)
    union = union_surface(bodies) if surface_out is not None else None
    anim = result.anim
    written = save_pvd(anim, out) if suffix == ".pvd" else save_lowres(anim, out)
    extra = ""
    if union is not None:
        _write_surface(union, surface_out)
        extra = f"; E: {surface_out} ({len(union.faces):,} faces)"
    print(
        f"wrote {written} ({bodies.piece_count} pieces, {anim.node_count:,} nodes, {anim.tet_count:,} tets, "
        f"{anim.frame_count} frames, {len(anim.crack_tets):,} crack faces){extra}"
    )
    return 0


def _write_surface(surface, path: Path) -> None:  # noqa: ANN001
    """OBJ with every digit (so it reads back closed), or binary PLY; atomically."""
    import trimesh

    from ..atomic import atomic_file

    with atomic_file(path, suffix=path.suffix) as tmp:
        if path.suffix.lower() == ".obj":
            V, F = surface.vertices, surface.faces + 1
            text = "".join(f"v {x!r} {y!r} {z!r}\n" for x, y, z in V.tolist()) + "".join(f"f {a} {b} {c}\n" for a, b, c in F.tolist())
            Path(tmp).write_text(text)
        else:
            trimesh.Trimesh(surface.vertices, surface.faces, process=False).export(tmp, file_type="ply")
