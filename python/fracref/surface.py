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
from .errors import InputError, not_a_file

__all__ = ["Surface", "SurfaceError", "load_surface", "barycentric", "BUILTINS"]


SUFFIXES = (".obj", ".ply", ".stl", ".off")
TET_SUFFIXES = (".msh", ".mesh", ".vtu", ".vtk")
"""Tet mesh files whose boundary is read as a surface."""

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
    fill: np.ndarray | None = None
    """(m,) bool: faces that :meth:`repair` added to close a hole (None: no face was added).
    Fragments keep them as exterior faces; ``fill[fragment.face_source]`` finds them, so they
    can be given the fracture material instead."""
    notes: tuple[str, ...] = ()
    """What was changed on reading or repairing, one line per kind (empty when untouched)."""

    face_material: np.ndarray | None = None
    """(m,) int64 index into :attr:`material_names` per face (OBJ ``usemtl`` groups; -1 for a
    face repair added), or None."""
    material_names: tuple[str, ...] = ()
    """The file's material names, when it has several."""

    @classmethod
    def from_arrays(cls, vertices, faces, *, corner_uv=None, corner_normals=None, name: str = "", fill=None, notes=(),  # noqa: ANN001
                    face_material=None, material_names=()) -> Surface:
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
        if fill is not None:
            fill = np.ascontiguousarray(fill, dtype=bool)
            if fill.shape != (len(F),):
                raise SurfaceError(f"{where}fill has shape {fill.shape}, expected ({len(F)},)")
        if face_material is not None:
            face_material = np.ascontiguousarray(face_material, dtype=np.int64)
            if face_material.shape != (len(F),):
                raise SurfaceError(f"{where}face_material has shape {face_material.shape}, expected ({len(F)},)")
        for arr in (V, F, corner_uv, corner_normals, fill, face_material):
            if arr is not None:
                arr.setflags(write=False)
        return cls(V, F, corner_uv, corner_normals, name, fill, tuple(notes), face_material, tuple(material_names))

    def problems(self, *, self_intersections: bool = False) -> list[str]:
        """What keeps this from being a closed, outward, manifold surface; empty when it is one.

        With ``self_intersections`` a valid topology is also checked, exactly, for faces that
        cross or touch other than along what they share.
        """
        problems = list(_core.surface_problems(self.vertices, self.faces))
        if self_intersections and not problems:
            pairs = _core.self_intersections(self.vertices, self.faces)
            if len(pairs):
                f, g = (int(x) for x in pairs[0])
                problems.append(
                    f"{len(pairs)} pair(s) of faces intersect each other (first: faces {f} and {g}, "
                    f"near {np.round(self.vertices[self.faces[f]].mean(axis=0), 6).tolist()}); "
                    "the surface must not intersect itself: boolean-union the overlapping parts"
                )
        return problems

    def validate(self, *, self_intersections: bool = False) -> Surface:
        """Raise :class:`SurfaceError` with every problem; return ``self`` when valid."""
        problems = self.problems(self_intersections=self_intersections)
        if problems:
            where = self.name or "surface"
            raise SurfaceError(f"{where}: " + "; ".join(problems) + " (--repair, or repair=True in Python, fixes this)")
        return self

    def outward(self) -> Surface:
        """This surface, or a copy with every face flipped when that is all that is wrong with
        it (a closed, consistently wound manifold whose faces all point inward), with a note."""
        problems = _core.surface_problems(self.vertices, self.faces)
        if len(problems) == 1 and "point inward" in problems[0]:
            note = f"{self.name or 'surface'}: every face pointed inward; turned them outward"
            return Surface.from_arrays(
                self.vertices,
                self.faces[:, ::-1],
                corner_uv=None if self.corner_uv is None else self.corner_uv[:, ::-1],
                corner_normals=None if self.corner_normals is None else self.corner_normals[:, ::-1],
                name=self.name,
                fill=None if self.fill is None else self.fill,
                notes=self.notes + (note,),
                face_material=self.face_material,
                material_names=self.material_names,
            )
        return self

    def repair(self, *, merge_tolerance: float = 1e-9, validate: bool = True) -> Surface:
        """A repaired copy, or ``self`` when nothing is wrong (a sound surface is never touched).

        Inconsistent winding is made consistent and outward; vertices and edges joining sheets
        are split; holes are filled (the fill faces are marked in :attr:`fill`);
        self-intersections are resolved (:func:`fracref.repair.repair_mesh` says how). Corner
        UVs and normals follow their faces (fill faces get NaN). :attr:`notes` says what was
        done, one line per kind. With ``validate`` a surface that is still not valid raises
        :class:`SurfaceError` saying what is left.
        """
        from .repair import repair_mesh

        if not self.problems(self_intersections=True):
            return self
        flipped = self.outward()
        if flipped is not self and not flipped.problems(self_intersections=True):
            return flipped
        where = self.name or "surface"
        out = repair_mesh(self.vertices, self.faces, merge_tolerance=merge_tolerance, name=where)

        def carry(corners: np.ndarray | None) -> np.ndarray | None:
            if corners is None:
                return None
            result = np.full((len(out.faces),) + corners.shape[1:], np.nan)
            rows = np.flatnonzero(out.origin >= 0)
            src = out.origin[rows]
            bary = barycentric(self.vertices[self.faces[src]], out.vertices[out.faces[rows]])
            result[rows] = np.einsum("icj,ij...->ic...", bary, corners[src])
            return result

        groups = None
        if self.face_material is not None:
            groups = np.where(out.origin >= 0, self.face_material[np.maximum(out.origin, 0)], -1)
        repaired = Surface.from_arrays(
            out.vertices,
            out.faces,
            corner_uv=carry(self.corner_uv),
            corner_normals=carry(self.corner_normals),
            name=self.name,
            fill=out.origin < 0,
            notes=self.notes + tuple(f"{where}: repaired: {n}" for n in out.notes),
            face_material=groups,
            material_names=self.material_names if groups is not None else (),
        )
        if validate:
            left = repaired.problems(self_intersections=True)
            if left:
                raise SurfaceError(f"{where}: could not be repaired: " + "; ".join(left))
        return repaired

    def volume(self) -> float:
        """Signed enclosed volume (positive when outward)."""
        return float(_core.surface_volume(self.vertices, self.faces))

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """``(min, max)`` corners of the bounding box."""
        return self.vertices.min(axis=0), self.vertices.max(axis=0)


def barycentric(P: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """(r, k, 3) barycentric coordinates of the points ``Q`` (r, k, 3) in the triangles ``P``
    (r, 3, 3), from their projections on each triangle's plane."""
    e1, e2 = P[:, 1] - P[:, 0], P[:, 2] - P[:, 0]
    d = Q - P[:, None, 0]
    g11, g12, g22 = (np.einsum("ij,ij->i", x, y) for x, y in ((e1, e1), (e1, e2), (e2, e2)))
    det = g11 * g22 - g12**2
    det = np.where(det > 0, det, 1.0)
    r1, r2 = np.einsum("icj,ij->ic", d, e1), np.einsum("icj,ij->ic", d, e2)
    b1 = (g22[:, None] * r1 - g12[:, None] * r2) / det[:, None]
    b2 = (g11[:, None] * r2 - g12[:, None] * r1) / det[:, None]
    return np.stack([1.0 - b1 - b2, b1, b2], axis=2)


def _finish(surface: Surface, validate: bool, repair: bool, self_intersections: bool) -> Surface:
    if repair:
        surface = surface.repair(validate=validate)
    surface = surface.outward()
    return surface.validate(self_intersections=self_intersections) if validate else surface


def _tet_boundary(p: Path) -> Surface:
    from .sim.mesh import load_tetmesh

    V, T, _ = load_tetmesh(p)
    local = np.array([[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]])
    faces = T[:, local].reshape(-1, 3)
    _, inverse, counts = np.unique(np.sort(faces, axis=1), axis=0, return_inverse=True, return_counts=True)
    boundary = faces[counts[inverse.reshape(-1)] == 1]
    used, compact = np.unique(boundary, return_inverse=True)
    return Surface.from_arrays(V[used], compact.reshape(-1, 3), name=str(p))


def load_surface(
    path: str | os.PathLike[str], *, validate: bool = True, repair: bool = False, self_intersections: bool = False
) -> Surface:
    """Read a surface from OBJ/PLY/STL/OFF, the boundary of a tet mesh (``.msh``, ``.mesh``,
    ``.vtu``, ``.vtk``), or ``builtin:NAME`` (see :data:`BUILTINS`).

    Vertices at the same position are merged (files often split them at UV seams); UVs and
    normals are kept per face corner. A closed, consistently wound surface whose faces all
    point inward is turned outward (with a note in :attr:`Surface.notes`). With ``validate``
    the surface must be closed, manifold and outward (and, with ``self_intersections``, must
    not intersect itself), else :class:`SurfaceError` says what and where. With ``repair``,
    the defects are repaired first (:meth:`Surface.repair`).
    """
    text = os.fspath(path)
    if text.startswith("builtin:"):
        name = text.split(":", 1)[1]
        if name not in BUILTINS:
            from . import shapes  # noqa: F401  (registers the procedural shapes)
        if name not in BUILTINS:
            known = ", ".join(f"builtin:{k}" for k in sorted(BUILTINS)) or "none registered"
            raise InputError(f"{text}: unknown built-in shape; choose one of {known}")
        return _finish(BUILTINS[name](), validate, repair, self_intersections)
    p = Path(text)
    if not p.is_file():
        raise not_a_file(p)
    if p.suffix.lower() in TET_SUFFIXES:
        return _finish(_tet_boundary(p), validate, repair, self_intersections)
    if p.suffix.lower() not in SUFFIXES:
        raise InputError(f"{p}: unknown surface format {p.suffix!r}; use one of {', '.join(SUFFIXES + TET_SUFFIXES)}")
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
    if not np.isfinite(V).all():  # before merging, so the number is the file's
        i = int(np.argwhere(~np.isfinite(V))[0][0])
        raise InputError(f"{p}: vertex {i + 1} (counting from 1, in file order) is not finite ({V[i].tolist()}); fix its coordinates")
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
    return _finish(surface, validate, repair, self_intersections)
