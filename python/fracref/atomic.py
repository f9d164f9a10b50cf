"""Atomic output: build in a temporary beside the target, then rename it into place.

Rules every writer follows, so that fracref never loses a user's file:

- A failure or an interruption leaves the target as it was (absent, or the previous version)
  and no temporary behind (:func:`remove_temporaries` sweeps what an interrupted cleanup left).
- A folder writer never deletes or overwrites anything it did not create: a new folder appears
  whole; an existing *non-empty* folder is refused, unless merging is allowed (``merge=True``
  or inside :func:`allow_merge`), and then fracref's files are moved in one by one, replacing
  only files of the same name and leaving every other file alone.
- A path in :func:`protect` (an input of the run) is never replaced.
- Outputs get the permissions the umask gives a new file (``0666 & ~umask``, folders
  ``0777 & ~umask``), not the private ``0600`` of a temporary.
- Once cancellation is requested (``fracref._core.cancel_request``, which the command line's
  signal handler calls), no output is committed: the commit raises ``KeyboardInterrupt``.
"""

from __future__ import annotations

import contextlib
import contextvars
import os
import shutil
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path

from .errors import InputError

__all__ = [
    "allow_merge",
    "atomic_dir",
    "atomic_file",
    "check_folder",
    "check_writable",
    "protect",
    "remove_temporaries",
]

_MERGE: contextvars.ContextVar[bool] = contextvars.ContextVar("fracref_atomic_merge", default=False)
_PROTECTED: contextvars.ContextVar[frozenset[Path]] = contextvars.ContextVar("fracref_atomic_protected", default=frozenset())
_TEMPORARIES: set[Path] = set()
"""Temporaries being written, removed by their writer; whatever is left when an interrupt cut
a cleanup short is removed by :func:`remove_temporaries`."""

_TMP_TAG = ".fracref-"


def _umask() -> int:
    try:
        with open("/proc/self/status") as fh:  # Linux: read it without changing it
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _parent(path: Path) -> Path:
    return path.parent if str(path.parent) else Path(".")


def _key(path: Path) -> Path:
    """``path`` as the file system sees it (for comparing paths spelled differently)."""
    return Path(os.path.realpath(path))


def _probe(folder: Path, shown: Path) -> None:
    """Raise unless a file can really be created in ``folder`` (``os.access`` says yes to root
    on read-only or virtual file systems such as /proc)."""
    try:
        fd, name = tempfile.mkstemp(prefix=_TMP_TAG, suffix=".probe", dir=folder)
    except OSError as exc:
        raise InputError(f"{shown}: cannot write in the folder {folder} ({exc.strerror or exc}); choose another place") from None
    os.close(fd)
    os.unlink(name)


def _is_temporary(name: str) -> bool:
    """Whether ``name`` is one of fracref's own temporaries (not a user's file)."""
    return name.startswith(_TMP_TAG) and name.endswith((".tmp", ".probe"))


def _cancelled() -> bool:
    try:
        from . import _core
    except ImportError:  # pragma: no cover - the native module is part of the package
        return False
    return bool(_core.cancel_requested())


def _check_not_protected(target: Path, shown: object) -> None:
    key = _key(target)
    if key in _PROTECTED.get():
        raise InputError(f"{shown}: is an input of this run; write the output somewhere else")


@contextlib.contextmanager
def protect(paths: Iterable[str | os.PathLike[str]]) -> Iterator[None]:
    """Within the block, no writer replaces any of ``paths`` (the inputs of a run)."""
    added = frozenset(_key(Path(p)) for p in paths)
    token = _PROTECTED.set(_PROTECTED.get() | added)
    try:
        yield
    finally:
        _PROTECTED.reset(token)


@contextlib.contextmanager
def allow_merge(enabled: bool = True) -> Iterator[None]:
    """Within the block, folder writers merge into existing non-empty folders (``--force``)."""
    token = _MERGE.set(bool(enabled))
    try:
        yield
    finally:
        _MERGE.reset(token)


def remove_temporaries() -> list[Path]:
    """Remove every temporary a writer left behind (after an interrupt); returns them."""
    left = sorted(_TEMPORARIES)
    for tmp in left:
        if tmp.is_dir() and not tmp.is_symlink():
            shutil.rmtree(tmp, ignore_errors=True)
        else:
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()
        _TEMPORARIES.discard(tmp)
    return left


def check_writable(path: str | os.PathLike[str]) -> Path:
    """Return ``path`` as a :class:`Path` if a file can be written there: its folder exists and
    is writable, it is not a folder, and it is not an input of this run (:func:`protect`)."""
    target = Path(path)
    parent = _parent(target)
    if not parent.is_dir():
        raise InputError(f"{target}: the folder {parent} does not exist; create it first")
    if target.is_dir():
        raise InputError(f"{target}: is a folder; give a file name")
    if target.exists() and not target.is_file():
        raise InputError(f"{target}: exists and is not a regular file; give another file name")
    _check_not_protected(target, target)
    _probe(parent, target)
    return target


def check_folder(path: str | os.PathLike[str], *, merge: bool | None = None) -> Path:
    """Return ``path`` as a :class:`Path` if a folder writer may write there: absent with a
    writable parent, or an empty folder, or (``merge``, default :func:`allow_merge`'s setting) a
    writable folder. The messages say what to do."""
    target = Path(path)
    merge = _MERGE.get() if merge is None else merge
    if target.exists() or target.is_symlink():
        if not target.is_dir():
            raise InputError(f"{target}: exists and is not a folder; give a folder name")
        _check_not_protected(target, target)
        if not merge and any(not _is_temporary(name) for name in os.listdir(target)):
            raise InputError(
                f"{target}: the folder exists and is not empty; give a new or empty folder, "
                "or add --force to write fracref's files into it (only files of the same name are replaced)"
            )
        _probe(target, target)
        return target
    parent = _parent(target)
    if not parent.is_dir():
        raise InputError(f"{target}: the folder {parent} does not exist; create it first")
    _probe(parent, target)
    return target


@contextlib.contextmanager
def atomic_file(path: str | os.PathLike[str], suffix: str = "") -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it to ``path`` if the block succeeds.

    ``suffix`` is appended to the temporary name, for writers that choose a format by extension.
    """
    target = check_writable(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=f".tmp{suffix}", dir=_parent(target))
    os.close(fd)
    tmp_path = Path(tmp)
    _TEMPORARIES.add(tmp_path)
    try:
        yield tmp_path
        if _cancelled():
            raise KeyboardInterrupt("cancelled")
        _check_not_protected(target, target)
        if tmp_path.exists():
            os.chmod(tmp_path, 0o666 & ~_umask())
        os.replace(tmp_path, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()
        raise
    finally:
        _TEMPORARIES.discard(tmp_path)


def _merge_into(tmp: Path, target: Path, shown: Path) -> None:
    """Move every entry of ``tmp`` into ``target`` (refusing, before moving anything, to replace
    a folder or an input), then remove the empty ``tmp``."""
    entries = sorted(os.listdir(tmp))
    for name in entries:
        dest = target / name
        if dest.is_dir() and not dest.is_symlink():
            raise InputError(f"{shown}: {name} exists there and is a folder; fracref would write a file of that name")
        _check_not_protected(dest, dest)
    for name in entries:
        os.replace(tmp / name, target / name)
    tmp.rmdir()


@contextlib.contextmanager
def atomic_dir(path: str | os.PathLike[str], *, merge: bool | None = None) -> Iterator[Path]:
    """Yield an empty temporary folder; when the block succeeds, its files appear in ``path``.

    ``path`` absent: the temporary folder (beside it) is renamed to ``path``. ``path`` an empty
    folder, or a non-empty one with ``merge`` (default: :func:`allow_merge`'s setting): the files
    are moved in one by one, replacing only files of the same name. A non-empty ``path`` without
    ``merge`` is refused before anything is written. Nothing that fracref did not create is ever
    deleted.
    """
    target = check_folder(path, merge=merge)
    existed = target.is_dir()
    where = target if existed else _parent(target)
    tmp = Path(tempfile.mkdtemp(prefix=f"{_TMP_TAG}{target.name or 'out'}.", suffix=".tmp", dir=where))
    _TEMPORARIES.add(tmp)
    try:
        yield tmp
        if _cancelled():
            raise KeyboardInterrupt("cancelled")
        os.chmod(tmp, 0o777 & ~_umask())
        if existed or target.exists():
            # Re-check: the folder may have filled up (or appeared) while the block ran.
            check_folder(target, merge=merge)
            _merge_into(tmp, target, target)
        else:
            os.rename(tmp, target)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    finally:
        _TEMPORARIES.discard(tmp)
