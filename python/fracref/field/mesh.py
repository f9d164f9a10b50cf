"""Strength from a closed triangle mesh: weak (or strong) inside it, with a smooth transition."""

from __future__ import annotations

import os
import numpy as np

from .. import _core
from ..errors import InputError
from ..surface import Surface, load_surface

__all__ = ["as_surface", "voxelized"]

Arrays = tuple[np.ndarray, np.ndarray]
"""``(V (n, 3) float64, F (m, 3) int64)``."""


def as_surface(mesh: str | os.PathLike[str] | Surface | Arrays, what: str = "mesh") -> Arrays:
    """The arrays of a closed mesh given as a file path (or ``builtin:NAME``), a
    :class:`~fracref.surface.Surface` or a ``(V, F)`` pair; checked to be closed and outward."""
    if isinstance(mesh, Surface):
        surface = mesh
    elif isinstance(mesh, (str, os.PathLike)):
        surface = load_surface(mesh, validate=False)
    else:
        try:
            V, F = mesh
        except (TypeError, ValueError):
            raise InputError(f"{what}: give a mesh file path, a Surface or a (V, F) pair of arrays") from None
        surface = Surface.from_arrays(V, F, name=what)
    if len(surface.faces) == 0:
        raise InputError(f"{what}: has no faces")
    surface.validate()
    return surface.vertices, surface.faces


def voxelized(
    mesh: str | os.PathLike[str] | Surface,
    *,
    inside: str = "weak",
    width: float,
    s_min: float = 0.1,
    voxel: float | None = None,
) -> _core.Field:
    """Strength s_min inside the closed ``mesh`` and 1 outside (``inside="weak"``), or the
    reverse (``inside="strong"``), blending smoothly over ``width`` centred on the surface.

    The mesh (a path or ``(V, F)``) is voxelized once into a signed-distance grid of spacing
    ``voxel`` (default ``width / 3``, coarsened to at most 128³ nodes); the sign comes from ray
    parity, so it must be closed (orientation does not matter).
    """
    V, F = as_surface(mesh)
    if inside not in ("weak", "strong"):
        raise InputError(f"inside = {inside!r}; use \"weak\" or \"strong\"")
    if not (0.0 < float(s_min) <= 1.0):
        raise InputError(f"s_min = {s_min}: a strength must be in (0, 1]; s_min > 0 keeps ψ positive")
    if not (np.isfinite(width) and width > 0):
        raise InputError(f"width = {width}: the transition width must be a finite number > 0")
    if voxel is not None and not (np.isfinite(voxel) and voxel > 0):
        raise InputError(f"voxel = {voxel}: must be a finite number > 0")
    lo, hi = (float(s_min), 1.0) if inside == "weak" else (1.0, float(s_min))
    return _core.Field.voxelized(V, F, lo, hi, float(width), voxel=None if voxel is None else float(voxel))
