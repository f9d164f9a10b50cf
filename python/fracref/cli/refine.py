"""``fracref refine LOWRES --surface MESH --strength PRESET|FILE -o OUT.usd``: stages ①–⑦."""

from __future__ import annotations

import argparse
import json
from dataclasses import fields
from pathlib import Path

from ..config import FLAGS, Settings, dump_settings, key_help, load_settings
from ..errors import InputError

_SHORT = {v: k for k, v in FLAGS.items()}


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "refine",
        help="refine a low-res fracture animation into detailed fragments and export them",
        description=(
            "Run the whole pipeline on a low-res animation: extract its crack, build the separation "
            "field from a strength preset or volume, refine the crack, cut the exterior surface into "
            "fragments, bind them to the low-res motion and export. Settings come from defaults, then "
            "--config FILE, then the flags below."
        ),
    )
    p.add_argument("lowres", nargs="?", help="a .lowres.npz or .pvd low-res animation")
    p.add_argument("--surface", help="the exterior (render) mesh E: OBJ/PLY/STL/OFF or builtin:NAME (default: the low-res tet boundary)")
    p.add_argument("-o", "--output", dest="output_usd", metavar="OUT.usd", help="USD file to write (.usd, .usda, .usdc)")
    p.add_argument("--config", metavar="shot.toml", help="a TOML file of settings (see --dump-config)")
    p.add_argument("--dump-config", action="store_true", help="print the default settings as TOML and exit")
    p.add_argument("--report", metavar="FILE.json", help="write the summary (times, counts, validation) as JSON")
    p.add_argument("--force", action="store_true", help="write into existing non-empty output folders, replacing only files of the names fracref writes (nothing else is touched)")
    p.add_argument("--repair", action="store_true", help="repair --surface first when it is open, non-manifold, inconsistently wound or self-intersecting (says what it did)")
    settings = Settings()
    for section, obj in settings.sections().items():
        group = p.add_argument_group(f"[{section}] settings")
        for f in fields(obj):
            if (section, f.name) == ("output", "usd"):
                continue  # that is -o
            long = f"--{section}-{f.name.replace('_', '-')}"
            names = [long] + ([_SHORT[(section, f.name)]] if (section, f.name) in _SHORT else [])
            default = getattr(obj, f.name)
            group.add_argument(
                *names,
                dest=f"set__{section}__{f.name}",
                type=type(default),
                default=None,
                metavar=type(default).__name__.upper(),
                help=f"{key_help(section, f.name)} (default: {default!r})",
            )
    p.set_defaults(run=run)


def _overrides(args: argparse.Namespace) -> dict[str, dict]:
    out: dict[str, dict] = {}
    for key, value in vars(args).items():
        if key.startswith("set__") and value is not None:
            _, section, name = key.split("__")
            out.setdefault(section, {})[name] = value
    if args.output_usd:
        out.setdefault("output", {})["usd"] = args.output_usd
    return out


def _flag(section: str, key: str, args: argparse.Namespace, overrides: dict[str, dict]) -> str:
    """The option as the user wrote it: its command-line flag, or its key in the settings file."""
    if (section, key) == ("output", "usd") and args.output_usd:
        return "-o"
    if key in overrides.get(section, {}):
        return _SHORT.get((section, key)) or f"--{section}-{key.replace('_', '-')}"
    where = f"{args.config}: " if args.config else ""
    return f"{where}[{section}] {key} ="


def check_settings(settings: Settings, flag) -> None:  # noqa: ANN001 - flag(section, key) -> str
    """Every setting in range (see each key's documentation), before anything is computed."""
    from ..field import PRESETS
    from . import checks

    s, f, r, o = settings.strength, settings.field, settings.refine, settings.output
    preset = s.preset
    if preset not in PRESETS:
        if Path(preset).suffix.lower() not in (".npy", ".nrrd", ".nhdr"):
            raise InputError(
                f"{flag('strength', 'preset')} {preset!r}: unknown strength preset {preset!r}; valid presets are "
                f"{', '.join(PRESETS)}, or give a volume file (.npy, .nrrd, .nhdr)"
            )
        if not Path(preset).is_file():
            from ..errors import not_a_file

            raise InputError(f"{flag('strength', 'preset')} {not_a_file(preset)}")
    checks.number(flag("strength", "scale"), s.scale, low=0.0, meaning="0 = automatic")
    checks.number(flag("strength", "contrast"), s.contrast, low=0.0, high=1.0)
    checks.number(flag("strength", "s_min"), s.s_min, low=0.0, high=1.0, meaning="0 = the preset's own")
    checks.integer(flag("strength", "seed"), s.seed, low=0, high=2**32 - 1)
    checks.number(flag("field", "band_width"), f.band_width, low=0.0, meaning="0 = automatic")
    checks.number(flag("refine", "target_edge"), r.target_edge, low=0.0, meaning="0 = from the vertex budget")
    checks.integer(flag("refine", "vertex_budget"), r.vertex_budget, low=1)
    checks.vertex_budget_cap(flag("refine", "vertex_budget"), r.vertex_budget)
    checks.integer(flag("refine", "iterations"), r.iterations, low=0, high=64, meaning="0 = automatic")
    checks.integer(flag("refine", "candidates"), r.candidates, low=0, high=1000)
    checks.integer(flag("refine", "travel_sweeps"), r.travel_sweeps, low=0, high=64, meaning="0 = no travel")
    checks.integer(flag("refine", "seed"), r.seed, low=0, high=2**64 - 1)
    if o.up_axis.upper() not in ("", "Y", "Z"):
        raise InputError(f"{flag('output', 'up_axis')} {o.up_axis!r}: must be Y or Z (empty: the animation's)")
    checks.number(flag("output", "meters_per_unit"), o.meters_per_unit, low=0.0, meaning="0 = the animation's")


def _check_outputs(settings: Settings, args: argparse.Namespace, flag, inputs: list[str]) -> None:  # noqa: ANN001
    from ..export import USD_EXTENSIONS
    from . import checks

    o = settings.output
    if not (o.usd or o.obj_seq or o.ply_seq or o.fragments or args.report):
        raise InputError(
            "nothing to write: give -o OUT.usd and/or --obj-seq DIR, --ply-seq DIR, --fragments DIR, --report FILE.json"
        )
    files = {flag("output", "usd"): o.usd, "--report": args.report or ""}
    folders = {flag("output", k): getattr(o, k) for k in ("obj_seq", "ply_seq", "fragments")}
    checks.distinct_outputs(files, folders, force=args.force)
    if o.usd:
        checks.output_file(flag("output", "usd"), o.usd, suffixes=USD_EXTENSIONS, inputs=inputs)
    if args.report:
        checks.output_file("--report", args.report, inputs=inputs)
    for name, folder in folders.items():
        if folder:
            checks.output_folder(name, folder, force=args.force, inputs=inputs)
    if args.force:
        checks.inputs_outside_merge(folders, inputs)


def _inputs(args: argparse.Namespace, settings: Settings) -> list[str]:
    """The files this run reads (none of them may be written)."""
    items = [args.lowres, args.config, settings.strength.preset]
    if args.surface and not args.surface.startswith("builtin:"):
        items.append(args.surface)
    if Path(settings.strength.preset).suffix.lower() == ".npy":
        from ..field.volume import sidecar_path

        items.append(str(sidecar_path(Path(settings.strength.preset))))
    if args.lowres and Path(args.lowres).suffix.lower() == ".pvd":
        items.append(str(Path(args.lowres).with_suffix("")))  # its frames folder
    return [str(x) for x in items if x and Path(x).exists()]


def run(args: argparse.Namespace) -> int:
    overrides = _overrides(args)
    settings = load_settings(args.config, overrides)
    if args.dump_config:
        print(dump_settings(settings), end="")
        return 0
    if not args.lowres:
        raise InputError("give a low-res animation (.lowres.npz or .pvd); see fracref refine --help")

    def flag(section: str, key: str) -> str:
        return _flag(section, key, args, overrides)

    # Everything is checked before the first stage: options, output paths, then the inputs.
    check_settings(settings, flag)
    inputs = _inputs(args, settings)
    _check_outputs(settings, args, flag, inputs)
    from ..atomic import allow_merge, protect
    from ..export.usd import stage_settings
    from ..lowres import load_animation
    from ..pipeline import CAGE_INSET, cage_surface, refine
    from ..surface import load_surface
    from . import checks

    if settings.output.usd:
        from ..export.usd import _pxr
        from .interrupt import deferred

        with deferred():  # now, whole: an interrupted USD import prints tracebacks and half-loads
            _pxr()
    anim = load_animation(args.lowres)
    checks.animation_ready(anim, args.lowres)
    if settings.output.usd:
        stage_settings(anim, settings.output.up_axis or None, settings.output.meters_per_unit or None)
    if args.surface:
        surface = load_surface(args.surface, repair=args.repair, self_intersections=True)
        checks.surface_fits(anim, surface)
    else:
        surface = cage_surface(anim, inset=CAGE_INSET).validate()
    surface.validate(self_intersections=True)

    from .progress import StageProgress

    with protect(inputs), allow_merge(args.force), StageProgress() as progress:
        result = refine(anim, surface=surface, settings=settings, progress=progress, repair=args.repair)
        from .progress import print_report

        for note in result.surface.notes:
            print(note)
        print_report(result.report)
        if args.report:
            from ..atomic import atomic_file

            with atomic_file(args.report) as tmp:
                tmp.write_text(json.dumps(result.report, indent=2) + "\n")
            print(f"report: {args.report}")
    return 0
