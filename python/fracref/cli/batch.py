"""``fracref batch shots.toml``: many shots at once, one Dask task each (:mod:`fracref.batch`)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from ..errors import InputError

_MARK = {"done": "[green]✓[/green]", "skipped": "[cyan]=[/cyan]", "failed": "[red]✗[/red]"}


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "batch",
        help="refine many shots at once on Dask, on this machine or a render farm",
        description=(
            "Run every [[shot]] of a shots file (shared defaults at the top, with the sections and keys of "
            "fracref refine --dump-config; per-shot lowres, surface, [output] keys and [shot.SECTION] "
            "overrides) as one Dask task each. Shots whose outputs exist with the same inputs and settings "
            "are skipped. Writes batch_report.json beside the shots file. Exit code 0 when every shot is "
            "done or skipped, 1 when any failed, 2 for a bad shots file."
        ),
    )
    p.add_argument("shots", help="the shots file (.toml)")
    p.add_argument("--scheduler", default="local", metavar="local|tcp://HOST:PORT",
                   help="local (default) starts a cluster on this machine; an address sends the shots to a running "
                        "`dask scheduler` (every worker needs fracref installed and the same paths)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="worker processes of the local cluster (default: one per core, at most one per shot)")
    p.add_argument("--retries", type=int, default=2, metavar="K", help="runs again a shot whose worker was lost, up to K times (default 2)")
    p.add_argument("--force", action="store_true", help="run every shot, even those whose outputs are up to date")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(run=run)


class _Display:
    """A progress bar over shots (with the stage each running shot is in) and a line per shot."""

    def __init__(self, console: Console, quiet: bool):
        self.console = console
        self.bar = Progress(
            TextColumn("[bold]shots[/bold]"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
            TextColumn("{task.description}"), console=console, transient=True, disable=quiet,
        )
        self.task = self.bar.add_task("starting the cluster …", total=None)
        self.running: dict[str, str] = {}
        self.finished: set[str] = set()

    def __enter__(self) -> _Display:
        self.bar.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.bar.stop()

    def _describe(self) -> None:
        self.bar.update(self.task, description="  ".join(f"{k}: {v}" for k, v in self.running.items()))

    def __call__(self, event: str, shot: str, info: dict[str, Any]) -> None:
        if event == "cluster":
            if info["workers"]:
                threads = ", ".join(sorted({str(t) for t in info["threads"].values()}))
                self.console.print(f"fracref batch: {info['scheduler']} cluster, {info['workers']} workers × {threads} native threads")
            else:
                self.console.print("fracref batch: every shot is up to date; no cluster needed")
            if info.get("dashboard"):
                self.console.print(f"dashboard: {info['dashboard']}")
            self.bar.update(self.task, description="", total=info["shots"])
        elif event == "stage" and shot not in self.finished:  # an event can arrive after its shot's end
            self.running[shot] = info.get("stage", "")
            self._describe()
        elif event == "retry":
            self.console.print(f"[yellow]↻[/yellow] {shot}: worker lost ({info['error']}); attempt {info['attempt']}")
        elif event == "done":
            self.running.pop(shot, None)
            self.finished.add(shot)
            status = info["status"]
            detail = {
                "done": f"{info['seconds']:.2f} s, {info.get('fragments')} fragments",
                "skipped": "outputs up to date",
                "failed": info.get("error") or "",
            }[status]
            self.console.print(f"{_MARK[status]} {shot}  {status}  {detail}")
            self.bar.advance(self.task)
            self._describe()


def _validation(v: dict[str, Any] | None) -> str:
    if not v:
        return ""
    ok = v.get("all_closed") and v.get("all_manifold") and v.get("crack_intersecting_pairs", 0) == 0
    return "[green]ok[/green]" if ok else f"[red]FAILED[/red] ({'; '.join(v.get('problems') or [])})"


def summary_table(report: Any) -> Table:
    """One row per shot: status, seconds, fragments, validation, error."""
    c = report.counts()
    table = Table(title=f"fracref batch: {c['done']} done, {c['skipped']} skipped, {c['failed']} failed in "
                        f"{report.wall_seconds:.1f} s", title_justify="left")
    for name in ("shot", "status", "seconds", "fragments", "validation", "error"):
        table.add_column(name, justify="right" if name in ("seconds", "fragments") else "left")
    for s in report.shots:
        table.add_row(
            s.name, f"{_MARK[s.status]} {s.status}", f"{s.seconds:.2f}" if s.status == "done" else "",
            "" if s.fragments is None else str(s.fragments), _validation(s.validation), s.error or "",
        )
    return table


def run(args: argparse.Namespace) -> int:
    from .. import batch

    shots_file = Path(args.shots)
    if args.workers is not None and args.scheduler != "local":
        raise InputError("--workers sizes the local cluster; a running cluster has the workers it was started with")
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers {args.workers}: give at least 1")
    batch.load_shots(shots_file)  # a bad shots file fails here, before any cluster starts
    console = Console(highlight=False)
    client = None if args.scheduler == "local" else batch.connect(args.scheduler)
    try:
        with _Display(console, args.quiet) as display:
            report = batch.run(shots_file, client, force=args.force, retries=args.retries, workers=args.workers, progress=display)
    finally:
        if client is not None:
            client.close()
    console.print(summary_table(report))
    console.print(f"report: {shots_file.with_name('batch_report.json')}")
    return 0 if report.ok else 1
