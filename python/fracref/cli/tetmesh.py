"""``fracref tetmesh SURFACE -o OUT.vtu``: the simulator's lattice tet mesh, for inspection."""

from __future__ import annotations

import argparse
from pathlib import Path

import meshio
import numpy as np

from ..atomic import atomic_file
from ..sim import tetmesh
from ..sim.solver import interior_faces
from ..surface import load_surface


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "tetmesh",
        help="mesh a closed surface with the simulator's BCC tet lattice and write it as .vtu",
        description=(
            "Clip a body-centred-cubic tet lattice to a closed surface (every tet that overlaps "
            "the solid is kept, so the tets enclose the surface) and write it as a VTU file with "
            "the cell data inside_fraction, for ParaView."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("surface", help="a closed surface (.obj/.ply/.stl/.off) or builtin:NAME")
    p.add_argument("-o", "--output", required=True, metavar="OUT.vtu", help="the tet mesh to write")
    size = p.add_mutually_exclusive_group()
    size.add_argument("--tets", type=int, default=None, help="approximate number of tets (default 3000)")
    size.add_argument("--cell", type=float, default=None, help="lattice cube edge length, in surface units")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from . import checks

    inputs = [args.surface] if not args.surface.startswith("builtin:") and Path(args.surface).exists() else []
    checks.output_file("-o", args.output, suffixes=(".vtu",), inputs=inputs)
    checks.integer("--tets", args.tets, low=1)
    checks.number("--cell", args.cell, low=0.0, low_open=True)
    surface = load_surface(args.surface)
    tets = args.tets if args.tets is not None or args.cell is not None else 3000
    V, T, frac = tetmesh(surface, tets=tets, cell=args.cell)
    mesh = meshio.Mesh(V, [("tetra", np.asarray(T))], cell_data={"inside_fraction": [np.asarray(frac)]})
    with atomic_file(args.output, suffix=".vtu") as tmp:
        meshio.write(tmp, mesh, file_format="vtu", binary=True)
    faces, _ = interior_faces(T, len(V))
    print(
        f"wrote {args.output} ({len(T):,} tets, {len(V):,} nodes, {len(faces):,} interior faces; "
        f"{int((np.asarray(frac) < 1).sum()):,} tets cross the surface)"
    )
    return 0
