"""Closed triangle surfaces: the exterior (render) mesh E and any other closed mesh fracref reads.

:func:`load_surface` reads OBJ/PLY/STL/OFF (through trimesh), merges vertices that share a
position so the topology is closed, and keeps UVs and normals **per face corner** so UV seams
survive. :meth:`Surface.problems` names what keeps a mesh from being closed, manifold and
outward; :meth:`Surface.validate` raises it.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import _core
from .errors import InputError

__all__ = ["Surface", "SurfaceError", "load_surface", "BUILTINS"]

SUFFIXES = (".obj", ".ply", ".stl", ".off")

BUILTINS: dict[str, Callable[[], Surface]] = {}
"""Procedural surfaces available as ``builtin:NAME``; modules that generate shapes register here."""


class SurfaceError(InputError):
    """A surface is not a closed, consistently oriented, manifold triangle mesh."""


@dataclass(frozen=True, eq=False)
class Surface:
    """A triangle surface in material space."""

    vertices: np.ndarray
    """(n, 3) float64 positions."""
    faces: np.ndarray
    """(m, 3) int64 triangles, counter-clockwise seen from outside."""
    corner_uv: np.ndarray | None = None
    """(m, 3, 2) float64 texture coordinates per face corner, or None."""
    corner_normals: np.ndarray | None = None
    """(m, 3, 3) float64 normals per face corner, or None."""
    name: str = ""
    """Where it came from (a file name or ``builtin:NAME``), for messages."""

    @classmethod
    def from_arrays(cls, vertices, faces, *, corner_uv=None, corner_normals=None, name: str = "") -> Surface:  # noqa: ANN001
        """Check shapes and build; raises :class:`SurfaceError`."""
        V = np.ascontiguousarray(vertices, dtype=np.float64)
        F = np.asarray(faces)
        where = f"{name}: " if name else ""
        if V.ndim != 2 or V.shape[1] != 3:
            raise SurfaceError(f"{where}vertices have shape {V.shape}, expected (n, 3)")
        if F.ndim != 2 or F.shape[1] != 3 or F.dtype.kind not in "iu":
            raise SurfaceError(f"{where}faces have shape {F.shape} and dtype {F.dtype}, expected (m, 3) integers (triangles)")
        if not np.isfinite(V).all():
            raise SurfaceError(f"{where}vertex {int(np.argwhere(~np.isfinite(V))[0][0])} is not finite")
        F = np.ascontiguousarray(F, dtype=np.int64)
        if len(F) and (F.min() < 0 or F.max() >= len(V)):
            raise SurfaceError(f"{where}a face refers to a vertex outside 0..{len(V)}")
        for arr in (V, F, corner_uv, corner_normals):
            if arr is not None:
                arr.setflags(write=False)
        return cls(V, F, corner_uv, corner_normals, name)

    def problems(self) -> list[str]:
        """What keeps this from being a closed, outward, manifold surface; empty when it is one."""
        return list(_core.surface_problems(self.vertices, self.faces))

    def validate(self) -> Surface:
        """Raise :class:`SurfaceError` with every problem; return ``self`` when valid."""
        problems = self.problems()
        if problems:
            where = self.name or "surface"
            raise SurfaceError(f"{where}: " + "; ".join(problems))
        return self

    def volume(self) -> float:
        """Signed enclosed volume (positive when outward)."""
        return float(_core.surface_volume(self.vertices, self.faces))

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """``(min, max)`` corners of the bounding box."""
        return self.vertices.min(axis=0), self.vertices.max(axis=0)


def load_surface(path: str | os.PathLike[str], *, validate: bool = True) -> Surface:
    """Read a surface from OBJ/PLY/STL/OFF, or ``builtin:NAME`` (see :data:`BUILTINS`).

    Vertices at the same position are merged (files often split them at UV seams); UVs and
    normals are kept per face corner. With ``validate`` the surface must be closed, manifold
    and outward, else :class:`SurfaceError` says what and where.
    """
    text = os.fspath(path)
    if text.startswith("builtin:"):
        name = text.split(":", 1)[1]
        if name not in BUILTINS:
            from . import shapes  # noqa: F401  (registers the procedural shapes)
        if name not in BUILTINS:
            known = ", ".join(f"builtin:{k}" for k in sorted(BUILTINS)) or "none registered"
            raise InputError(f"{text}: unknown built-in shape; choose one of {known}")
        surface = BUILTINS[name]()
        return surface.validate() if validate else surface
    p = Path(text)
    if not p.is_file():
        raise InputError(f"{p}: no such file")
    if p.suffix.lower() not in SUFFIXES:
        raise InputError(f"{p}: unknown surface format {p.suffix!r}; use one of {', '.join(SUFFIXES)}")
    import trimesh

    try:
        mesh = trimesh.load(p, force="mesh", process=False, maintain_order=True)
    except Exception as exc:  # trimesh raises many types for unreadable files
        raise InputError(f"{p}: could not be read as a triangle mesh ({exc})") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise InputError(f"{p}: contains no triangles")
    V = np.asarray(mesh.vertices, dtype=np.float64)
    F = np.asarray(mesh.faces, dtype=np.int64)
    corner_uv = corner_normals = None
    uv = getattr(mesh.visual, "uv", None)
    if uv is not None and len(uv) == len(V):
        corner_uv = np.asarray(uv, dtype=np.float64)[F]
    if "vertex_normals" in mesh._cache.cache:  # only normals the file gave, not computed ones
        corner_normals = np.asarray(mesh.vertex_normals, dtype=np.float64)[F]
    merged, inverse = np.unique(V, axis=0, return_inverse=True)
    surface = Surface.from_arrays(
        merged, inverse.reshape(-1)[F], corner_uv=corner_uv, corner_normals=corner_normals, name=str(p)
    )
    return surface.validate() if validate else surface
