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
from ..surface import Surface, barycentric
from .fragments import Fragment, Fragments

__all__ = ["AssembleError", "DegenerateCrackError", "FragmentReport", "Problem", "assemble", "validate_fragments"]


class AssembleError(InputError):
    """The inputs of assembly cannot be cut into valid fragments; the message says why."""


class DegenerateCrackError(AssembleError):
    """The crack keeps touching E without crossing it even translated (a near-contact: cut
    points that coincide after rounding). A crack refined with less travel usually clears it."""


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


SLIVER = 1e-10
"""A face is a sliver when twice its area, with the vertices rounded to float32 as USD stores
them, is at most this × the square of its fragment's largest extent (100 × below what
downstream tools count as zero-area, 1e-12). A flip or collapse is done only when every face
it makes is above ``FLOOR`` × the squared extent (10 × above zero-area)."""

FLOOR = 1e-11

ZERO = 1e-12
"""Twice the area, float32 vertices, over the squared extent, at or below which a face counts
as zero-area (what downstream tools, and :func:`validate_fragments`, count)."""


def _areas2(V32: np.ndarray, F: np.ndarray) -> np.ndarray:
    p = V32[F]
    return np.linalg.norm(np.cross(p[..., 1, :] - p[..., 0, :], p[..., 2, :] - p[..., 0, :]), axis=-1)


def _areas2_both(V: np.ndarray, V32: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Twice the areas, the smaller of float64 (``V``) and float32 (``V32``, the same
    vertices rounded). Rounding can lift three collinear points (cut points on one
    intersection line) off their line: such a face is zero-area in float64 though not as
    exported, so a flip or collapse must not make it (it also blocks later collapses: its
    normal is noise, so every move of its corners looks like a fold-over)."""
    return np.minimum(_areas2(V, F), _areas2(V32, F))


def _flip_slivers(V: np.ndarray, F: np.ndarray, kind: np.ndarray, source: np.ndarray) -> np.ndarray:
    """Flip away the slivers of one closed fragment (in place); returns the faces changed.

    A sliver (a, b, c) whose vertex c lies almost on its longest edge ab is replaced, with the
    face (b, a, d) across ab, by (c, a, d) and (c, d, b): no vertex moves, the surface stays
    closed and manifold (a flip that would repeat an edge is not done), and when both faces
    come from one source face the geometry is exactly the same. Only faces of one kind are
    flipped together (never across a cut curve); the new faces take the source of the larger. Slivers cut by the crack close to an E vertex or
    where two points of the cut nearly coincide are the usual ones.
    """
    V32 = V.astype(np.float32).astype(np.float64)
    ext = float(np.ptp(V, axis=0).max()) if len(V) else 0.0
    tol, floor = SLIVER * ext * ext, FLOOR * ext * ext
    area = _areas2_both(V, V32, F)
    if not (area <= tol).any():
        return np.zeros(0, dtype=np.int64)
    he = {(int(F[f, k]), int(F[f, (k + 1) % 3])): f for f in range(len(F)) for k in range(3)}
    changed: set[int] = set()
    for _ in range(8):
        bad = np.flatnonzero(_areas2_both(V, V32, F) <= tol)
        progress = False
        for f in bad.tolist():
            tri = F[f].tolist()
            if _areas2_both(V, V32, np.array(tri)) > tol:
                continue
            lengths = [np.linalg.norm(V[tri[(k + 1) % 3]] - V[tri[k]]) for k in range(3)]
            for k in np.argsort(lengths)[::-1].tolist():
                a, b, c = tri[k], tri[(k + 1) % 3], tri[(k + 2) % 3]
                g = he.get((b, a))
                if g is None or g == f or kind[g] != kind[f]:
                    continue  # across a cut curve: fracture faces keep only crack vertices
                d = next(int(x) for x in F[g] if x != a and x != b)
                if d == c or (c, d) in he or (d, c) in he:
                    continue
                new = np.array([[c, a, d], [c, d, b]])
                if (_areas2_both(V, V32, new) <= floor).any():
                    continue
                pg = V[F[g]]
                ng = np.cross(pg[1] - pg[0], pg[2] - pg[0])
                pn = V[new]
                nn = np.cross(pn[:, 1] - pn[:, 0], pn[:, 2] - pn[:, 0])
                if (nn @ ng <= 0).any():
                    continue  # would fold over
                for t in ((a, b), (b, c), (c, a)):
                    he.pop(t, None)
                for t in ((b, a), (a, d), (d, b)):
                    he.pop(t, None)
                F[f], F[g] = new[0], new[1]
                kind[f], source[f] = kind[g], source[g]
                for h in (f, g):
                    for j in range(3):
                        he[(int(F[h, j]), int(F[h, (j + 1) % 3]))] = h
                changed.update((f, g))
                progress = True
                break
        if not progress:
            break
    return np.array(sorted(changed), dtype=np.int64)


def _collapse_needles(V: np.ndarray, F: np.ndarray, kind: np.ndarray, source: np.ndarray, crack_face: np.ndarray):  # noqa: ANN202
    """Collapse the short edges of the slivers a flip cannot mend (two points of the cut a
    hair apart, such as a crack edge crossing E right beside an E vertex).

    The edge's two faces go and one end takes the other's place; the end kept is a crack
    vertex when there is one, so the copies of crack vertices in neighbouring fragments stay
    where they are (an E vertex moves by the edge's length, far below float32 resolution).
    Collapses that would pinch the surface (link condition), fold a face over or make another
    sliver are not done; an edge whose ends are both crack vertices (or neither) is tried both
    ways. Returns (V, F, kind, source, crack_face, the input faces kept, the
    kept faces whose corners moved).
    """
    V32 = V.astype(np.float32).astype(np.float64)
    ext = float(np.ptp(V, axis=0).max()) if len(V) else 0.0
    # Only faces that are (nearly) zero-area are collapsed: this moves a vertex, a flip does not.
    tol, floor = FLOOR * ext * ext, 2 * ZERO * ext * ext
    bad = np.flatnonzero(_areas2_both(V, V32, F) <= tol)
    touched = np.zeros(len(F), dtype=bool)
    if not len(bad):
        return V, F, kind, source, crack_face, np.ones(len(F), dtype=bool), touched
    F = F.copy()
    alive = np.ones(len(F), dtype=bool)
    faces_of: dict[int, set[int]] = {}
    for f, row in enumerate(F.tolist()):
        for v in row:
            faces_of.setdefault(v, set()).add(f)

    def normal(row: np.ndarray) -> np.ndarray:
        p = V[row]
        return np.cross(p[1] - p[0], p[2] - p[0])

    for _ in range(4):  # a collapse can unblock its neighbours' (link condition)
        progress = False
        for f in bad.tolist():
            if not alive[f] or _areas2_both(V, V32, F[f]) > tol:
                continue
            tri = F[f].tolist()
            lengths = [np.linalg.norm(V[tri[(k + 1) % 3]] - V[tri[k]]) for k in range(3)]
            # Shortest edge first; the end kept is the crack vertex when only one is, else
            # either (the other way round when one way would fold a face or make a sliver: a
            # tiny fracture triangle whose three corners are crack vertices on a cut curve).
            ends = []
            for k in np.argsort(lengths).tolist():
                a, b = tri[k], tri[(k + 1) % 3]
                if crack_face[a] < 0 <= crack_face[b]:
                    a, b = b, a  # keep the crack vertex, remove the other
                ends.append((a, b))
                if (crack_face[a] < 0) == (crack_face[b] < 0):
                    ends.append((b, a))
            for a, b in ends:
                shared = faces_of[a] & faces_of[b]
                if len(shared) != 2:
                    continue
                ring = lambda v: {int(x) for g in faces_of[v] for x in F[g]} - {v}  # noqa: E731
                opposite = {int(x) for g in shared for x in F[g]} - {a, b}
                if (ring(a) & ring(b)) != opposite:
                    continue
                moved = []
                for g in faces_of[b] - shared:
                    row = F[g].copy()
                    row[row == b] = a
                    # A face that already was a sliver has no normal to fold over and is no
                    # new sliver: only faces with an area are held to both rules.
                    was_sliver = _areas2_both(V, V32, F[g]) <= floor
                    if not was_sliver and (normal(row) @ normal(F[g]) <= 0 or _areas2_both(V, V32, row) <= floor):
                        break
                    moved.append((g, row))
                else:
                    for g in shared:
                        alive[g] = False
                        for v in F[g].tolist():
                            faces_of[v].discard(g)
                    for g, row in moved:
                        F[g] = row
                        faces_of[a].add(g)
                        touched[g] = True
                    faces_of[b] = set()
                    progress = True
                    break
        if not progress:
            break
        bad = np.flatnonzero(alive & (_areas2_both(V, V32, F) <= tol))
    F, kind, source, touched = F[alive], kind[alive], source[alive], touched[alive]
    used, inverse = np.unique(F, return_inverse=True)
    return V[used], inverse.reshape(-1, 3), kind, source, crack_face[used], alive, touched


def _zero_area_faces(V: np.ndarray, F: np.ndarray) -> int:
    """Faces whose area is zero as downstream tools see it: twice the area, with the vertices
    rounded to float32, at most 1e-12 × the squared largest extent of the fragment."""
    if len(F) == 0:
        return 0
    V32 = V.astype(np.float32).astype(np.float64)
    ext = float(np.ptp(V32, axis=0).max())
    return int((_areas2(V32, F) <= ZERO * ext * ext).sum())


def assemble(
    surface: Surface,
    refined: RefinedCrack,
    anim: LowresAnimation,
    *,
    crack: Crack | None = None,
    perturbation: float = 1e-5,
    max_attempts: int = 6,
    boundary_extension: float = 1e-4,
    validate: bool = True,
    check_self_intersections: bool = True,
) -> Fragments:
    """Cut ``surface`` (E) with ``refined`` and close every piece (DESIGN.md §5).

    ``anim`` supplies the low-res tets (and, through ``crack`` or :func:`extract_crack`, their
    pieces) that label the parts of E no crack reaches. A crack vertex, E vertex or edge lying
    exactly on the other mesh is handled by translating the crack by ``perturbation`` × E's
    diagonal (deterministically; ``Fragments.crack_offset`` reports it). Every crack edge on
    the cage (the open boundary of a sheet between two pieces; an edge where a sheet meets a
    slit or another sheet there, whose outer wedge has different pieces on its two sides) is
    first pushed outward, into that wedge, by ``boundary_extension`` × the diagonal, so a crack
    ending exactly on E (E given as the cage itself, or a flat side of E on a lattice plane)
    still crosses it. With ``validate`` the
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
        {"vertices": np.ascontiguousarray(refined.vertices, dtype=np.float64), "faces": np.ascontiguousarray(refined.faces, dtype=np.int64), "face_pieces": np.ascontiguousarray(pieces)},
        {"rest_positions": np.ascontiguousarray(anim.rest_positions, dtype=np.float64), "tets": np.ascontiguousarray(anim.tets, dtype=np.int64), "tet_piece": np.ascontiguousarray(crack.tet_piece, dtype=np.int64)},
        perturbation=float(perturbation),
        max_attempts=int(max_attempts),
        boundary_extension=float(boundary_extension),
        validate=bool(validate),
    )
    fragments = []
    for d in out["fragments"]:
        kind = np.array(d["face_kind"])
        source = np.array(d["face_source"])
        faces = np.array(d["faces"])
        bary = np.array(d["corner_bary"])
        changed = np.zeros(len(faces), dtype=bool)
        changed[_flip_slivers(d["vertices"], faces, kind, source)] = True
        V, faces, kind, source, crack_face, alive, touched = _collapse_needles(d["vertices"], faces, kind, source, d["vertex_crack_face"])
        bary = bary[alive]
        redo = np.flatnonzero((changed[alive] | touched) & (kind == 0))
        if len(redo):
            bary[redo] = barycentric(surface.vertices[surface.faces[source[redo]]], V[faces[redo]])
        d["vertices"], d["faces"], d["face_kind"], d["face_source"], d["vertex_crack_face"] = V, faces, kind, source, crack_face
        exterior = kind == 0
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


class Problem(str):
    """A defect's message (a ``str``) with ``code``, its kind: ``SurfaceProblem::code`` of the core
    (open, non_manifold_edge, non_manifold_vertex, inconsistent, inward, degenerate, bad_face),
    ``volume`` or ``zero_area``."""

    def __new__(cls, code: str, message: str) -> Problem:
        self = super().__new__(cls, message)
        self.code = code
        return self


@dataclass(frozen=True)
class FragmentReport:
    """What :func:`validate_fragments` found."""

    problems: list[Problem] = field(default_factory=list)
    """Every defect, one message each with its code (empty when valid)."""
    volumes: list[float] = field(default_factory=list)
    """Signed volume of each fragment."""
    expected_volume: float | None = None
    """E's volume, when a surface was given."""

    @property
    def ok(self) -> bool:
        """True when no problem was found."""
        return not self.problems

    @property
    def closed(self) -> bool:
        """True when every fragment is closed (no edge with a single face)."""
        return not any(p.code == "open" for p in self.problems)

    @property
    def manifold(self) -> bool:
        """True when every fragment is edge- and vertex-manifold."""
        return not any(p.code in ("non_manifold_edge", "non_manifold_vertex") for p in self.problems)

    @property
    def total_volume(self) -> float:
        """Sum of the fragment volumes."""
        return float(sum(self.volumes))


def validate_fragments(fragments: Fragments, surface: Surface | None = None, *, raise_on_error: bool = False) -> FragmentReport:
    """Check a fragment set: each fragment closed, edge- and vertex-manifold, consistently
    oriented, of positive volume, without zero-area triangles (also as exported: vertices in
    float32, twice the area at most 1e-12 × the fragment's squared extent); the volumes summing to E's (of
    ``surface``, else ``fragments.exterior_volume`` when set) to a relative 1e-6.

    Returns a :class:`FragmentReport`; with ``raise_on_error`` an invalid set raises
    :class:`AssembleError` listing the problems.
    """
    expected = surface.volume() if surface is not None else (fragments.exterior_volume or None)
    meshes = [
        (int(f.piece), np.ascontiguousarray(f.vertices, dtype=np.float64), np.ascontiguousarray(f.faces, dtype=np.int64))
        for f in fragments
    ]
    problems = [Problem(code, message) for code, message in _core.validate_fragments(meshes, expected)]
    for i, (piece, V, F) in enumerate(meshes):
        zero = _zero_area_faces(V, F)
        if zero:
            problems.append(Problem("zero_area", f"fragment {i} (piece {piece}): {zero} zero-area face(s) (as exported in float32)"))
    report = FragmentReport(problems=problems, volumes=[f.volume() for f in fragments], expected_volume=expected)
    if raise_on_error and problems:
        raise AssembleError("invalid fragments: " + "; ".join(problems))
    return report
