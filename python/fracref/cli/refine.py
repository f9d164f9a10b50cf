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


def run(args: argparse.Namespace) -> int:
    settings = load_settings(args.config, _overrides(args))
    if args.dump_config:
        print(dump_settings(settings), end="")
        return 0
    if not args.lowres:
        raise InputError("give a low-res animation (.lowres.npz or .pvd); see fracref refine --help")
    if args.report and not Path(args.report).resolve().parent.is_dir():
        raise InputError(f"{args.report}: the folder does not exist")
    from ..pipeline import refine

    from .progress import StageProgress

    with StageProgress() as progress:
        result = refine(args.lowres, surface=args.surface, settings=settings, progress=progress, repair=args.repair)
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
