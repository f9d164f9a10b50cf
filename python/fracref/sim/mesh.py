"""The embedding tet mesh: the body-centred-cubic lattice clipped to a surface, or a conforming
tet mesh read from a file."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .. import _core
from ..errors import InputError, not_a_file
from ..surface import Surface

__all__ = ["tetmesh", "load_tetmesh", "TET_SUFFIXES"]

TET_SUFFIXES = (".msh", ".mesh", ".vtu", ".vtk")
"""Tet mesh files :func:`load_tetmesh` reads (through meshio)."""


def tetmesh(surface: Surface, *, tets: int | None = None, cell: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The BCC lattice clipped to ``surface`` (closed, outward; validated first).

    Every lattice tet that overlaps the solid is kept, so the tet boundary (the cage) encloses
    the surface. Give about ``tets`` tets (default 3000; the cell size is searched for) or a
    cube edge ``cell``. Returns ``V`` (#V × 3), ``T`` (#T × 4, positively oriented) and
    ``inside_fraction`` (#T, the sampled fraction of each tet's volume inside the surface).
    Raises :class:`~fracref.errors.InputError` for an invalid surface or an impossible size.
    """
    surface.validate()
    if tets is not None and cell is not None:
        raise InputError("give tets or cell, not both")
    if tets is not None and (not isinstance(tets, (int, np.integer)) or isinstance(tets, bool)):
        raise InputError(f"tets = {tets!r} must be an integer")
    if cell is not None and not (np.isfinite(cell) and cell > 0):
        raise InputError(f"cell = {cell!r} must be a positive length")
    V, T, frac, _ = _core.lattice_tetmesh(
        surface.vertices, surface.faces, tets=None if tets is None else int(tets), cell=cell
    )
    return _readonly(V), _readonly(T), _readonly(frac)


def load_tetmesh(path: str | os.PathLike[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Read a conforming tet mesh (``.msh``, ``.mesh``, ``.vtu``, ``.vtk``) through meshio.

    Tets are reoriented positively; nodes no tet uses are dropped. Returns ``(V, T,
    inside_fraction)`` with the fraction 1 everywhere (the mesh *is* the solid). Raises
    :class:`~fracref.errors.InputError` naming the file and the tet for unreadable files,
    missing tets or degenerate tets.
    """
    import meshio

    p = Path(path)
    if not p.is_file():
        raise not_a_file(p)
    if p.suffix.lower() not in TET_SUFFIXES:
        raise InputError(f"{p}: unknown tet mesh format {p.suffix!r}; use one of {', '.join(TET_SUFFIXES)}")
    try:
        mesh = meshio.read(p)
    except Exception as exc:  # meshio raises many types for unreadable files
        raise InputError(f"{p}: could not be read as a tet mesh ({exc})") from None
    blocks = [c.data for c in mesh.cells if c.type == "tetra"]
    if not blocks:
        kinds = ", ".join(sorted({c.type for c in mesh.cells})) or "none"
        raise InputError(f"{p}: contains no tetrahedra (cell types: {kinds}); give a volume mesh")
    T = np.concatenate(blocks).astype(np.int64)
    V = np.asarray(mesh.points, dtype=np.float64)
    if V.shape[1] != 3:
        raise InputError(f"{p}: points are {V.shape[1]}-dimensional, expected 3")
    used, T = np.unique(T, return_inverse=True)
    T = T.reshape(-1, 4)
    V = V[used]
    e = V[T[:, 1:]] - V[T[:, :1]]
    vol = np.einsum("ij,ij->i", e[:, 0], np.cross(e[:, 1], e[:, 2])) / 6.0
    edge = max(float(np.linalg.norm(V.max(0) - V.min(0))), 1e-300)
    flat = np.abs(vol) <= 1e-12 * edge**3
    if flat.any():
        raise InputError(f"{p}: {int(flat.sum())} tet(s) have no volume (first: tet {int(np.argmax(flat))}); remove them")
    neg = vol < 0
    T[neg] = T[neg][:, [0, 2, 1, 3]]
    return _readonly(V), _readonly(T), _readonly(np.ones(len(T)))


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a
