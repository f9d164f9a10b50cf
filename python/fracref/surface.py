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
    face_material: np.ndarray | None = None
    """(m,) int64 index into :attr:`material_names` per face (OBJ ``usemtl`` groups), or None."""
    material_names: tuple[str, ...] = ()
    """The file's material names, when it has several."""

    @classmethod
    def from_arrays(cls, vertices, faces, *, corner_uv=None, corner_normals=None, name: str = "", face_material=None, material_names=()) -> Surface:  # noqa: ANN001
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
            bad = int(np.flatnonzero(((F < 0) | (F >= len(V))).any(axis=1))[0])
            raise SurfaceError(f"{where}face {bad} {F[bad].tolist()} refers to a vertex outside 0..{len(V) - 1}")
        if face_material is not None:
            face_material = np.ascontiguousarray(face_material, dtype=np.int64)
            if face_material.shape != (len(F),):
                raise SurfaceError(f"{where}face_material has shape {face_material.shape}, expected ({len(F)},)")
        for arr in (V, F, corner_uv, corner_normals, face_material):
            if arr is not None:
                arr.setflags(write=False)
        return cls(V, F, corner_uv, corner_normals, name, face_material, tuple(material_names))

    def problems(self, *, self_intersections: bool = False) -> list[str]:
        """What keeps this from being a closed, outward, manifold surface; empty when it is one.

        With ``self_intersections`` a valid topology is also checked, exactly, for faces that
        cross or touch other than along what they share.
        """
        problems = list(_core.surface_problems(self.vertices, self.faces))
        if self_intersections and not problems:
            pairs = _core.surface_self_intersections(self.vertices, self.faces)
            if len(pairs):
                f, g = (int(x) for x in pairs[0])
                problems.append(
                    f"{len(pairs)} pair(s) of faces intersect each other (first: faces {f} and {g}, "
                    f"near {np.round(self.vertices[self.faces[f]].mean(axis=0), 6).tolist()}); "
                    "the surface must not intersect itself: remesh or boolean-union the overlapping parts"
                )
        return problems

    def validate(self, *, self_intersections: bool = False) -> Surface:
        """Raise :class:`SurfaceError` with every problem; return ``self`` when valid."""
        problems = self.problems(self_intersections=self_intersections)
        if problems:
            where = self.name or "surface"
            raise SurfaceError(f"{where}: " + "; ".join(problems))
        return self

    def repair(self, *, merge_tolerance: float = 1e-9, validate: bool = True) -> Surface:
        """A repaired copy for the common fixable defects, with trimesh.

        Merges vertices closer than ``merge_tolerance`` × the bounding-box diagonal, drops faces
        that become degenerate or duplicated, makes the winding consistent and outward, and fills
        small holes. Corner UVs and normals follow their faces (flipped faces get their corners
        reversed; faces filling holes get NaN). With ``validate`` a surface that is still not
        closed and manifold raises :class:`SurfaceError` saying what is left.
        """
        import trimesh

        V = np.asarray(self.vertices, dtype=np.float64)
        F = np.asarray(self.faces, dtype=np.int64)
        lo, hi = V.min(axis=0), V.max(axis=0)
        step = max(float(np.linalg.norm(hi - lo)) * merge_tolerance, np.finfo(float).tiny)
        keys = np.round((V - lo) / step).astype(np.int64)
        _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
        V2 = V[first]
        F2 = inverse.reshape(-1)[F]
        keep = (F2[:, 0] != F2[:, 1]) & (F2[:, 1] != F2[:, 2]) & (F2[:, 0] != F2[:, 2])
        area = np.linalg.norm(np.cross(V2[F2[:, 1]] - V2[F2[:, 0]], V2[F2[:, 2]] - V2[F2[:, 0]]), axis=1)
        keep &= area > 0
        idx = np.flatnonzero(keep)
        _, unique_rows = np.unique(np.sort(F2[idx], axis=1), axis=0, return_index=True)
        idx = idx[np.sort(unique_rows)]
        F2 = F2[idx]
        mesh = trimesh.Trimesh(V2, F2, process=False)
        trimesh.repair.fix_winding(mesh)
        trimesh.repair.fix_inversion(mesh)
        trimesh.repair.fill_holes(mesh)
        V3 = np.asarray(mesh.vertices, dtype=np.float64)
        F3 = np.asarray(mesh.faces, dtype=np.int64)
        if mesh.volume < 0:
            F3 = F3[:, ::-1]
        n = len(F2)
        # trimesh flips faces in place and appends hole fillers, so face i < n is still F2[i].
        aligned = len(F3) >= n and bool((np.sort(F3[:n], axis=1) == np.sort(F2, axis=1)).all())

        def carry(corners: np.ndarray | None) -> np.ndarray | None:
            if corners is None or not aligned:
                return None
            out = np.full((len(F3),) + corners.shape[1:], np.nan)
            src = corners[idx]
            for i in range(n):
                # Rotate the source corners onto the output face's vertex order.
                a, b = F3[i], F2[i]
                order = [int(np.flatnonzero(b == v)[0]) for v in a]
                out[i] = src[i][order]
            return out

        groups = None if self.face_material is None or not aligned else np.r_[self.face_material[idx], np.full(len(F3) - n, -1)]
        repaired = Surface.from_arrays(
            V3, F3, corner_uv=carry(self.corner_uv), corner_normals=carry(self.corner_normals), name=self.name,
            face_material=groups, material_names=self.material_names if groups is not None else (),
        )
        return repaired.validate() if validate else repaired

    def volume(self) -> float:
        """Signed enclosed volume (positive when outward)."""
        return float(_core.surface_volume(self.vertices, self.faces))

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """``(min, max)`` corners of the bounding box."""
        return self.vertices.min(axis=0), self.vertices.max(axis=0)


def load_surface(path: str | os.PathLike[str], *, validate: bool = True, repair: bool = False) -> Surface:
    """Read a surface from OBJ/PLY/STL/OFF, or ``builtin:NAME`` (see :data:`BUILTINS`).

    Vertices at the same position are merged (files often split them at UV seams); UVs and
    normals are kept per face corner. With ``validate`` the surface must be closed, manifold
    and outward, else :class:`SurfaceError` says what and where. With ``repair``, the common
    fixable defects are repaired first (:meth:`Surface.repair`).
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
        if repair:
            surface = surface.repair(validate=validate)
        return surface.validate() if validate else surface
    p = Path(text)
    if not p.is_file():
        raise InputError(f"{p}: no such file")
    if p.suffix.lower() not in SUFFIXES:
        raise InputError(f"{p}: unknown surface format {p.suffix!r}; use one of {', '.join(SUFFIXES)}")
    import trimesh

    try:
        # What trimesh.load(force="mesh") does (load_scene().to_mesh()), keeping which part
        # (OBJ usemtl group) each face came from.
        parts = [g for g in trimesh.load_scene(p, process=False, maintain_order=True).dump() if isinstance(g, trimesh.Trimesh)]
        mesh = trimesh.util.concatenate(parts)
    except Exception as exc:  # trimesh raises many types for unreadable files
        raise InputError(f"{p}: could not be read as a triangle mesh ({exc})") from None
    part_names = [getattr(getattr(g.visual, "material", None), "name", None) for g in parts]
    face_material, material_names = None, ()
    if isinstance(mesh, trimesh.Trimesh) and len(set(part_names)) > 1 and None not in part_names:
        material_names = tuple(dict.fromkeys(part_names))
        face_material = np.concatenate([np.full(len(g.faces), material_names.index(nm)) for g, nm in zip(parts, part_names)])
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
        merged, inverse.reshape(-1)[F], corner_uv=corner_uv, corner_normals=corner_normals, name=str(p),
        face_material=face_material, material_names=material_names,
    )
    if repair:
        surface = surface.repair(validate=validate)
    return surface.validate() if validate else surface
