"""``fracref simulate``: run the built-in low-res fracture simulator and write a ``.lowres.npz``."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

from .. import _core
from ..errors import InputError
from ..lowres import save_lowres, save_pvd
from ..sim import DEFAULT_MATERIAL, MATERIALS, SCENARIO_PARAMS, SCENARIOS, simulate


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "simulate",
        help="simulate an object breaking (drop, smash, tear, bend, squash) into a .lowres.npz",
        description=(
            "Mesh a closed surface with a body-centred-cubic tet lattice (or read a tet mesh), "
            "simulate it breaking with the built-in XPBD fracture solver, and write the low-res "
            "animation. Units are metres and seconds, y is up, the ground is y = 0. Each scenario "
            "has a default material: drop and smash brittle, tear jello, bend wood, squash clay."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("--mesh", required=True, metavar="PATH|builtin:NAME",
                   help="a closed surface (.obj/.ply/.stl/.off), a tet mesh (.msh/.mesh/.vtu), or "
                        "builtin:pot, builtin:branch, builtin:jello, builtin:clay, builtin:rock")
    p.add_argument("--scenario", choices=SCENARIOS, default="drop", help="what happens to the object")
    p.add_argument("-o", "--output", required=True, metavar="OUT.lowres.npz", help="the animation to write")
    p.add_argument("--material", choices=sorted(MATERIALS), default=None,
                   help="material preset (default: the scenario's, see above)")
    p.add_argument("--tets", type=int, default=3000, help="approximate number of lattice tets")
    core = _core.defaults()["sim"]
    p.add_argument("--duration", type=float, default=core["duration"], help="seconds to simulate")
    p.add_argument("--fps", type=float, default=core["fps"], help="output frames per second")
    p.add_argument("--seed", type=int, default=core["seed"], help="seed of the per-face strength variation")
    p.add_argument("--substeps", type=int, default=None, help="solver substeps per frame (default: about 1200 per second)")
    p.add_argument("--size", type=float, default=None,
                   help="simulate as if the object were this many metres across (bounding-box diagonal); "
                        "default: the mesh's own size, or 0.4 m when that is not between 0.05 and 3 m")
    p.add_argument("--strength", type=float, default=None, help="override the material's tensile strength (Pa)")
    g = p.add_argument_group("scenario parameters (SI units; each applies to its scenario only)")
    g.add_argument("--height", type=float, default=None, help="drop: height of the lowest point, m (default 1.0)")
    g.add_argument("--tilt", type=float, default=None, help="drop: rotation about z before the fall, degrees (default 20)")
    g.add_argument("--speed", type=float, default=None, help="smash: projectile speed, m/s (default 8)")
    g.add_argument("--radius", type=float, default=None, help="smash: projectile radius, m (default 0.3 × the object's size)")
    g.add_argument("--impact-time", type=float, default=None, help="smash: when the projectile arrives, s (default 0.1)")
    g.add_argument("--pull-speed", type=float, default=None, help="tear: speed of each gripped end, m/s (default 0.5)")
    g.add_argument("--push-speed", type=float, default=None, help="bend: downward speed of the free end, m/s (default 0.3)")
    g.add_argument("--grip", type=float, default=None, help="tear, bend: fraction of the length gripped at each end (default 0.2 tear, 0.15 bend)")
    g.add_argument("--grain", type=float, default=None, help="bend: how much weaker wood is along its fibres than across them (default 3)")
    g.add_argument("--squash", type=float, default=None, help="squash: fraction of the height pressed by the release time (default 0.6)")
    g.add_argument("--squash-speed", type=float, default=None, help="squash: plate speed, m/s (default: from --squash)")
    g.add_argument("--release", type=float, default=None, help="squash: when the plate lifts, s (default 0.7 × duration)")
    p.add_argument("--vtu", metavar="DIR", default=None, help="also write a PVD + VTU series into DIR, for ParaView")
    p.add_argument("--force", action="store_true", help="with --vtu: write the VTU frames into an existing non-empty folder, replacing only files of the same name")
    p.add_argument("--repair", action="store_true", help="repair the mesh first when it is open, non-manifold, inconsistently wound or self-intersecting (says what it did); give fracref refine --repair too")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(run=run)


_FLAGS = {"height", "tilt", "speed", "radius", "impact_time", "pull_speed", "push_speed", "grip", "grain", "squash", "squash_speed", "release"}


def run(args: argparse.Namespace) -> int:
    from . import checks

    out = Path(args.output)
    inputs = [args.mesh] if not args.mesh.startswith("builtin:") and Path(args.mesh).exists() else []
    checks.output_file("-o", out, suffixes=(".npz",), inputs=inputs)
    checks.integer("--tets", args.tets, low=1)
    checks.number("--duration", args.duration, low=0.0, low_open=True)
    checks.number("--fps", args.fps, low=0.0, low_open=True)
    checks.integer("--seed", args.seed, low=0, high=2**64 - 1)
    checks.integer("--substeps", args.substeps, low=1)
    checks.number("--size", args.size, low=0.0, low_open=True)
    for name in sorted(_FLAGS):
        checks.number("--" + name.replace("_", "-"), getattr(args, name))
    vtu_dir = Path(args.vtu) if args.vtu else None
    if vtu_dir is not None:
        if vtu_dir.exists() and not vtu_dir.is_dir():
            raise InputError(f"--vtu {vtu_dir}: exists and is not a folder")
        stem = out.name.removesuffix(".npz").removesuffix(".lowres")
        if vtu_dir.is_dir():
            checks.output_file("--vtu", vtu_dir / f"{stem}.pvd", inputs=inputs)
            checks.output_folder("--vtu", vtu_dir / stem, force=args.force, inputs=inputs)
        else:
            checks.output_folder("--vtu", vtu_dir, force=args.force, inputs=inputs)
    given = {k: getattr(args, k) for k in _FLAGS if getattr(args, k) is not None}
    allowed = SCENARIO_PARAMS[args.scenario]
    stray = sorted(k for k in given if k not in allowed)
    if stray:
        flag = "--" + stray[0].replace("_", "-")
        raise InputError(f"{flag} does not apply to --scenario {args.scenario} (it takes {', '.join('--' + k.replace('_', '-') for k in allowed)})")
    material_name = args.material or DEFAULT_MATERIAL[args.scenario]
    material = MATERIALS[material_name]
    if args.strength is not None:
        if not args.strength > 0:
            raise InputError(f"--strength {args.strength} must be positive")
        material = material.replace(strength=args.strength)
    console = Console(stderr=True, highlight=False)
    start = time.perf_counter()
    with Progress(
        TextColumn("[bold]simulating[/bold] {task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("frames"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=console,
        disable=args.quiet,
        transient=True,
    ) as progress:
        task = progress.add_task(f"{args.scenario} {args.mesh}", total=None)

        def report(done: int, total: int) -> None:
            progress.update(task, completed=done, total=total)

        anim = simulate(
            args.mesh,
            scenario=args.scenario,
            material=material,
            tets=args.tets,
            duration=args.duration,
            fps=args.fps,
            seed=args.seed,
            substeps=args.substeps,
            size=args.size,
            progress=report,
            repair=args.repair,
            **given,
        )
    meta = dict(anim.meta, material=material_name)
    anim = anim.replace(meta=meta)
    wall = time.perf_counter() - start
    pvd = None
    if vtu_dir is not None:  # first, so a failure leaves no .npz behind either
        vtu_dir.mkdir(exist_ok=True)
        from ..atomic import allow_merge

        with allow_merge(args.force):
            pvd = save_pvd(anim, vtu_dir / (out.name.removesuffix(".npz").removesuffix(".lowres") + ".pvd"))
    written = save_lowres(anim, out)
    table = Table(show_header=False, box=None, title=str(written), title_justify="left", title_style="bold")
    table.add_column(style="bold cyan")
    table.add_column()
    table.add_row("scenario", f"{args.scenario} ({material_name})")
    table.add_row("tets", f"{anim.tet_count:,} ({anim.node_count:,} nodes after fracture)")
    table.add_row("pieces", f"{anim.meta['pieces']:,}")
    table.add_row("separated faces", f"{anim.meta['separated_faces']:,}")
    table.add_row("simulated", f"{anim.duration:.3g} s, {anim.frame_count} frames at {args.fps:g} fps")
    table.add_row("wall time", f"{wall:.2f} s")
    if pvd is not None:
        table.add_row("ParaView", str(pvd))
    for note in anim.meta.get("surface_notes", []):
        print(note)
    Console(highlight=False).print(table)
    return 0
