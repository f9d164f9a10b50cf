"""Many shots at once: ``fracref batch`` runs independent shots as Dask tasks (DESIGN.md §6b).

A shot is one :func:`fracref.pipeline.refine` call: a low-res animation, an optional exterior
surface, and settings made of shared defaults plus the shot's own overrides, with the same
sections and keys as ``fracref refine --dump-config``. The shots file::

    [refine]                      # shared defaults
    vertex_budget = 30000
    [[shot]]
    name = "crash_010"
    lowres = "sims/crash_010.lowres.npz"
    surface = "assets/vase.obj"   # optional, as --surface
    usd = "out/crash_010.usdc"    # any [output] key
    [shot.strength]               # optional per-shot overrides of any section
    preset = "marble"

Relative paths are relative to the shots file. Every shot runs as one Dask task
(``dask.distributed``): on a :class:`~distributed.LocalCluster` sized to the machine by default,
or on any cluster whose scheduler address is given (every worker needs fracref installed and
the same paths). A shot that fails reports its one-line error and the others go on; a shot whose
worker is lost is run again, up to ``retries`` times.

Resumable: beside each output ``P`` the shot writes ``P.fracref.json``, holding a content hash
of its inputs (the files' bytes) and its settings. A shot whose outputs all exist with stamps of
the same hash is skipped (``force=True`` runs it anyway). Outputs are written atomically by the
exporters, the stamps last, so a killed worker leaves either the previous outputs or no stamp.
"""

from __future__ import annotations

import copy
import hashlib
import json
import os
import re
import shutil
import time
import tomllib
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager, nullcontext
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from .config import Settings, apply
from .errors import FracrefError, InputError

__all__ = [
    "Shot",
    "ShotResult",
    "BatchReport",
    "load_shots",
    "shot_hash",
    "stamp_path",
    "run_shot",
    "run",
    "local_cluster",
    "STAMP_SUFFIX",
    "EVENT_TOPIC",
]

STAMP_SUFFIX = ".fracref.json"
"""The stamp beside output ``P`` is ``P`` + this suffix: the shot, its hash, its summary."""

EVENT_TOPIC = "fracref.batch"
"""The Dask event topic on which workers announce each stage of a shot as it starts."""

OUTPUT_PATHS = ("usd", "obj_seq", "ply_seq", "fragments")
"""The ``[output]`` keys that name a file or folder to write."""

_VOLUME_SUFFIXES = (".npy", ".nrrd", ".nhdr")
_SHOT_KEYS = ("name", "lowres", "surface")

Progress = Callable[[str, str, dict[str, Any]], None]
"""``progress(event, shot, info)``, called by :func:`run` with ``event``: ``cluster`` (shot "";
info: dashboard, workers, threads, scheduler, shots), ``stage`` (a worker started a stage; info:
stage, worker, pid), ``retry`` (info: attempt, error) and ``done`` (info: the shot's record)."""


@dataclass
class Shot:
    """One shot: what :func:`fracref.pipeline.refine` needs, with absolute paths."""

    name: str
    lowres: str
    surface: str | None = None
    settings: Settings = field(default_factory=Settings)

    def outputs(self) -> list[Path]:
        """The files and folders this shot writes."""
        out = self.settings.output
        return [Path(getattr(out, key)) for key in OUTPUT_PATHS if getattr(out, key)]


@dataclass
class ShotResult:
    """What became of one shot (one entry of ``batch_report.json``)."""

    name: str
    status: str
    """``done``, ``skipped`` (outputs up to date) or ``failed``."""
    seconds: float = 0.0
    """Wall time of the last attempt on its worker."""
    fragments: int | None = None
    validation: dict[str, Any] | None = None
    error: str | None = None
    """The one-line error of a failed shot."""
    attempts: int = 0
    worker: str | None = None
    outputs: list[str] = field(default_factory=list)
    hash: str | None = None


@dataclass
class BatchReport:
    """The whole batch: one :class:`ShotResult` per shot, in the shots file's order."""

    shots: list[ShotResult]
    wall_seconds: float
    scheduler: str
    workers: int
    threads_per_worker: dict[str, int] = field(default_factory=dict)
    """Native (rayon) threads of each worker, by address."""
    shots_file: str | None = None

    @property
    def ok(self) -> bool:
        """Whether every shot is done or skipped."""
        return all(s.status != "failed" for s in self.shots)

    def counts(self) -> dict[str, int]:
        """Shots per status."""
        out = {"done": 0, "skipped": 0, "failed": 0}
        for s in self.shots:
            out[s.status] += 1
        return out

    def as_dict(self) -> dict[str, Any]:
        """Plain dict, as written to ``batch_report.json``."""
        return {
            "shots_file": self.shots_file,
            "scheduler": self.scheduler,
            "workers": self.workers,
            "threads_per_worker": self.threads_per_worker,
            "wall_seconds": self.wall_seconds,
            "counts": self.counts(),
            "ok": self.ok,
            "shots": [asdict(s) for s in self.shots],
        }


# --------------------------------------------------------------------------- the shots file


def _resolve(base: Path, value: str) -> str:
    if value.startswith("builtin:"):
        return value
    p = Path(value).expanduser()
    return os.path.normpath(p if p.is_absolute() else base / p)


def load_shots(path: str | os.PathLike[str]) -> list[Shot]:
    """Read a shots file: shared defaults (any section of ``--dump-config``) and ``[[shot]]``s.

    Raises :class:`~fracref.errors.InputError` naming the file, the shot and the key at fault.
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: no such file")
    try:
        doc = tomllib.loads(p.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"{p}: not valid TOML ({exc})") from None
    base = p.resolve().parent
    sections = list(Settings().sections())
    entries = doc.pop("shot", None)
    defaults = Settings()
    for key in doc:
        if key not in sections:
            raise InputError(f"{p}: unknown top-level key {key!r}; give [[shot]] tables and defaults in {', '.join(f'[{s}]' for s in sections)}")
    apply(defaults, doc, str(p))
    if not isinstance(entries, list) or not entries:
        raise InputError(f"{p}: no shots; add a [[shot]] table with name, lowres and an output such as usd")
    output_keys = [f.name for f in fields(defaults.output)]
    shots: list[Shot] = []
    written: dict[str, str] = {}
    for i, entry in enumerate(entries):
        name = entry.get("name")
        if not isinstance(name, str) or not name.strip():
            raise InputError(f"{p}: shot {i + 1}: give it a name (name = \"...\")")
        where = f"{p}: shot {name!r}"
        if any(s.name == name for s in shots):
            raise InputError(f"{where}: two shots have this name; names must be unique")
        values: dict[str, dict[str, Any]] = {}
        for key, value in entry.items():
            if key in _SHOT_KEYS:
                if not isinstance(value, str):
                    raise InputError(f"{where}: {key} = {value!r} must be a string (a path)")
            elif key in sections:
                if not isinstance(value, dict):
                    raise InputError(f"{where}: {key} must be a table ([shot.{key}])")
                values.setdefault(key, {}).update(value)
            elif key in output_keys:
                values.setdefault("output", {})[key] = value
            else:
                raise InputError(
                    f"{where}: unknown key {key!r}; a shot takes {', '.join(_SHOT_KEYS)}, any [output] key "
                    f"({', '.join(output_keys)}) and tables {', '.join(f'[shot.{s}]' for s in sections)}"
                )
        if "lowres" not in entry:
            raise InputError(f"{where}: give its low-res animation (lowres = \"....lowres.npz\")")
        settings = apply(copy.deepcopy(defaults), values, where)
        for key in OUTPUT_PATHS:
            value = getattr(settings.output, key)
            if value:
                setattr(settings.output, key, _resolve(base, value))
        if Path(settings.strength.preset).suffix.lower() in _VOLUME_SUFFIXES:
            settings.strength.preset = _resolve(base, settings.strength.preset)
        shot = Shot(name, _resolve(base, entry["lowres"]), _resolve(base, entry["surface"]) if "surface" in entry else None, settings)
        if not shot.outputs():
            raise InputError(f"{where}: writes nothing; give at least one of {', '.join(OUTPUT_PATHS)}")
        for out in shot.outputs():
            key = os.path.normpath(out)
            if key in written:
                raise InputError(f"{where}: {out} is also written by shot {written[key]!r}; give each shot its own outputs")
            written[key] = name
        shots.append(shot)
    return shots


# --------------------------------------------------------------------------- hashing and stamps


def _input_files(shot: Shot) -> list[Path]:
    """Every file whose bytes the shot reads."""
    files = [Path(shot.lowres)]
    if shot.lowres.lower().endswith(".pvd"):
        pvd = Path(shot.lowres)
        if pvd.is_file():
            text = pvd.read_text(errors="replace")
            files += [pvd.parent / f for f in re.findall(r'file="([^"]+)"', text)]
    if shot.surface and not shot.surface.startswith("builtin:"):
        files.append(Path(shot.surface))
    preset = Path(shot.settings.strength.preset)
    suffix = preset.suffix.lower()
    if suffix in _VOLUME_SUFFIXES:
        from .field import sidecar_path

        files.append(preset)
        if sidecar_path(preset).is_file():
            files.append(sidecar_path(preset))
        if suffix == ".nhdr" and preset.is_file():
            found = re.search(r"^data ?file:\s*(.+?)\s*$", preset.read_text(errors="replace"), re.MULTILINE)
            if found:
                files.append(preset.parent / found.group(1))
    return files


def shot_hash(shot: Shot) -> str:
    """SHA-256 of the shot's settings, its surface spec, fracref's version and its input files."""
    from . import __version__

    h = hashlib.sha256()
    spec = {"fracref": __version__, "settings": shot.settings.as_dict(), "surface": shot.surface}
    h.update(json.dumps(spec, sort_keys=True).encode())
    for i, f in enumerate(_input_files(shot)):
        if not f.is_file():
            raise InputError(f"{f}: no such file (shot {shot.name!r})")
        h.update(f"\0{i}\0{f.stat().st_size}\0".encode())  # the bytes count, not where they are
        with f.open("rb") as fh:
            for chunk in iter(lambda: fh.read(1 << 20), b""):
                h.update(chunk)
    return h.hexdigest()


def stamp_path(output: str | os.PathLike[str]) -> Path:
    """The stamp beside an output file or folder."""
    p = Path(output)
    return p.with_name(p.name + STAMP_SUFFIX)


def _read_stamp(output: Path) -> dict[str, Any] | None:
    try:
        return json.loads(stamp_path(output).read_text())
    except (OSError, ValueError):
        return None


def _up_to_date(shot: Shot, digest: str) -> dict[str, Any] | None:
    """The stamp of the shot's first output when every output exists with this hash."""
    stamps = []
    for out in shot.outputs():
        stamp = _read_stamp(out)
        if not out.exists() or stamp is None or stamp.get("hash") != digest:
            return None
        stamps.append(stamp)
    return stamps[0]


def _clear(shot: Shot) -> None:
    """Before a run: drop the shot's stamps (its outputs are about to change) and the temporary
    files a killed attempt left beside its outputs (the atomic writers' ``.NAME.*.tmp*``)."""
    for out in shot.outputs():
        stamp_path(out).unlink(missing_ok=True)
        if out.parent.is_dir():
            for stale in out.parent.glob(f".{_glob_escape(out.name)}.*"):
                rest = stale.name[len(out.name) + 2 :]  # after ".NAME."
                if ".tmp" not in rest and not rest.endswith(".old"):
                    continue
                if stale.is_dir():
                    shutil.rmtree(stale, ignore_errors=True)
                else:
                    stale.unlink(missing_ok=True)


def _glob_escape(name: str) -> str:
    """``name`` with glob's special characters taken literally."""
    return re.sub(r"([*?\[])", r"[\1]", name)


def _write_stamps(shot: Shot, stamp: dict[str, Any]) -> None:
    from .atomic import atomic_file

    text = json.dumps(stamp, indent=2) + "\n"
    for out in shot.outputs():
        with atomic_file(stamp_path(out)) as tmp:
            tmp.write_text(text)


# --------------------------------------------------------------------------- one shot (on a worker)


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text if isinstance(exc, FracrefError) else f"internal error: {type(exc).__name__}: {text}"


def _current_worker() -> Any:
    """The Dask worker running this task, or None when called outside one."""
    try:
        from distributed import get_worker

        return get_worker()
    except (ImportError, ValueError):
        return None


def _announce(shot: str) -> Callable[[str, str], None] | None:
    """A pipeline progress callback that posts each stage start as a Dask event (None off a worker)."""
    worker = _current_worker()
    if worker is None:
        return None
    started: set[str] = set()

    def progress(stage: str, summary: str) -> None:
        if stage not in started:  # a stage with an empty summary reports its end with "" too
            started.add(stage)
            worker.log_event(EVENT_TOPIC, {"shot": shot, "stage": stage, "worker": worker.address, "pid": os.getpid()})

    return progress


def run_shot(shot: Shot, force: bool = False) -> dict[str, Any]:
    """Run one shot where this is called (a Dask worker, or here) and return its record.

    Never raises for a shot's own failure: the record's ``status`` is ``failed`` and ``error``
    its one-line message.
    """
    start = time.perf_counter()
    worker = _current_worker()
    record: dict[str, Any] = {"name": shot.name, "worker": worker.address if worker else None, "outputs": [str(p) for p in shot.outputs()]}
    try:
        digest = shot_hash(shot)
        record["hash"] = digest
        stamp = None if force else _up_to_date(shot, digest)
        if stamp is not None:
            record.update(status="skipped", fragments=stamp.get("fragments"), validation=stamp.get("validation"))
            return record
        _clear(shot)
        from .atomic import allow_merge
        from .pipeline import refine

        # A shot's outputs are the batch's own (a rerun of a stale shot replaces its files, and
        # nothing else in its output folders).
        with allow_merge():
            result = refine(shot.lowres, surface=shot.surface, settings=shot.settings, progress=_announce(shot.name))
        report = result.report
        validation = dict(report["validation"])
        record.update(status="done", fragments=report["fragments"], validation=validation)
        _write_stamps(shot, {"shot": shot.name, "hash": digest, "fragments": report["fragments"], "validation": validation,
                             "seconds": time.perf_counter() - start, "settings": shot.settings.as_dict()})
    except Exception as exc:  # a shot's failure is its record, never the batch's
        record.update(status="failed", error=_one_line(exc))
    finally:
        record["seconds"] = time.perf_counter() - start
    return record


def set_native_threads(count: int) -> int:
    """On a worker: the native (rayon) thread count for fracref, unless the operator set one.

    Takes effect when fracref's native code first runs in the process; returns the count in force.
    """
    value = os.environ.setdefault("RAYON_NUM_THREADS", str(max(1, int(count))))
    return int(value) if value.isdigit() else 0


# --------------------------------------------------------------------------- the cluster


def default_workers(shot_count: int, cores: int | None = None) -> int:
    """Workers of the local cluster: one per core, no more than there are shots."""
    cores = cores or os.cpu_count() or 1
    return max(1, min(cores, shot_count))


@contextmanager
def local_cluster(workers: int | None = None, *, dashboard: bool = True, shot_count: int | None = None) -> Iterator[Any]:
    """A :class:`distributed.Client` on a fresh local cluster of worker processes on 127.0.0.1.

    One task thread per worker, and ``cores // workers`` native threads each, so workers ×
    threads = the machine's cores. The scheduler does not rerun tasks of lost workers itself
    (allowed-failures 0): :func:`run` does, counting them against ``retries``.
    """
    import dask
    from distributed import Client, LocalCluster

    cores = os.cpu_count() or 1
    n = workers or default_workers(shot_count or cores, cores)
    if n < 1:
        raise InputError(f"--workers {n}: give at least 1")
    threads = max(1, cores // n)
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        cluster = LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address="127.0.0.1:8787" if dashboard else None,  # Dask moves to a free port if taken
            env={"RAYON_NUM_THREADS": str(threads)},
            silence_logs=50,
        )
    try:
        client = Client(cluster)
        try:
            yield client
        finally:
            client.close()
    finally:
        cluster.close()


def connect(address: str, *, timeout: str = "10s") -> Any:
    """A client of the cluster whose scheduler is at ``address`` (``tcp://HOST:PORT``)."""
    from distributed import Client

    if "://" not in address:
        raise InputError(f"--scheduler {address}: give local or a scheduler address such as tcp://HOST:8786")
    try:
        return Client(address, timeout=timeout)
    except (OSError, TimeoutError) as exc:
        why = " ".join(str(exc).split()) or type(exc).__name__
        raise InputError(
            f"--scheduler {address}: cannot reach the scheduler ({why}); start one with `dask scheduler` "
            f"and workers with `dask worker {address}`"
        ) from None


def plan_threads(client: Any) -> dict[str, int]:
    """Set each worker's native thread count so that, per host, workers × threads = cores.

    A worker's share of its host's cores is proportional to its task threads. Returns the count
    in force on each worker, by address (an operator's RAYON_NUM_THREADS is kept).
    """
    try:
        info = client.scheduler_info(n_workers=-1)["workers"]  # recent Dask lists only 5 by default
    except TypeError:
        info = client.scheduler_info()["workers"]
    if not info:
        return {}
    cores = client.run(os.cpu_count)
    by_host: dict[str, int] = {}
    for w in info.values():
        by_host[w["host"]] = by_host.get(w["host"], 0) + int(w.get("nthreads", 1))
    groups: dict[int, list[str]] = {}
    for addr, w in info.items():
        share = (cores.get(addr) or 1) * int(w.get("nthreads", 1)) // by_host[w["host"]]
        groups.setdefault(max(1, share), []).append(addr)
    counts: dict[str, int] = {}
    for share, addrs in groups.items():
        counts.update(client.run(set_native_threads, share, workers=addrs))
    return counts


# --------------------------------------------------------------------------- the batch


def _lost(exc: BaseException) -> bool:
    """Whether a task failed because its worker went away (not because of the shot)."""
    from distributed import KilledWorker
    from distributed.comm.core import CommClosedError

    return isinstance(exc, (KilledWorker, CommClosedError))


def run(
    shots: str | os.PathLike[str] | Sequence[Shot],
    client: Any = None,
    *,
    force: bool = False,
    retries: int = 2,
    workers: int | None = None,
    progress: Progress | None = None,
    report: str | os.PathLike[str] | None = None,
) -> BatchReport:
    """Run every shot as one Dask task and return the batch's report.

    ``shots``: a shots file (then ``batch_report.json`` is written beside it) or :class:`Shot` s.
    ``client``: a :class:`distributed.Client`; None starts a local cluster of ``workers``
    processes (default: one per core, at most one per shot) for the batch. ``force`` reruns shots
    whose outputs are up to date. A shot whose worker is lost runs again, up to ``retries`` times.
    ``report``: where to write the JSON report (default: beside a shots file; nowhere for a list).
    """
    from distributed import as_completed

    shots_file = None
    if isinstance(shots, (str, os.PathLike)):
        shots_file = Path(shots)
        shot_list = load_shots(shots_file)
        report = report or shots_file.with_name("batch_report.json")
    else:
        shot_list = list(shots)
    if retries < 0:
        raise InputError(f"--retries {retries}: give 0 or more")
    if report is not None:
        from .atomic import check_writable

        check_writable(report)
    progress = progress or (lambda event, shot, info: None)
    start = time.perf_counter()
    records = {} if force else _skip_here(shot_list)
    todo = [s for s in shot_list if s.name not in records]
    scheduler = "local" if client is None else str(client.scheduler.address)
    if client is not None:
        cluster = nullcontext(client)
    else:
        cluster = local_cluster(workers, shot_count=len(todo)) if todo else nullcontext(None)
    with cluster as c:
        threads = plan_threads(c) if c is not None else {}
        progress("cluster", "", {
            "dashboard": c.dashboard_link if client is None and c is not None and _has_dashboard(c) else None,
            "workers": len(threads),
            "threads": threads,
            "scheduler": scheduler,
            "shots": len(shot_list),
        })
        for rec in records.values():
            progress("done", rec.name, asdict(rec))
        if todo:

            def stage(event: Any) -> None:
                _, msg = event
                progress("stage", msg.get("shot", ""), msg)

            c.subscribe_topic(EVENT_TOPIC, stage)
            try:
                records.update(_run_all(c, todo, force, retries, progress, as_completed))
            finally:
                c.unsubscribe_topic(EVENT_TOPIC)
    result = BatchReport(
        shots=[records[s.name] for s in shot_list],
        wall_seconds=time.perf_counter() - start,
        scheduler=scheduler,
        workers=len(threads),
        threads_per_worker=threads,
        shots_file=str(shots_file) if shots_file else None,
    )
    if report is not None:
        from .atomic import atomic_file

        with atomic_file(report) as tmp:
            tmp.write_text(json.dumps(result.as_dict(), indent=2) + "\n")
    return result


def _skip_here(shots: list[Shot]) -> dict[str, ShotResult]:
    """The shots whose outputs this process sees up to date: they need no task. A shot whose
    files are not visible here (a farm's own paths) is left to its worker to decide."""
    out: dict[str, ShotResult] = {}
    for shot in shots:
        try:
            digest = shot_hash(shot)
        except (OSError, FracrefError):
            continue
        stamp = _up_to_date(shot, digest)
        if stamp is not None:
            out[shot.name] = ShotResult(shot.name, "skipped", fragments=stamp.get("fragments"), validation=stamp.get("validation"),
                                        outputs=[str(p) for p in shot.outputs()], hash=digest)
    return out


def _run_all(c: Any, shots: list[Shot], force: bool, retries: int, progress: Progress, as_completed: Any) -> dict[str, ShotResult]:
    token = hashlib.sha256(f"{time.time_ns()}-{os.getpid()}".encode()).hexdigest()[:8]
    by_key: dict[str, Shot] = {}
    attempts: dict[str, int] = {}

    def submit(shot: Shot) -> Any:
        attempts[shot.name] = attempts.get(shot.name, 0) + 1
        key = f"fracref-shot-{shot.name}-{token}-{attempts[shot.name]}"
        by_key[key] = shot
        return c.submit(run_shot, shot, force, key=key, pure=False)

    pending = as_completed([submit(s) for s in shots])
    records: dict[str, ShotResult] = {}
    for future in pending:
        shot = by_key[future.key]
        n = attempts[shot.name]
        if future.status == "finished":
            rec = ShotResult(attempts=n, **future.result())
        else:
            exc = future.exception() if future.status == "error" else None
            if exc is not None and _lost(exc) and n <= retries:
                progress("retry", shot.name, {"attempt": n + 1, "error": _one_line(exc)})
                pending.add(submit(shot))
                continue
            if exc is None:
                error = f"the task was {future.status} (the scheduler or client went away)"
            elif _lost(exc):
                error = f"its worker was lost {n} time(s) ({_one_line(exc)}); see the workers' logs (out of memory?)"
            elif isinstance(exc, (ImportError, AttributeError)) and "fracref" in str(exc):
                error = f"a worker cannot run fracref ({_one_line(exc)}); install fracref on every worker"
            else:
                error = _one_line(exc)
            rec = ShotResult(name=shot.name, status="failed", error=error, attempts=n, outputs=[str(p) for p in shot.outputs()])
        future.release()
        records[shot.name] = rec
        progress("done", shot.name, asdict(rec))
    return records


def _has_dashboard(client: Any) -> bool:
    try:
        import bokeh  # noqa: F401
    except ImportError:
        return False
    return bool(client.dashboard_link)
