"""``fracref demo``: a procedural object, simulated, refined, exported and previewed."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from ..errors import InputError

SCENES: dict[str, dict] = {
    "pot": {"scenario": "drop", "material": "brittle", "strength": "marble", "about": "a vase dropped on the floor"},
    "rock": {"scenario": "smash", "material": "brittle", "strength": "rock", "about": "a rock hit by a projectile"},
    "branch": {"scenario": "bend", "material": "wood", "strength": "wood", "about": "a forked branch bent until it snaps"},
    "jello": {"scenario": "tear", "material": "jello", "strength": "clay", "about": "a soft block torn apart"},
    "clay": {"scenario": "squash", "material": "clay", "strength": "clay", "about": "a lump of clay squashed"},
}
"""The demo scenes: which built-in shape, scenario, material and strength preset each uses."""

DEFAULT_SCENE = "rock"


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "demo",
        help="simulate, refine, export and preview a built-in object (needs nothing else)",
        description=(
            "Build a procedural object, simulate it breaking at low resolution, refine its cracks, "
            "export USD (with materials) and the rest-pose fragments (OBJ + glTF), and render a "
            "preview (with the preview extra); OBJ/PLY frame sequences only with --obj-seq / --ply-seq. "
            + " ".join(f"{k}: {v['about']}." for k, v in SCENES.items())
        ),
    )
    p.add_argument("-o", "--output", default="fracref-demo", help="folder for everything the demo writes (default: fracref-demo)")
    p.add_argument("--scene", choices=sorted(SCENES), default=DEFAULT_SCENE, help=f"which object (default: {DEFAULT_SCENE})")
    p.add_argument("--tets", type=int, default=3000, help="low-res tets (default 3000)")
    p.add_argument("--vertex-budget", type=int, default=60_000, help="refined crack vertices at most (default 60000)")
    p.add_argument("--duration", type=float, default=2.0, help="seconds of animation (default 2)")
    p.add_argument("--fps", type=float, default=24.0, help="frames per second (default 24)")
    p.add_argument("--seed", type=int, default=0, help="seed of the simulation and the refinement (default 0)")
    p.add_argument("--no-preview", action="store_true", help="skip the PNG/MP4 previews and the exploded crack view")
    p.add_argument("--obj-seq", action="store_true", help="also write one OBJ per frame (OUTPUT/obj; large)")
    p.add_argument("--ply-seq", action="store_true", help="also write one binary PLY per frame (OUTPUT/ply)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from ..config import Settings
    from ..lowres import save_lowres
    from ..pipeline import refine
    from ..sim import simulate
    from ..surface import load_surface
    from .progress import StageProgress, print_report

    scene = SCENES[args.scene]
    out = Path(args.output)
    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: exists and is not a folder")
    if out.is_dir():
        from ..atomic import check_folder

        check_folder(out, merge=True)  # writable
    if args.tets < 100:
        raise InputError(f"--tets {args.tets}: the demo needs at least 100 tets")
    from . import checks

    checks.integer("--vertex-budget", args.vertex_budget, low=1)
    checks.vertex_budget_cap("--vertex-budget", args.vertex_budget)
    checks.number("--duration", args.duration, low=0.0, low_open=True)
    checks.number("--fps", args.fps, low=0.0, low_open=True)
    checks.integer("--seed", args.seed, low=0, high=2**32 - 1)
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    print(f"fracref demo: {scene['about']} (builtin:{args.scene}, {scene['scenario']}, {scene['material']}, {scene['strength']} strength)")

    surface = load_surface(f"builtin:{args.scene}")
    from rich.progress import Progress

    with Progress(transient=True) as bar:
        task = bar.add_task("simulate", total=1)

        def tick(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        anim = simulate(surface, scenario=scene["scenario"], material=scene["material"], tets=args.tets,
                        duration=args.duration, fps=args.fps, seed=args.seed, progress=tick)
    lowres_path = save_lowres(anim, out / f"{args.scene}.lowres.npz")
    print(f"✓ simulate  {time.perf_counter() - started:7.2f} s  {anim.tet_count:,} tets, {anim.frame_count} frames → {lowres_path}")

    settings = Settings()
    settings.strength.preset = scene["strength"]
    settings.strength.seed = args.seed
    settings.refine.seed = args.seed
    settings.refine.vertex_budget = args.vertex_budget
    settings.output.usd = str(out / f"{args.scene}.usdc")
    settings.output.fragments = str(out / "fragments")
    settings.output.obj_seq = str(out / "obj") if args.obj_seq else ""
    settings.output.ply_seq = str(out / "ply") if args.ply_seq else ""
    from ..atomic import allow_merge

    # The demo folder is fracref's own: a second run replaces its files (and nothing else).
    with allow_merge(), StageProgress() as progress:
        result = refine(anim, surface=surface, settings=settings, progress=progress)
    print_report(result.report)
    (out / "report.json").write_text(json.dumps(result.report, indent=2) + "\n")

    previews: list[Path] = []
    if not args.no_preview:
        from ..preview import INSTALL_HINT, PreviewUnavailable, render_exploded, render_preview

        try:
            previews.append(render_preview(result.outputs["usd"], out / "preview.png", lowres=anim))
            previews.append(render_preview(result.outputs["usd"], out / "preview.mp4"))
            previews.append(render_exploded(result.outputs["usd"], out / "crack.png", lowres=anim))
        except PreviewUnavailable:
            print(f"(no preview: {INSTALL_HINT})")
    print(f"\ndone in {time.perf_counter() - started:.1f} s. Everything is in {out}/:")
    for path in [lowres_path, *result.outputs.values(), out / "report.json", *previews]:
        print(f"  {path}")
    return 0
