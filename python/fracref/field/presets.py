"""Procedural strength presets (sampled in Rust: ``fracref_core::field::preset``).

Every preset maps a pattern q(x) ∈ [0, 1] to s = s_min + (1 − s_min) · q, so s ∈ [s_min, 1]
(low = weak = where cracks go). The same parameters and seed give the same field.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .. import _core
from ..errors import InputError

__all__ = ["PRESETS", "PARAMETERS", "preset", "uniform"]

PRESETS: dict[str, str] = {
    "uniform": "constant strength (pure area minimisation)",
    "rock": "Worley grains of size `scale`, weak along the grain boundaries",
    "clay": "smooth fBm blotches of period `scale`",
    "wood": "annual rings every `scale` around `axis` plus fibres along it (strongly anisotropic)",
    "marble": "thin turbulent weak veins every `scale` along `axis`",
    "glass": "nearly uniform (s_min 0.9) with a faint fine noise",
}
"""Preset name → what it looks like."""

DEFAULTS: dict[str, dict[str, float]] = _core.defaults()["presets"]
"""Per-preset defaults of ``scale``, ``s_min`` and ``feature_scale`` (the scale ``fracref refine``
gives it, in mean low-res crack edges ℓ), as the core defines them (``field/preset.rs``)."""
_PARAMS = _core.defaults()["preset"]

PARAMETERS: dict[str, str] = {
    "scale": "feature size in scene units (grain size, ring spacing, vein spacing)",
    "s_min": "strength of the weakest material, in (0, 1]",
    "contrast": "> 0, default 1: sharpness of the weak features (weak-band width ∝ 1/contrast)",
    "seed": "integer ≥ 0: the random pattern",
    "axis": "3 numbers: wood's trunk axis (default z), marble's vein-layer normal (default x)",
    "center": "3 numbers: a point on wood's axis; the pattern origin of the others",
    "strength": "uniform only: the constant strength in (0, 1], default 1",
}
"""Parameter name → meaning (every preset takes all but ``strength``; uniform only ``strength``)."""


def _vector(name: str, value: Sequence[float] | None) -> list[float] | None:
    if value is None:
        return None
    v = np.asarray(value, dtype=np.float64).reshape(-1)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise InputError(f"{name} = {value!r}: give 3 finite numbers")
    return v.tolist()


def _strength(name: str, value: float) -> float:
    v = float(value)
    if not (0.0 < v <= 1.0):
        raise InputError(f"{name} = {value}: a strength must be in (0, 1]; s_min > 0 keeps ψ positive")
    return v


def preset(
    name: str,
    /,
    *,
    scale: float | None = None,
    s_min: float | None = None,
    contrast: float = _PARAMS["contrast"],
    seed: int = _PARAMS["seed"],
    axis: Sequence[float] | None = None,
    center: Sequence[float] | None = None,
    strength: float | None = None,
) -> _core.Field:
    """The strength preset ``name`` (one of :data:`PRESETS`) as a field with ψ = s.

    See :data:`PARAMETERS` for the parameters and :data:`DEFAULTS` for the per-preset
    defaults. Raises :class:`~fracref.InputError` for an unknown name (listing the valid ones)
    or a parameter out of range.
    """
    if name not in PRESETS:
        raise InputError(f"unknown strength preset {name!r}; valid presets are {', '.join(PRESETS)}")
    if name == "uniform":
        if any(v is not None for v in (scale, s_min, axis, center)):
            raise InputError("the uniform preset takes only strength=")
        return uniform(1.0 if strength is None else strength)
    if strength is not None:
        raise InputError(f"strength= is for the uniform preset; {name} uses s_min= for its weakest material")
    if scale is not None and not (np.isfinite(scale) and scale > 0):
        raise InputError(f"scale = {scale}: must be a finite number of scene units greater than 0")
    if s_min is not None:
        _strength("s_min", s_min)
    if not (np.isfinite(contrast) and contrast > 0):
        raise InputError(f"contrast = {contrast}: must be a finite number greater than 0")
    if int(seed) != seed or seed < 0:
        raise InputError(f"seed = {seed}: must be an integer ≥ 0")
    return _core.Field.preset(
        name,
        scale=None if scale is None else float(scale),
        s_min=None if s_min is None else float(s_min),
        contrast=float(contrast),
        seed=int(seed),
        axis=_vector("axis", axis),
        center=_vector("center", center),
    )


def uniform(strength: float = 1.0) -> _core.Field:
    """A constant strength in (0, 1]."""
    return _core.Field.uniform(_strength("strength", strength))
