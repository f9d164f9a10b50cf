"""``fracref info FILE``: a readable summary of a low-res animation."""

from __future__ import annotations

import argparse
import json
from typing import Any

import numpy as np
from rich.console import Console
from rich.table import Table

from ..errors import LowresError
from ..lowres import extract_crack, load_animation


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "info",
        help="summarise a low-res animation (.lowres.npz or .pvd)",
        description=(
            "Print nodes, tets, frames, duration and fps, pieces, crack faces, separation times, "
            "the rest bounding box and any validation problem. Exit code 2 when the file is invalid."
        ),
    )
    p.add_argument("file", help="a .lowres.npz file or a .pvd series")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    p.set_defaults(run=run)


def summarise(path: str) -> dict[str, Any]:
    """The summary of ``path`` as a JSON-ready dict (``problems`` empty when it is valid)."""
    anim = load_animation(path, validate=False)
    if anim.node_count:
        lo, hi = anim.rest_positions.min(axis=0), anim.rest_positions.max(axis=0)
    else:
        lo = hi = np.full(3, np.nan)
    duplicated = anim.node_count - len(np.unique(anim.rest_positions, axis=0))
    out: dict[str, Any] = {
        "file": str(path),
        "nodes": anim.node_count,
        "duplicated_nodes": int(duplicated),
        "tets": anim.tet_count,
        "frames": anim.frame_count,
        "duration": anim.duration,
        "fps": anim.fps,
        "rest_bbox": {"min": lo.tolist(), "max": hi.tolist()},
        "crack_data": "given" if anim.crack_tets is not None else "derived",
    }
    problems = anim.problems()
    if anim.node_count == 0:
        problems = [*problems, ("rest_positions", "the animation has no nodes")]
    if anim.tet_count == 0:
        problems = [*problems, ("tets", "the animation has no tets; there is nothing to refine")]
    out["problems"] = [{"key": k, "message": m} for k, m in problems]
    out["valid"] = not problems
    if problems:
        return out
    crack = extract_crack(anim)
    times = crack.face_times
    out.update(
        pieces=crack.piece_count,
        piece_tet_counts=crack.piece_tet_counts.tolist(),
        crack_faces=len(crack.faces),
        partial_crack_faces=int(crack.face_partial.sum()),
        junction_edges=crack.edge_count("junction"),
        tip_edges=crack.edge_count("tip"),
        crack_area=float(crack.face_areas().sum()),
        first_separation=float(times.min()) if len(times) else None,
        last_separation=float(times.max()) if len(times) else None,
    )
    return out


def _fmt_count(n: int) -> str:
    return f"{n:,}"


def run(args: argparse.Namespace) -> int:
    try:
        s = summarise(args.file)
    except LowresError as exc:  # structurally unreadable: nothing to summarise
        if args.json:
            print(json.dumps({"file": args.file, "valid": False, "problems": [{"key": k, "message": m} for k, m in exc.problems]}))
            return 2
        raise
    if args.json:
        print(json.dumps(s, indent=2))
        return 0 if s["valid"] else 2
    console = Console(highlight=False)
    table = Table(show_header=False, box=None, title=s["file"], title_justify="left", title_style="bold")
    table.add_column(style="bold cyan")
    table.add_column()
    table.add_row("nodes", f"{_fmt_count(s['nodes'])} ({_fmt_count(s['duplicated_nodes'])} duplicated by fracture)")
    table.add_row("tets", _fmt_count(s["tets"]))
    fps = f" at {s['fps']:.4g} fps" if s["fps"] else ""
    table.add_row("frames", f"{s['frames']} over {s['duration']:.4g} s{fps}")
    lo, hi = np.array(s["rest_bbox"]["min"]), np.array(s["rest_bbox"]["max"])
    size = " × ".join(f"{x:.4g}" for x in hi - lo)
    table.add_row("rest bbox", f"[{', '.join(f'{x:.4g}' for x in lo)}] … [{', '.join(f'{x:.4g}' for x in hi)}] (size {size})")
    if s["valid"]:
        counts = s["piece_tet_counts"]
        shown = ", ".join(_fmt_count(c) for c in counts[:12]) + (", …" if len(counts) > 12 else "")
        table.add_row("pieces", f"{s['pieces']} ({shown} tets)")
        source = "from the file" if s["crack_data"] == "given" else "derived from the topology"
        table.add_row(
            "crack faces",
            f"{_fmt_count(s['crack_faces'])} ({s['partial_crack_faces']} partial; {s['junction_edges']} junction "
            f"edges, {s['tip_edges']} tip edges; {source})",
        )
        if s["crack_faces"]:
            table.add_row("separation", f"{s['first_separation']:.4g} s … {s['last_separation']:.4g} s")
        else:
            table.add_row("separation", "none (the object stays whole)")
        table.add_row("validation", "[green]ok[/green]")
    else:
        table.add_row("validation", f"[red]{len(s['problems'])} problem(s)[/red]")
    console.print(table)
    for p in s["problems"]:
        console.print(f"  [red]✗[/red] {p['key']}: {p['message']}")
    return 0 if s["valid"] else 2
