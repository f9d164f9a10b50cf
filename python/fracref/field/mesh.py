"""Strength from a closed triangle mesh: weak (or strong) inside it, with a smooth transition."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .. import _core
from ..errors import InputError

__all__ = ["read_surface", "as_surface", "voxelized", "SURFACE_SUFFIXES"]

SURFACE_SUFFIXES = (".obj", ".ply", ".stl", ".off")
"""Triangle-mesh file formats read through meshio."""

Surface = tuple[np.ndarray, np.ndarray]


def read_surface(path: str | os.PathLike[str]) -> Surface:
    """``(V (n, 3) float64, F (m, 3) int64)`` of a triangle mesh file (OBJ/PLY/STL/OFF)."""
    import meshio

    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: no such file")
    if p.suffix.lower() not in SURFACE_SUFFIXES:
        raise InputError(f"{p}: unknown mesh format; use one of {', '.join(SURFACE_SUFFIXES)}")
    try:
        m = meshio.read(p)
    except Exception as exc:  # meshio raises many types for malformed files
        raise InputError(f"{p}: not a readable mesh ({exc})") from None
    tris = [c.data for c in m.cells if c.type == "triangle"]
    others = sorted({c.type for c in m.cells if c.type not in ("triangle", "vertex", "line")})
    if others:
        raise InputError(f"{p}: has {', '.join(others)} cells; triangulate the mesh first")
    if not tris:
        raise InputError(f"{p}: has no triangles")
    return np.asarray(m.points[:, :3], dtype=np.float64), np.concatenate(tris).astype(np.int64)


def as_surface(mesh: str | os.PathLike[str] | Surface, what: str = "mesh") -> Surface:
    """A mesh given as a file path or as ``(V, F)`` arrays, checked."""
    if isinstance(mesh, (str, os.PathLike)):
        return read_surface(mesh)
    try:
        V, F = mesh
    except (TypeError, ValueError):
        raise InputError(f"{what}: give a mesh file path or a (V, F) pair of arrays") from None
    V = np.ascontiguousarray(V, dtype=np.float64)
    F = np.asarray(F)
    if V.ndim != 2 or V.shape[1] != 3 or F.ndim != 2 or F.shape[1] != 3:
        raise InputError(f"{what}: V must be (n, 3) and F (m, 3), got {V.shape} and {F.shape}")
    if not np.issubdtype(F.dtype, np.integer):
        raise InputError(f"{what}: F must hold integer vertex ids, got {F.dtype}")
    if len(F) == 0:
        raise InputError(f"{what}: has no faces")
    if F.min() < 0 or F.max() >= len(V):
        raise InputError(f"{what}: face ids must be in 0..{len(V) - 1}, found {int(F.min())}..{int(F.max())}")
    if not np.all(np.isfinite(V)):
        raise InputError(f"{what}: vertex {int(np.argwhere(~np.isfinite(V))[0, 0])} is not finite")
    return V, np.ascontiguousarray(F, dtype=np.int64)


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
