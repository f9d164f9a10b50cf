"""Progress and summary display shared by the pipeline verbs (refine, demo)."""

from __future__ import annotations

from typing import Any

from rich.console import Console
from rich.table import Table

_console = Console(highlight=False, stderr=False)


class StageProgress:
    """A spinner per stage; each finished stage prints one line with its time and summary."""

    def __init__(self, console: Console | None = None):
        self.console = console or _console
        self._status = None
        self._started: dict[str, float] = {}

    def __enter__(self) -> StageProgress:
        return self

    def __exit__(self, *exc: object) -> None:
        if self._status is not None:
            self._status.stop()
            self._status = None

    def __call__(self, stage: str, summary: str) -> None:
        import time

        if not summary and stage not in self._started:
            self._started[stage] = time.perf_counter()
            if self._status is not None:
                self._status.stop()
            self._status = self.console.status(f"[bold]{stage}[/bold] …")
            self._status.start()
            return
        if self._status is not None:
            self._status.stop()
            self._status = None
        seconds = time.perf_counter() - self._started.get(stage, time.perf_counter())
        self.console.print(f"[green]✓[/green] {stage:<9} {seconds:7.2f} s  {summary}")


def print_report(report: dict[str, Any], console: Console | None = None) -> None:
    """The end-of-run summary table."""
    console = console or _console
    table = Table(title="fracref refine", title_justify="left", show_header=False, box=None)
    table.add_column(style="bold cyan")
    table.add_column()
    stages = ", ".join(f"{k} {v:.2f}" for k, v in report["stages"].items())
    table.add_row("time", f"{report['total_seconds']:.2f} s ({stages})")
    table.add_row("fragments", f"{report['fragments']}")
    table.add_row("output", f"{report['output_vertices']:,} vertices, {report['output_faces']:,} faces")
    table.add_row("crack", f"{report['crack_vertices']:,} vertices")
    v = report["validation"]
    ok = v["all_closed"] and v["all_manifold"] and v["crack_intersecting_pairs"] == 0
    mark = "[green]ok[/green]" if ok else "[red]FAILED[/red]"
    table.add_row(
        "validation",
        f"{mark}: closed {v['all_closed']}, manifold {v['all_manifold']}, volume error "
        f"{v['volume_relative_error']:.2e}, largest gap before fracture {v['max_gap_before_fracture']:.2e}, "
        f"crack self-intersections {v['crack_intersecting_pairs']}",
    )
    ms = report.get("mean_strength") or {}
    if ms.get("lowres") is not None and ms.get("refined") is not None:
        table.add_row("mean strength", f"low-res crack {ms['lowres']:.3f} → refined {ms['refined']:.3f} (lower = weaker material found)")
    for key, path in report.get("outputs", {}).items():
        table.add_row(key, path)
    console.print(table)
