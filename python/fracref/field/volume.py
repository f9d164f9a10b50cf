"""Strength from a volume: a ``.npy`` array with a JSON sidecar, or an NRRD file (a CT scan).

A volume is a 3-D array ``values[i, j, k]`` sampled at ``origin + (i, j, k) * spacing`` (``i``
along x). Raw values in ``value_range = [lo, hi]`` map linearly to strength [s_min, 1] (high =
strong; ``invert`` makes high values weak) and are clamped outside it; between samples the
strength is trilinear. Outside the volume's box: ``outside="clamp"`` (the nearest boundary
value, the default) or a constant strength.

The sidecar of ``scan.npy`` is ``scan.json``::

    {"origin": [0, 0, 0], "spacing": [0.01, 0.01, 0.01],
     "value_range": [0, 1000], "s_min": 0.1, "invert": false, "outside": "clamp"}

``origin`` and ``spacing`` (a number or three) are required; ``value_range`` defaults to the
data's min and max, ``s_min`` to 0.1. An NRRD file carries origin and spacing in its header
(``space origin`` and axis-aligned ``space directions``, or ``spacings``); a sidecar next to it
is optional and overrides.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from .. import _core
from ..atomic import atomic_file
from ..errors import InputError, not_a_file

__all__ = ["volume", "load_volume", "save_volume", "sidecar_path"]

_SIDECAR_KEYS = {"origin", "spacing", "value_range", "s_min", "invert", "outside"}


def sidecar_path(path: str | os.PathLike[str]) -> Path:
    """The JSON sidecar of a volume file: the same name with ``.json``."""
    return Path(path).with_suffix(".json")


def _vec3(where: str, name: str, value: Any) -> list[float]:
    v = np.asarray(value, dtype=np.float64).reshape(-1)
    if v.shape == (1,):
        v = np.repeat(v, 3)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise InputError(f"{where}: {name} = {value!r}; give 3 finite numbers")
    return v.tolist()


def volume(
    values: np.ndarray,
    *,
    origin: Any,
    spacing: Any,
    value_range: tuple[float, float] | None = None,
    s_min: float = 0.1,
    invert: bool = False,
    outside: str | float = "clamp",
    source: str = "volume",
) -> _core.Field:
    """A strength field from a 3-D array (see the module docs); ``source`` names it in errors."""
    a = np.asarray(values)
    if a.ndim != 3:
        raise InputError(f"{source}: a volume must be a 3-D array, got shape {a.shape}")
    if min(a.shape) < 2:
        raise InputError(f"{source}: shape {a.shape}; a volume needs at least 2 samples along each axis")
    if not np.issubdtype(a.dtype, np.number) or np.issubdtype(a.dtype, np.complexfloating):
        raise InputError(f"{source}: values of dtype {a.dtype} are not real numbers")
    a = np.ascontiguousarray(a, dtype=np.float64)
    bad = ~np.isfinite(a)
    if bad.any():
        first = tuple(int(i) for i in np.argwhere(bad)[0])
        raise InputError(f"{source}: {int(bad.sum())} NaN or infinite value(s), the first at index {first}; fill them (e.g. with the background value)")
    origin_v = _vec3(source, "origin", origin)
    spacing_v = _vec3(source, "spacing", spacing)
    if min(spacing_v) <= 0:
        raise InputError(f"{source}: spacing = {spacing}; every spacing must be greater than 0")
    if value_range is None:
        lo, hi = float(a.min()), float(a.max())
        if lo == hi:
            raise InputError(f"{source}: every value is {lo}; a constant volume has no range to map, give value_range")
    else:
        lo, hi = (float(x) for x in value_range)
        if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
            raise InputError(f"{source}: value_range = {value_range!r}; give finite lo < hi")
    if not (0.0 < float(s_min) <= 1.0):
        raise InputError(f"{source}: s_min = {s_min}; a strength must be in (0, 1] (s_min > 0 keeps ψ positive)")
    if isinstance(outside, str):
        if outside != "clamp":
            raise InputError(f"{source}: outside = {outside!r}; use \"clamp\" or a strength in (0, 1]")
        out = None
    else:
        out = float(outside)
        if not (0.0 < out <= 1.0):
            raise InputError(f"{source}: outside = {outside}; a strength must be in (0, 1]")
    return _core.Field.volume(a, origin_v, spacing_v, (lo, hi), float(s_min), invert=bool(invert), outside=out)


def _read_sidecar(path: Path, *, required: bool) -> dict[str, Any]:
    side = sidecar_path(path)
    if not side.is_file():
        if required:
            raise InputError(
                f"{path}: no sidecar {side.name} next to it; write one with the volume's placement, e.g. "
                '{"origin": [0, 0, 0], "spacing": [0.01, 0.01, 0.01], "value_range": [0, 1000], "s_min": 0.1}'
            )
        return {}
    try:
        meta = json.loads(side.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{side}: not valid JSON ({exc})") from None
    if not isinstance(meta, dict):
        raise InputError(f"{side}: must hold a JSON object with origin and spacing")
    unknown = set(meta) - _SIDECAR_KEYS
    if unknown:
        raise InputError(f"{side}: unknown key(s) {sorted(unknown)}; valid keys are {sorted(_SIDECAR_KEYS)}")
    return meta


def _nrrd(path: Path) -> tuple[np.ndarray, dict[str, Any]]:
    import nrrd

    try:
        data, header = nrrd.read(str(path))
    except Exception as exc:  # pynrrd raises several types for malformed files
        raise InputError(f"{path}: not a readable NRRD file ({exc})") from None
    meta: dict[str, Any] = {}
    if data.ndim == 3:
        if "space directions" in header and header["space directions"] is not None:
            d = np.asarray(header["space directions"], dtype=np.float64)
            if d.shape != (3, 3) or np.count_nonzero(d - np.diag(np.diag(d))):
                raise InputError(f"{path}: space directions {d.tolist()} are not axis-aligned; resample the volume to an axis-aligned grid")
            meta["spacing"] = np.diag(d).tolist()
        elif "spacings" in header:
            meta["spacing"] = [float(x) for x in header["spacings"]]
        if "space origin" in header:
            meta["origin"] = [float(x) for x in header["space origin"]]
    return data, meta


def load_volume(
    path: str | os.PathLike[str],
    *,
    value_range: tuple[float, float] | None = None,
    s_min: float | None = None,
    invert: bool | None = None,
    outside: str | float | None = None,
) -> _core.Field:
    """Read a strength volume from ``.npy`` (+ ``.json`` sidecar) or ``.nrrd``/``.nhdr``.

    Keyword options override the sidecar. Raises :class:`~fracref.InputError` for a missing
    file or sidecar, a non-3-D array, NaNs, or bad placement.
    """
    p = Path(path)
    if not p.is_file():
        raise not_a_file(p)
    suffix = p.suffix.lower()
    if suffix == ".npy":
        meta = _read_sidecar(p, required=True)
        with open(p, "rb") as fh:
            if fh.read(6) != b"\x93NUMPY":
                raise InputError(f"{p}: not a readable .npy array (no NumPy header); write it with numpy.save")
        try:
            data = np.load(p, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise InputError(f"{p}: not a readable .npy array ({exc})") from None
    elif suffix in (".nrrd", ".nhdr"):
        data, meta = _nrrd(p)
        meta.update(_read_sidecar(p, required=False))
    else:
        raise InputError(f"{p}: unknown volume format {suffix!r}; use .npy (+ .json sidecar) or .nrrd")
    if np.ndim(data) != 3:
        raise InputError(f"{p}: a volume must be a 3-D array, got shape {np.shape(data)}")
    for key in ("origin", "spacing"):
        if key not in meta:
            where = sidecar_path(p).name if suffix == ".npy" else "the header or a sidecar"
            raise InputError(f"{p}: {where} lacks {key!r}; give the volume's {key} in scene units")
    vr = value_range if value_range is not None else meta.get("value_range")
    return volume(
        data,
        origin=meta["origin"],
        spacing=meta["spacing"],
        value_range=None if vr is None else (float(vr[0]), float(vr[1])),
        s_min=float(s_min if s_min is not None else meta.get("s_min", 0.1)),
        invert=bool(invert if invert is not None else meta.get("invert", False)),
        outside=outside if outside is not None else meta.get("outside", "clamp"),
        source=str(p),
    )


def save_volume(
    path: str | os.PathLike[str],
    values: np.ndarray,
    *,
    origin: Any,
    spacing: Any,
    value_range: tuple[float, float] | None = None,
    s_min: float = 0.1,
    invert: bool = False,
    outside: str | float = "clamp",
) -> Path:
    """Write ``values`` as ``path`` (``.npy``) and its JSON sidecar, both atomically.

    The arguments are checked as :func:`volume` checks them, so what is written loads back.
    """
    p = Path(path)
    if p.suffix.lower() != ".npy":
        raise InputError(f"{p}: a volume is saved as .npy (plus a .json sidecar)")
    volume(values, origin=origin, spacing=spacing, value_range=value_range, s_min=s_min, invert=invert, outside=outside, source=str(p))
    meta: dict[str, Any] = {
        "origin": _vec3(str(p), "origin", origin),
        "spacing": _vec3(str(p), "spacing", spacing),
        "s_min": float(s_min),
        "invert": bool(invert),
        "outside": outside if isinstance(outside, str) else float(outside),
    }
    if value_range is not None:
        meta["value_range"] = [float(value_range[0]), float(value_range[1])]
    with atomic_file(sidecar_path(p), suffix=".json") as tmp_json, atomic_file(p, suffix=".npy") as tmp:
        np.save(tmp, np.asarray(values), allow_pickle=False)
        tmp_json.write_text(json.dumps(meta, indent=2))
    return p
