"""ψ = s · (1 + (d/w)²): a strength field with the stress proxy of the low-res crack.

d is the exact distance to the crack triangles; w defaults to 1.5 × the mean crack edge length
(:func:`default_width`). ψ is precomputed on a sparse narrow band around the crack (blocks of
8³ cells allocated on demand, so memory follows the crack's area), trilinear with the exact
gradient of the interpolant; points outside the band are evaluated directly. Blocks are filled
lazily, the first time a sample lands in them (the values are the same as an eager fill), and the
default voxel follows the refinement's resolution (see ``separation_field``).
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from .. import _core
from ..errors import InputError
from ..surface import Surface
from .mesh import as_surface

__all__ = ["separation_field", "combine", "default_width", "mean_edge_length", "crack_arrays"]


def crack_arrays(crack: Any) -> tuple[np.ndarray, np.ndarray]:
    """``(V, F)`` of a crack: a :class:`fracref.lowres.Crack`, a :class:`fracref.refine.RefinedCrack`,
    a :class:`fracref.lowres.LowresAnimation` (its crack is extracted) or a ``(V, F)`` pair."""
    from ..lowres import LowresAnimation, extract_crack

    if isinstance(crack, LowresAnimation):
        crack = extract_crack(crack)
    if hasattr(crack, "vertices") and hasattr(crack, "faces"):
        V, F = crack.vertices, crack.faces
    else:
        try:
            V, F = crack
        except (TypeError, ValueError):
            raise InputError("crack: give a Crack, a RefinedCrack, a LowresAnimation or a (V, F) pair") from None
    if len(np.asarray(F)) == 0:
        raise InputError("crack: has no faces (the animation never breaks); ψ needs a crack, use the strength field alone")
    # Shapes, finiteness and face ids are checked like any triangle mesh (a crack is not closed,
    # so it is not validated as a surface).
    checked = Surface.from_arrays(V, F, name="crack")
    V, F = checked.vertices, checked.faces
    return V, F


def mean_edge_length(crack: Any) -> float:
    """The mean length of the distinct edges of a crack."""
    V, F = crack_arrays(crack)
    e = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
    e = np.unique(e, axis=0)
    return float(np.linalg.norm(V[e[:, 0]] - V[e[:, 1]], axis=1).mean())


def default_width(crack: Any) -> float:
    """The default stress band width: 1.5 × :func:`mean_edge_length` (the core's ``WIDTH_EDGES``)."""
    return _core.defaults()["stress"]["width_edges"] * mean_edge_length(crack)


def combine(*fields: _core.Field, op: str = "min", weights: Any = None) -> _core.Field:
    """Combine strength fields: ``op`` = ``"min"`` (weakest wins: put a weak vein into rock),
    ``"max"``, ``"multiply"`` or ``"blend"`` (weighted mean; ``weights`` default equal)."""
    if not fields:
        raise InputError("combine: give at least one strength field")
    if len(fields) == 1 and isinstance(fields[0], (list, tuple)):
        fields = tuple(fields[0])
    if any(not isinstance(f, _core.Field) for f in fields):
        raise InputError("combine: every input must be a fracref field (fracref.field.preset, load_volume, voxelized, combine)")
    if op not in ("min", "max", "multiply", "blend"):
        raise InputError(f"op = {op!r}; use \"min\", \"max\", \"multiply\" or \"blend\"")
    for i, f in enumerate(fields):
        if not f.is_strength():
            raise InputError(f"combine: input {i} ({f!r}) already has a stress proxy; combine strength fields, then call separation_field")
    w = None
    if weights is not None:
        if op != "blend":
            raise InputError(f"weights are only used by op=\"blend\", not {op!r}")
        w = [float(x) for x in np.asarray(weights, dtype=np.float64).reshape(-1)]
    return _core.Field.combine(list(fields), op, w)


def separation_field(
    strength: _core.Field,
    crack: Any,
    *,
    width: float | None = None,
    surface: str | os.PathLike[str] | Surface | None = None,
    surface_width: float | None = None,
    narrow_band: bool = True,
    band_radius: float | None = None,
    voxel: float | None = None,
    eager: bool = False,
) -> _core.Field:
    """ψ for ``strength`` and ``crack`` (see :func:`crack_arrays` for the accepted forms).

    - ``width``: the stress band width w (default 1.5 × the mean crack edge length).
    - ``surface``: the closed exterior surface E (path or ``(V, F)``); s = 1 outside it, blended
      over ``surface_width`` (default w / 4). Default none: the strength applies everywhere.
    - ``narrow_band``: precompute on the sparse band of half-thickness ``band_radius`` (default
      w) and cell ``voxel``. Default voxel: half the strength's smallest feature, clamped to
      [ℓ/8, w/4] (ℓ the mean crack edge: the refinement's target edge is about ℓ/8 and resolves
      nothing finer), coarsened so the whole band stays within about 32 MiB.
    - ``eager``: fill every block of the band now instead of on first touch (same values; for
      timing, or to pay the cost up front).
    """
    if not isinstance(strength, _core.Field):
        raise InputError("strength: give a fracref field (fracref.field.preset, load_volume, voxelized, combine)")
    if not strength.is_strength():
        raise InputError(f"strength: {strength!r} already has a stress proxy")
    for name, value in (("width", width), ("band_radius", band_radius), ("voxel", voxel), ("surface_width", surface_width)):
        if value is not None and not (np.isfinite(value) and value > 0):
            raise InputError(f"{name} = {value}: must be a finite number > 0")
    V, F = crack_arrays(crack)
    sv = sf = None
    if surface is not None:
        sv, sf = as_surface(surface, "surface")
    return strength.with_stress(
        V,
        F,
        width=width,
        narrow_band=bool(narrow_band),
        band_radius=band_radius,
        voxel=voxel,
        eager_band=bool(eager),
        surface_vertices=sv,
        surface_faces=sf,
        surface_width=surface_width,
    )
