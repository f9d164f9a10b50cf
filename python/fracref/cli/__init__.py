"""The ``fracref`` command line. One module per verb, each with ``add_parser`` and ``run``.

Errors fracref raises on purpose (:class:`fracref.FracrefError`) print one line and exit with
code 2; nothing is half-written, since every writer is atomic. SIGINT (Ctrl-C) and SIGTERM stop
any stage within a second and exit with 130 and 143 (see :mod:`fracref.cli.interrupt`).
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence

from .. import __version__
from ..errors import FracrefError
from . import batch, convert, demo, field, info, preview, refine, simulate, tetmesh

COMMANDS = (demo, refine, batch, simulate, info, convert, tetmesh, field, preview)
"""The verb modules, in the order ``--help`` lists them."""


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser (also used to check the README against ``--help``)."""
    parser = argparse.ArgumentParser(
        prog="fracref",
        description=(
            "Physics-inspired adaptive fracture refinement: turn a coarse fracture simulation "
            "into a detailed one."
        ),
    )
    parser.add_argument("--version", action="version", version=f"fracref {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module in COMMANDS:
        module.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``fracref`` console script; returns the exit code."""
    from .interrupt import handling

    code: int | None = 0
    command = "command"
    with handling() as signals:  # first: building the parser takes a moment too
        try:
            parser = build_parser()
            args = parser.parse_args(argv)
            if args.command is None:
                parser.print_help()
                return 2
            command = args.command
            code = _run(args)
        except KeyboardInterrupt:
            signals.disarm()
            code = None
    if signals.signum is not None or code is None:
        import signal as _signal

        signum = signals.signum or _signal.SIGINT
        name = _signal.Signals(signum).name
        print(f"fracref {command}: stopped by {name}; no partial or temporary file was left", file=sys.stderr)
        return 128 + signum
    return code


def _run(args: argparse.Namespace) -> int | None:
    """Run the verb; the exit code (None when interrupted)."""
    try:
        return int(args.run(args) or 0)
    except FracrefError as exc:
        print(f"fracref {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return None
    except Exception as exc:  # a bug, not bad input: say so, keep the traceback on request
        if os.environ.get("FRACREF_DEBUG"):
            raise
        print(
            f"fracref {args.command}: internal error: {type(exc).__name__}: {exc}\n"
            "This is a bug in fracref. Run again with FRACREF_DEBUG=1 for the traceback and report it.",
            file=sys.stderr,
        )
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
