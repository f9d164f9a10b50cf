"""Stage ③ driver: the constrained gradient flow of ∫ψ ds with adaptive remeshing, in Rust."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import _core
from ..errors import InputError
from ..lowres.animation import LowresAnimation
from ..surface import Surface
from .crack import RefinedCrack

__all__ = ["RefineStats", "refine_crack"]

_D = _core.defaults()["refine"]
"""The core's ``RefineOptions::default()``: the one definition of every default below."""


@dataclass(frozen=True)
class RefineStats:
    """What a refinement did and how long each phase took (seconds, wall clock)."""

    flow_seconds: float
    remesh_seconds: float
    guard_seconds: float
    travel_seconds: float
    """Line searches that let the crack travel (without their guard time)."""
    travel_moves: int
    travel_distance: float
    """Total distance travelled by the line searches, in mean low-res crack edges ℓ."""
    split_seconds: float
    """Of ``remesh_seconds``: splitting long edges, inserting candidates, flipping edges."""
    insert_seconds: float
    flip_seconds: float
    total_seconds: float
    vertices_in: int
    vertices_out: int
    faces_out: int
    splits: int
    insertions: int
    flips: int
    refused: int
    """Vertex moves the collision guard refused."""
    rejected: int
    """Flow steps tried and rejected (the energy did not decrease)."""
    energies: tuple[tuple[float, ...], ...]
    """Per flow phase, the energy before and after each accepted step (strictly decreasing)."""
    target_edge: float
    """The minimum edge length used (resolved from the default when 0 was given)."""
    max_edge: float


def _surface(surface: Any) -> tuple[np.ndarray, np.ndarray]:
    """The arrays of E given as a :class:`~fracref.surface.Surface`, a mesh with
    ``.vertices``/``.faces`` (e.g. trimesh) or a ``(V, F)`` pair, checked by ``Surface``."""
    if isinstance(surface, Surface):
        return surface.vertices, surface.faces
    if hasattr(surface, "vertices") and hasattr(surface, "faces"):
        v, f = surface.vertices, surface.faces
    else:
        try:
            v, f = surface
        except (TypeError, ValueError):
            raise InputError("surface: give (vertices (n, 3), faces (m, 3)) or a mesh with .vertices and .faces") from None
    checked = Surface.from_arrays(v, f, name="surface")
    return checked.vertices, checked.faces


def refine_crack(
    anim: LowresAnimation,
    field: _core.Field,
    *,
    surface: Any = None,
    target_edge: float = _D["target_edge"],
    max_edge: float = _D["max_edge"],
    coarse_factor: float = _D["coarse_factor"],
    vertex_budget: int = _D["vertex_budget"],
    iterations: int = _D["iterations"],
    flow_steps: int = _D["flow_steps"],
    travel_sweeps: int = _D["travel_sweeps"],
    candidates: int = _D["candidates"],
    resolve_tolerance: float = _D["resolve_tolerance"],
    cage_margin: float = _D["cage_margin"],
    seed: int = _D["seed"],
    check_invariants: bool = _D["check_invariants"],
    return_stats: bool = False,
) -> RefinedCrack | tuple[RefinedCrack, RefineStats]:
    """Refine the crack of ``anim`` toward low ψ (``field``), in material space.

    - ``surface``: the exterior surface E as ``(V (n, 3), F (m, 3))`` or a mesh with
      ``.vertices``/``.faces`` (e.g. trimesh); the crack is fine inside and near it and
      ``coarse_factor`` times coarser outside. Default: fine everywhere.
    - ``target_edge``: minimum edge length (0: 1/8 of the mean low-res crack edge);
      ``max_edge``: longer edges are split (0: 3 × ``target_edge``; at least 2 × ``target_edge``).
    - ``vertex_budget``: at most this many vertices; ``iterations`` rounds of remeshing, each
      followed by ``travel_sweeps`` sweeps of per-vertex line searches (how far the crack
      travels toward weak material) and ``flow_steps`` flow steps (a quarter of them on the last two rounds); ``candidates`` random points per face per round;
      a point is inserted where |ψ − ψ interpolated| × area / target_edge² > ``resolve_tolerance``.
    - ``cage_margin``: push the cage (the low-res tet boundary the crack's boundary slides on)
      outward by this distance; use it when E is the tet boundary itself, so the crack ends
      outside E and assembly cuts E cleanly (DESIGN.md §2.3).
    - ``seed``: the same input, field and seed give the same mesh bit for bit.
    - ``check_invariants``: validate after every mutation (slow; for debugging and tests).

    Returns the :class:`RefinedCrack`, and its :class:`RefineStats` with ``return_stats=True``.
    Raises :class:`~fracref.LowresError` for an invalid animation and
    :class:`~fracref.InputError` for bad options or surface.
    """
    if not isinstance(field, _core.Field):
        raise InputError(f"field must be a fracref Field (e.g. Field.uniform(1.0)), got {type(field).__name__}")
    options = {k: v for k, v in locals().items() if k in _D}  # typed as the core default, below
    for name, value in options.items():
        if type(_D[name]) is int and (not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < 0):
            raise InputError(f"{name} = {value!r}: must be a non-negative integer")
    sv, sf = _surface(surface) if surface is not None else (None, None)
    crack, stats = _core.refine_crack(anim.core, field, sv, sf, **{k: type(_D[k])(v) for k, v in options.items()})
    refined = RefinedCrack.from_dict(crack)
    if not return_stats:
        return refined
    stats["energies"] = tuple(tuple(e) for e in stats["energies"])
    return refined, RefineStats(**stats)
