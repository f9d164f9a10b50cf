"""Stage ④: cut the exterior surface E with the refined crack and close every piece.

The geometry runs in Rust (``fracref_core::assemble``: exact corefinement, radial gluing of the
cut faces into cells, labelling by the crack's sides); this module checks the input, passes the
arrays and turns the result into :class:`~fracref.assemble.Fragments`, interpolating E's
per-corner UVs and normals onto the exterior faces.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import _core
from ..errors import InputError
from ..lowres.animation import LowresAnimation
from ..lowres.crack import Crack, extract_crack
from ..refine.crack import RefinedCrack
from ..surface import Surface
from .fragments import Fragment, Fragments

__all__ = ["AssembleError", "FragmentReport", "assemble", "validate_fragments"]


class AssembleError(InputError):
    """The inputs of assembly cannot be cut into valid fragments; the message says why."""


def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


def _interpolate(per_corner: np.ndarray, source: np.ndarray, bary: np.ndarray, exterior: np.ndarray) -> np.ndarray:
    """Corner values of the output faces from E's corner values ``per_corner`` (m, 3, k)."""
    out = np.full((len(source), 3, per_corner.shape[2]), np.nan)
    if exterior.any():
        src = per_corner[source[exterior]]  # (e, 3, k)
        out[exterior] = np.einsum("ecj,ejk->eck", bary[exterior], src)
    return out


def assemble(
    surface: Surface,
    refined: RefinedCrack,
    anim: LowresAnimation,
    *,
    crack: Crack | None = None,
    perturbation: float = 1e-9,
    max_attempts: int = 6,
    boundary_extension: float = 1e-7,
    validate: bool = True,
    check_self_intersections: bool = True,
) -> Fragments:
    """Cut ``surface`` (E) with ``refined`` and close every piece (DESIGN.md §5).

    ``anim`` supplies the low-res tets (and, through ``crack`` or :func:`extract_crack`, their
    pieces) that label the parts of E no crack reaches. A crack vertex, E vertex or edge lying
    exactly on the other mesh is handled by translating the crack by ``perturbation`` × E's
    diagonal (deterministically; ``Fragments.crack_offset`` reports it). The open boundary of
    every sheet between two pieces (on the cage) is first pushed outward in its sheet by
    ``boundary_extension`` × the diagonal, so a crack ending exactly on E (E given as the cage
    itself) still crosses it. With ``validate`` the
    fragments are checked (closed, manifold, outward, volumes adding up) before returning.
    ``check_self_intersections`` runs the exact self-intersection test of E first (skip it only
    for a surface already checked).

    Raises :class:`~fracref.surface.SurfaceError` for a bad E (open, non-manifold,
    self-intersecting, inconsistently oriented; see :meth:`Surface.repair`) and
    :class:`AssembleError` when the crack does not separate its pieces or stays degenerate.
    """
    if not isinstance(surface, Surface):
        raise InputError(f"surface must be a fracref.surface.Surface, got {type(surface).__name__}")
    if not isinstance(refined, RefinedCrack):
        raise InputError(f"refined must be a fracref.refine.RefinedCrack, got {type(refined).__name__}")
    if not isinstance(anim, LowresAnimation):
        raise InputError(f"anim must be a fracref.lowres.LowresAnimation, got {type(anim).__name__}")
    if not perturbation > 0 or max_attempts < 1 or not boundary_extension >= 0:
        raise InputError("perturbation must be > 0, max_attempts ≥ 1 and boundary_extension ≥ 0")
    surface.validate(self_intersections=check_self_intersections)
    crack = crack if crack is not None else extract_crack(anim)
    if len(crack.tet_piece) != len(anim.tets):
        raise InputError(f"crack has {len(crack.tet_piece)} tet pieces but the animation has {len(anim.tets)} tets; pass the crack extracted from this animation")
    pieces = np.asarray(refined.face_pieces, dtype=np.int64)
    if len(pieces) and pieces.min() < 0:
        raise InputError("refined.face_pieces has negative pieces")
    out = _core.assemble(
        surface.vertices,
        surface.faces,
        np.ascontiguousarray(refined.vertices, dtype=np.float64),
        np.ascontiguousarray(refined.faces, dtype=np.int64),
        np.ascontiguousarray(pieces),
        np.ascontiguousarray(anim.rest_positions, dtype=np.float64),
        np.ascontiguousarray(anim.tets, dtype=np.int64),
        np.ascontiguousarray(crack.tet_piece, dtype=np.int64),
        perturbation=float(perturbation),
        max_attempts=int(max_attempts),
        boundary_extension=float(boundary_extension),
        validate=bool(validate),
    )
    fragments = []
    for d in out["fragments"]:
        kind = d["face_kind"]
        exterior = kind == 0
        source = d["face_source"]
        bary = d["corner_bary"]
        uv = _interpolate(surface.corner_uv, source, bary, exterior) if surface.corner_uv is not None else None
        normals = None
        if surface.corner_normals is not None:
            normals = _interpolate(surface.corner_normals, source, bary, exterior)
            length = np.linalg.norm(normals, axis=2, keepdims=True)
            normals = np.where(length > 0, normals / np.where(length > 0, length, 1.0), normals)
        arrays = [d["vertices"], d["faces"], kind, source, d["vertex_crack_face"], uv, normals]
        for a in arrays:
            if a is not None:
                _readonly(a)
        fragments.append(
            Fragment(
                piece=int(d["piece"]),
                vertices=d["vertices"],
                faces=d["faces"],
                face_kind=kind,
                face_source=source,
                vertex_crack_face=d["vertex_crack_face"],
                corner_uv=uv,
                corner_normals=normals,
            )
        )
    return Fragments(
        fragments=fragments,
        exterior_volume=float(out["exterior_volume"]),
        crack_offset=tuple(float(x) for x in out["crack_offset"]),
        intersection_points=int(out["intersection_points"]),
    )


@dataclass(frozen=True)
class FragmentReport:
    """What :func:`validate_fragments` found."""

    problems: list[str] = field(default_factory=list)
    """Every defect, one message each (empty when valid)."""
    volumes: list[float] = field(default_factory=list)
    """Signed volume of each fragment."""
    expected_volume: float | None = None
    """E's volume, when a surface was given."""

    @property
    def ok(self) -> bool:
        """True when no problem was found."""
        return not self.problems

    @property
    def total_volume(self) -> float:
        """Sum of the fragment volumes."""
        return float(sum(self.volumes))


def validate_fragments(fragments: Fragments, surface: Surface | None = None, *, raise_on_error: bool = False) -> FragmentReport:
    """Check a fragment set: each fragment closed, edge- and vertex-manifold, consistently
    oriented, of positive volume, without zero-area triangles; the volumes summing to E's (of
    ``surface``, else ``fragments.exterior_volume`` when set) to a relative 1e-6.

    Returns a :class:`FragmentReport`; with ``raise_on_error`` an invalid set raises
    :class:`AssembleError` listing the problems.
    """
    expected = surface.volume() if surface is not None else (fragments.exterior_volume or None)
    meshes = [
        (int(f.piece), np.ascontiguousarray(f.vertices, dtype=np.float64), np.ascontiguousarray(f.faces, dtype=np.int64))
        for f in fragments
    ]
    problems = list(_core.validate_fragments(meshes, expected))
    report = FragmentReport(problems=problems, volumes=[f.volume() for f in fragments], expected_volume=expected)
    if raise_on_error and problems:
        raise AssembleError("invalid fragments: " + "; ".join(problems))
    return report
