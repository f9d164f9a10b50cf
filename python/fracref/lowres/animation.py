"""The low-resolution fracture animation (``*.lowres.npz``, DESIGN.md §2.1).

Shapes: ``N`` nodes after all duplications, ``M`` tets, ``F`` frames, ``K`` crack faces.

==================  =================  ====================================================
key                 shape / dtype      meaning
==================  =================  ====================================================
``rest_positions``  (N, 3) float64     material-space position of each node (twins share it)
``tets``            (M, 4) int         tet → node, final topology, positively oriented
``times``           (F,) float64       seconds, strictly increasing
``frames``          (F, N, 3) f32/f64  world positions of each node per frame
``crack_tets``      (K, 2) int         tet pairs that shared a face and separated (optional)
``crack_times``     (K,) float64       when each of those faces separated (optional)
``node_origin``     (N,) int           the rest node each node was duplicated from (optional)
``meta``            JSON string        units, fps, source, scenario parameters (optional)
==================  =================  ====================================================
"""

from __future__ import annotations

import functools
import json
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import _core
from ..atomic import atomic_file
from ..errors import InputError, LowresError, not_a_file

__all__ = ["LowresAnimation", "load_lowres", "save_lowres", "REQUIRED_KEYS", "OPTIONAL_KEYS"]

REQUIRED_KEYS = ("rest_positions", "tets", "times", "frames")
OPTIONAL_KEYS = ("crack_tets", "crack_times", "node_origin", "meta")


@dataclass(frozen=True, eq=False)
class LowresAnimation:
    """A low-res fracture animation. Arrays are read-only views; build a new one to change it.

    Construct with :meth:`from_arrays` (checks dtypes and shapes) or :func:`load_lowres`.
    """

    rest_positions: np.ndarray
    """(N, 3) float64 material-space node positions."""
    tets: np.ndarray
    """(M, 4) int64 tet → node, final topology."""
    times: np.ndarray
    """(F,) float64 seconds."""
    frames: np.ndarray
    """(F, N, 3) float32 or float64 world positions."""
    crack_tets: np.ndarray | None = None
    """(K, 2) int64 separated tet pairs, or None to derive them."""
    crack_times: np.ndarray | None = None
    """(K,) float64 separation times, present exactly when ``crack_tets`` is."""
    node_origin: np.ndarray | None = None
    """(N,) int64 origin of each duplicated node, or None (twins share rest positions)."""
    meta: dict[str, Any] = field(default_factory=dict)
    """Free-form metadata: ``fps``, ``units``, ``source``, scenario parameters."""

    # ----------------------------------------------------------------- construction
    @classmethod
    def from_arrays(
        cls,
        rest_positions: Any,
        tets: Any,
        times: Any,
        frames: Any,
        *,
        crack_tets: Any = None,
        crack_times: Any = None,
        node_origin: Any = None,
        meta: dict[str, Any] | None = None,
    ) -> LowresAnimation:
        """Check dtypes, shapes and finiteness, and build the animation.

        Raises :class:`LowresError` naming the key and the element. Geometric and topological
        checks are :meth:`validate`'s.
        """
        problems: list[tuple[str, str]] = []
        arrays = {
            "rest_positions": rest_positions,
            "tets": tets,
            "times": times,
            "frames": frames,
            "crack_tets": crack_tets,
            "crack_times": crack_times,
            "node_origin": node_origin,
        }
        out: dict[str, np.ndarray | None] = {}
        for key, value in arrays.items():
            if value is None:
                if key in REQUIRED_KEYS:
                    problems.append((key, "is missing"))
                out[key] = None
                continue
            arr, problem = _coerce(key, np.asarray(value))
            if problem:
                problems.append((key, problem))
            out[key] = arr
        if problems:
            raise LowresError(problems)
        n = out["rest_positions"].shape[0]  # type: ignore[union-attr]
        f = out["times"].shape[0]  # type: ignore[union-attr]
        fr = out["frames"]
        assert fr is not None
        if fr.shape[:2] != (f, n):
            problems.append(
                (
                    "frames",
                    f"has shape {fr.shape}, expected ({f}, {n}, 3): one row per time and one "
                    "position per node",
                )
            )
        for key, rows in (("node_origin", n), ("crack_times", None)):
            arr = out[key]
            if arr is not None and rows is not None and arr.shape[0] != rows:
                problems.append((key, f"has {arr.shape[0]} rows, expected {rows} (one per node)"))
        ct, cm = out["crack_tets"], out["crack_times"]
        if ct is not None and cm is not None and ct.shape[0] != cm.shape[0]:
            problems.append(
                ("crack_times", f"has {cm.shape[0]} rows but crack_tets has {ct.shape[0]}")
            )
        if (ct is None) != (cm is None):
            have, miss = ("crack_tets", "crack_times") if ct is not None else ("crack_times", "crack_tets")
            problems.append((have, f"is given without {miss}; give both or neither"))
        if problems:
            raise LowresError(problems)
        for arr in out.values():
            if arr is not None:
                arr.setflags(write=False)
        return cls(**out, meta=dict(meta or {}))  # type: ignore[arg-type]

    # ----------------------------------------------------------------- properties
    @property
    def node_count(self) -> int:
        """Number of nodes ``N``."""
        return int(self.rest_positions.shape[0])

    @property
    def tet_count(self) -> int:
        """Number of tets ``M``."""
        return int(self.tets.shape[0])

    @property
    def frame_count(self) -> int:
        """Number of frames ``F``."""
        return int(self.times.shape[0])

    @property
    def duration(self) -> float:
        """Seconds from the first frame to the last."""
        return float(self.times[-1] - self.times[0]) if self.frame_count else 0.0

    @property
    def fps(self) -> float | None:
        """Frames per second: ``meta['fps']`` when given, else from the median frame spacing."""
        if "fps" in self.meta:
            return float(self.meta["fps"])
        if self.frame_count < 2:
            return None
        step = float(np.median(np.diff(self.times)))
        return 1.0 / step if step > 0 else None  # None for times that do not increase

    def replace(self, **changes: Any) -> LowresAnimation:
        """A copy with some fields changed, checked like :meth:`from_arrays`."""
        fields = {k: getattr(self, k) for k in REQUIRED_KEYS + OPTIONAL_KEYS}
        fields.update(changes)
        required = [fields.pop(k) for k in REQUIRED_KEYS]
        return LowresAnimation.from_arrays(*required, **fields)

    # ----------------------------------------------------------------- validation
    @functools.cached_property
    def core(self) -> _core.Animation:
        """The animation converted once into the native core (what ``fracref._core`` takes)."""
        return _core.Animation(
            self.rest_positions,
            self.tets,
            self.times,
            np.ascontiguousarray(self.frames, dtype=np.float64),
            self.crack_tets,
            self.crack_times,
            self.node_origin,
        )

    def problems(self) -> list[tuple[str, str]]:
        """Every geometric and topological problem as ``(key, message)``; empty when valid."""
        return [(k, m) for k, m in self.core.validate()]

    def validate(self) -> LowresAnimation:
        """Raise :class:`LowresError` listing every problem; return ``self`` when valid."""
        problems = self.problems()
        if problems:
            raise LowresError(problems)
        return self


_FLOAT_KEYS = {"rest_positions": 2, "times": 1, "frames": 3, "crack_times": 1}
_INT_KEYS = {"tets": (2, 4), "crack_tets": (2, 2), "node_origin": (1, None)}


def _coerce(key: str, arr: np.ndarray) -> tuple[np.ndarray, str | None]:
    """Check dtype, rank, columns and finiteness of one array; return it in canonical dtype."""
    if key in _FLOAT_KEYS:
        ndim = _FLOAT_KEYS[key]
        if arr.dtype.kind not in "fiu" or arr.dtype == np.bool_:
            return arr, f"has dtype {arr.dtype}, expected floating point"
        if arr.ndim != ndim or (ndim >= 2 and arr.shape[-1] != 3):
            want = {1: "(n,)", 2: "(n, 3)", 3: "(f, n, 3)"}[ndim]
            return arr, f"has shape {arr.shape}, expected {want}"
        if key == "frames" and arr.dtype in (np.float32, np.float64):
            out = np.ascontiguousarray(arr)
        else:
            out = np.ascontiguousarray(arr, dtype=np.float64)
        bad = ~np.isfinite(out)
        if bad.any():
            first = tuple(int(i) for i in np.argwhere(bad)[0])
            idx = first[0] if len(first) == 1 else first
            return out, f"has {int(bad.sum())} non-finite value(s), first at index {idx}"
        return out, None
    ndim, cols = _INT_KEYS[key]
    if arr.dtype.kind not in "iu":
        return arr, f"has dtype {arr.dtype}, expected integers"
    if arr.ndim != ndim or (cols is not None and arr.shape[1] != cols):
        want = "(n,)" if ndim == 1 else f"(n, {cols})"
        return arr, f"has shape {arr.shape}, expected {want}"
    out = np.ascontiguousarray(arr, dtype=np.int64)
    if out.size and out.min() < 0:
        row = int(np.argwhere(out < 0)[0][0])
        return out, f"row {row} has a negative index"
    return out, None


def _missing_file(path: Path) -> InputError:
    return not_a_file(path)


def load_lowres(path: str | os.PathLike[str], *, validate: bool = True) -> LowresAnimation:
    """Read a ``.lowres.npz`` file.

    With ``validate`` (the default) every geometric and topological check runs too. Raises
    :class:`LowresError` (a ``ValueError``) naming the file, the key and the element.
    """
    path = Path(path)
    if not path.is_file():
        raise _missing_file(path)
    with open(path, "rb") as fh:
        magic = fh.read(4)
    if magic not in (b"PK\x03\x04", b"PK\x05\x06"):  # every .npz is a zip archive
        raise InputError(f"{path}: not a readable .npz file (it is not a zip archive); write it with numpy.savez")
    try:
        with np.load(path, allow_pickle=False) as data:
            contents = {k: data[k] for k in data.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise InputError(f"{path}: not a readable .npz file ({exc}); write it with numpy.savez") from None
    missing = [k for k in REQUIRED_KEYS if k not in contents]
    if missing:
        raise LowresError([(k, "is missing") for k in missing], source=str(path))
    meta: dict[str, Any] = {}
    if "meta" in contents:
        try:
            meta = json.loads(str(contents["meta"]))
        except json.JSONDecodeError as exc:
            raise LowresError([("meta", f"is not valid JSON ({exc})")], source=str(path)) from None
        if not isinstance(meta, dict):
            raise LowresError([("meta", "must be a JSON object")], source=str(path))
    try:
        anim = LowresAnimation.from_arrays(
            contents["rest_positions"],
            contents["tets"],
            contents["times"],
            contents["frames"],
            crack_tets=contents.get("crack_tets"),
            crack_times=contents.get("crack_times"),
            node_origin=contents.get("node_origin"),
            meta=meta,
        )
        if validate:
            anim.validate()
    except LowresError as exc:
        raise exc.with_source(str(path)) from None
    return anim


def save_lowres(anim: LowresAnimation, path: str | os.PathLike[str]) -> Path:
    """Validate ``anim`` and write it to ``path`` atomically (nothing is written on failure)."""
    anim.validate()
    arrays: dict[str, np.ndarray] = {
        "rest_positions": anim.rest_positions,
        "tets": anim.tets,
        "times": anim.times,
        "frames": anim.frames,
    }
    for key in ("crack_tets", "crack_times", "node_origin"):
        value = getattr(anim, key)
        if value is not None:
            arrays[key] = value
    arrays["meta"] = np.array(json.dumps(anim.meta, sort_keys=True))
    with atomic_file(path) as tmp:
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)
    return Path(path)

