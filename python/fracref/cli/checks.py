"""Checks of every option and input of a command, run before its first stage.

Each check raises :class:`~fracref.errors.InputError` with one line that names the option (as
the user wrote it: ``--target-edge`` on the command line, ``shot.toml: [refine] target_edge``
in a settings file), the file or the element, and what to do. Commands call them in order:
options, then output paths, then the inputs once loaded, so a mistake costs no computation.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np

from ..atomic import check_folder, check_writable
from ..errors import InputError

__all__ = [
    "BYTES_PER_CRACK_VERTEX",
    "animation_ready",
    "distinct_outputs",
    "inputs_outside_merge",
    "memory_available",
    "number",
    "integer",
    "output_file",
    "output_folder",
    "surface_fits",
    "vertex_budget_cap",
]

BYTES_PER_CRACK_VERTEX = 4096
"""Peak memory of ``refine`` per crack vertex of the budget, with margin: measured 2.0 KiB on
the rock smash (81 MB at a budget of 3,000, 136 MB at 30,000, fragments and USD included)."""

BASE_BYTES = 256 * 2**20
"""Memory a run needs whatever the budget (Python, USD, NumPy, the inputs)."""

FLOAT32_LIMIT = float(np.finfo(np.float32).max) / 16
"""Positions past this overflow (or come too close to overflowing) the float32 points that
USD and the mesh files store; the margin leaves room for extrapolated fragment vertices."""

_WRITER_NAMES = re.compile(r"^(frame_\d+\.\w+|fragment_\d+\.\w+|frames\.json|fragments\.json|fracref\.mtl)$")
"""Names the folder writers (sequences, fragments, PVD frames) may create."""


def number(
    flag: str,
    value: float | None,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    high_open: bool = False,
    meaning: str = "",
) -> None:
    """``value`` (None: not given) must be finite and within ``[low, high]`` (open ends where
    asked); the message states the allowed range and, with ``meaning``, what 0 or a special
    value means."""
    if value is None:
        return
    lo = "" if low is None else (f"> {low:g}" if low_open else f"≥ {low:g}")
    hi = "" if high is None else (f"< {high:g}" if high_open else f"≤ {high:g}")
    allowed = " and ".join(x for x in (lo, hi) if x) or "finite"
    tail = f" ({meaning})" if meaning else ""
    bad = not math.isfinite(value)
    if low is not None:
        bad |= value <= low if low_open else value < low
    if high is not None:
        bad |= value >= high if high_open else value > high
    if bad:
        raise InputError(f"{flag} {value!r}: must be a finite number {allowed}{tail}")


def integer(flag: str, value: int | None, *, low: int | None = None, high: int | None = None, meaning: str = "") -> None:
    """``value`` (None: not given) must lie in ``[low, high]``."""
    if value is None:
        return
    tail = f" ({meaning})" if meaning else ""
    if low is not None and value < low:
        raise InputError(f"{flag} {value}: must be at least {low:,}{tail}")
    if high is not None and value > high:
        raise InputError(f"{flag} {value:,}: must be at most {high:,}{tail}")


def _same(a: Path, b: Path) -> bool:
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
    except OSError:
        pass
    return os.path.realpath(a) == os.path.realpath(b)


def output_file(
    flag: str, path: str | os.PathLike[str], *, suffixes: Iterable[str] = (), inputs: Iterable[str | os.PathLike[str]] = ()
) -> Path:
    """A file output: its extension is one of ``suffixes`` (if given), it is none of
    ``inputs``, and it can be written (the folder exists and is writable)."""
    target = Path(path)
    allowed = tuple(s.lower() for s in suffixes)
    if allowed and not target.name.lower().endswith(allowed):
        raise InputError(f"{flag} {target}: must end in {', '.join(allowed)}")
    for item in inputs:
        if _same(target, Path(item)):
            raise InputError(f"{flag} {target}: is an input of this run; write the output to another file")
    check_writable(target)
    return target


def output_folder(
    flag: str, path: str | os.PathLike[str], *, force: bool, inputs: Iterable[str | os.PathLike[str]] = ()
) -> Path:
    """A folder output: not an input, and absent, empty, or (``force``) any writable folder."""
    target = Path(path)
    for item in inputs:
        if _same(target, Path(item)):
            raise InputError(f"{flag} {target}: is an input of this run; write the output to another folder")
    try:
        return check_folder(target, merge=force)
    except InputError as exc:
        raise InputError(f"{flag} {exc}") from None


def distinct_outputs(files: Mapping[str, str | os.PathLike[str]], folders: Mapping[str, str | os.PathLike[str]], *, force: bool) -> None:
    """No two outputs share a path, and (without ``force``) no file output lies in a folder
    output (the folder would no longer be empty when its writer commits)."""
    items = [(flag, Path(p)) for flag, p in {**files, **folders}.items() if p]
    for i, (fa, a) in enumerate(items):
        for fb, b in items[i + 1 :]:
            if _same(a, b):
                raise InputError(f"{fa} and {fb} are both {a}; give each output its own path")
    if force:
        return
    for ff, f in files.items():
        for fd, d in folders.items():
            if f and d and os.path.dirname(os.path.realpath(f)) == os.path.realpath(d):
                raise InputError(f"{ff} {f}: is inside the output folder {fd} {d}; write it elsewhere, or add --force")


def inputs_outside_merge(folders: Mapping[str, str | os.PathLike[str]], inputs: Iterable[str | os.PathLike[str]]) -> None:
    """With ``--force`` (merging into existing folders), no input may sit in an output folder
    under a name that a folder writer creates (it would be replaced)."""
    for flag, folder in folders.items():
        if not folder:
            continue
        base = os.path.realpath(folder)
        for item in inputs:
            real = os.path.realpath(item)
            if os.path.dirname(real) == base and _WRITER_NAMES.match(os.path.basename(real)):
                raise InputError(
                    f"{flag} {folder}: the input {item} is in it under a name fracref writes there; move the input or choose another folder"
                )


def memory_available() -> int | None:
    """Bytes of memory available to new work (Linux ``MemAvailable``), None when unknown."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def vertex_budget_cap(flag: str, budget: int, available: int | None = None) -> None:
    """Refuse a crack vertex budget that would not fit in the available memory."""
    available = memory_available() if available is None else available
    if available is None:
        return
    need = BASE_BYTES + budget * BYTES_PER_CRACK_VERTEX
    if need > available:
        cap = max(0, (available - BASE_BYTES) // BYTES_PER_CRACK_VERTEX)
        raise InputError(
            f"{flag} {budget:,}: would need about {need / 2**30:.1f} GiB of memory but {available / 2**30:.1f} GiB "
            f"is available; this machine can refine at most about {cap:,} crack vertices"
        )


def animation_ready(anim, source: str, *, frames_needed: int = 2) -> None:  # noqa: ANN001
    """A loaded (valid) animation can be refined: it has tets and at least ``frames_needed``
    frames, its separation times lie within its frames, and its positions fit float32."""
    if anim.tet_count == 0:
        raise InputError(f"{source}: tets: the animation has no tets; nothing to refine")
    if anim.frame_count < frames_needed:
        raise InputError(
            f"{source}: frames: the animation has {anim.frame_count} frame(s); refine needs at least {frames_needed} "
            "(a fracture happens over time)"
        )
    last = float(anim.times[-1])
    if anim.crack_times is not None and len(anim.crack_times):
        ct = np.asarray(anim.crack_times, dtype=np.float64)
        late = np.flatnonzero(ct > last + 1e-9 * max(1.0, abs(last)))
        if len(late):
            i = int(late[0])
            raise InputError(
                f"{source}: crack_times: row {i} is {ct[i]:.6g} s, after the last frame ({last:.6g} s; "
                f"{len(late)} row(s) in all); a face must separate within the animation"
            )
    for key, arr in (("rest_positions", anim.rest_positions), ("frames", anim.frames)):
        a = np.asarray(arr)
        big = np.abs(a) > FLOAT32_LIMIT
        if big.any():
            where = np.argwhere(big)[0]
            at = f"frame {where[0]} node {where[1]}" if key == "frames" else f"node {where[0]}"
            raise InputError(
                f"{source}: {key}: {at} is at {float(a[tuple(where)]):.3g}, beyond the float32 range the outputs store; "
                "give the animation in smaller units"
            )


def surface_fits(anim, surface, *, ratio: float = 20.0) -> None:  # noqa: ANN001
    """The exterior surface is about the size of the animation's rest pose (not, say, in mm for
    an animation in m): its bounding-box diagonal is within ``ratio`` times the rest pose's."""
    lo, hi = anim.rest_positions.min(axis=0), anim.rest_positions.max(axis=0)
    slo, shi = surface.bounds()
    a = float(np.linalg.norm(hi - lo))
    s = float(np.linalg.norm(shi - slo))
    if a > 0 and s * ratio < a:
        raise InputError(
            f"{surface.name}: is {a / max(s, 1e-300):.3g}× smaller than the animation's rest pose (diagonal {s:.4g} "
            f"against {a:.4g}); give the surface in the same units and place as the simulation"
        )
    if s > ratio * a:
        raise InputError(
            f"{surface.name}: is {s / max(a, 1e-300):.3g}× larger than the animation's rest pose (diagonal {s:.4g} "
            f"against {a:.4g}); give the surface in the same units and place as the simulation"
        )
