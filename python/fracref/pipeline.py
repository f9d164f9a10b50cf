"""The whole pipeline in one call: stages ①–⑦ of DESIGN.md, timed, validated, reported.

:func:`refine` is what ``fracref refine`` runs. Each stage stays callable on its own
(``fracref.lowres.extract_crack``, ``fracref.field``, ``fracref.refine.refine_crack``,
``fracref.assemble.assemble``, ``fracref.rig.bind``, ``fracref.export``).
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import _core
from .assemble import Fragments
from .config import Settings
from .errors import InputError
from .lowres import Crack, LowresAnimation, extract_crack, load_animation
from .refine import RefinedCrack
from .surface import Surface, load_surface

__all__ = ["STAGES", "Result", "refine", "cage_surface"]

STAGES = ("extract", "field", "refine", "assemble", "bind", "animate", "export")
"""The stages, in order, as they appear in the report."""

Progress = Callable[[str, str], None]
"""``progress(stage, message)``: called when a stage starts (message "") and ends (its summary)."""


@dataclass
class Result:
    """Everything :func:`refine` made."""

    anim: LowresAnimation
    surface: Surface
    crack: Crack
    refined: RefinedCrack
    fragments: Fragments
    rig: Any
    report: dict[str, Any]
    outputs: dict[str, Path] = field(default_factory=dict)


class _Stages:
    """Times each stage and tells ``progress``."""

    def __init__(self, progress: Progress | None):
        self.seconds: dict[str, float] = {}
        self.progress = progress

    @contextmanager
    def __call__(self, name: str) -> Iterator[dict[str, str]]:
        note = {"summary": ""}
        if self.progress:
            self.progress(name, "")
        start = time.perf_counter()
        yield note
        self.seconds[name] = time.perf_counter() - start
        if self.progress:
            self.progress(name, note["summary"])


CAGE_INSET = 0.01
"""How far the default E lies inside the tet boundary, as a fraction of its mean edge length."""


def cage_surface(anim: LowresAnimation, *, inset: float = 0.0) -> Surface:
    """The boundary of the intact low-res tet mesh at rest, as a closed surface (the default E).

    With ``inset`` > 0 every vertex moves inward along its area-weighted normal by ``inset`` ×
    the mean edge length. :func:`refine` uses :data:`CAGE_INSET`: the refined crack's boundary
    slides on the tet boundary itself, and an E exactly there is only grazed by it (straight
    crack edges between boundary vertices cut chords inside E at convex creases, so assembly
    finds pieces that leak into each other); a slightly smaller E is crossed cleanly.
    """
    rv = _core.rest_vertices(anim.rest_positions, anim.node_origin)
    tets = rv[anim.tets]  # intact topology: twins merged
    local = np.array([[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]])
    faces = tets[:, local].reshape(-1, 3)
    _, inverse, counts = np.unique(np.sort(faces, axis=1), axis=0, return_inverse=True, return_counts=True)
    boundary = faces[counts[inverse.reshape(-1)] == 1]
    used, compact = np.unique(boundary, return_inverse=True)
    V, F = anim.rest_positions[used], compact.reshape(-1, 3)
    if inset > 0 and len(F):
        V = _inset(V, F, inset)
    return Surface.from_arrays(V, F, name="the low-res tet boundary")


def _inset(V: np.ndarray, F: np.ndarray, inset: float) -> np.ndarray:
    """Every vertex moved inward along its area-weighted normal by ``inset`` × the mean edge."""
    c = V[F]
    normal = np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0])  # length: twice the area
    vn = np.zeros_like(V)
    for k in range(3):
        np.add.at(vn, F[:, k], normal)
    vn /= np.maximum(np.linalg.norm(vn, axis=1, keepdims=True), 1e-300)
    edge = float(np.linalg.norm(c - np.roll(c, 1, axis=1), axis=2).mean())
    return V - (inset * edge) * vn


def _is_cage(anim: LowresAnimation, surface: Surface) -> bool:
    """Whether every vertex of ``surface`` is a vertex of the tet boundary at rest and the two
    have as many vertices: E given as the tet mesh's own boundary (``--surface shot.msh``)."""
    from scipy.spatial import cKDTree

    cage = cage_surface(anim)
    if len(cage.vertices) != len(surface.vertices) or len(cage.vertices) == 0:
        return False
    size = float(np.linalg.norm(np.ptp(cage.vertices, axis=0)))
    gap = cKDTree(cage.vertices).query(surface.vertices)[0]
    return bool(gap.max() <= 1e-9 * size)


def _fit_check(anim: LowresAnimation, surface: Surface) -> None:
    """E must lie in the low-res rest pose: say how far off it is when it does not."""
    lo, hi = anim.rest_positions.min(axis=0), anim.rest_positions.max(axis=0)
    size = float(np.linalg.norm(hi - lo))
    slo, shi = surface.bounds()
    outside = np.maximum(np.maximum(lo - slo, shi - hi), 0.0)
    off = float(outside.max())
    if off > 0.05 * size:
        raise InputError(
            f"{surface.name}: does not fit the animation's rest pose: its bounding box sticks out of the "
            f"low-res rest pose by {off:.4g} ({100 * off / size:.1f}% of the object's size); "
            "give the surface in the same material space (units, origin) as the simulation"
        )


def _strength_field(settings: Settings, crack: Crack):  # noqa: ANN202
    """The strength field of ``settings``; unset values (0) mean the library's defaults: the
    preset's own s_min, and its ``feature_scale`` × ℓ (:data:`fracref.field.DEFAULTS`, the core's
    preset table)."""
    from . import field as fieldmod
    from .field.separation import mean_edge_length

    s = settings.strength
    s_min = s.s_min if s.s_min > 0 else None
    if Path(s.preset).suffix.lower() in (".npy", ".nrrd", ".nhdr"):
        return fieldmod.load_volume(s.preset, s_min=s_min)
    if s.preset == "uniform":
        return fieldmod.preset("uniform")
    scale = s.scale or (fieldmod.DEFAULTS[s.preset]["feature_scale"] * mean_edge_length(crack) if len(crack.faces) else None)
    return fieldmod.preset(s.preset, scale=scale, s_min=s_min, contrast=s.contrast, seed=s.seed)


def _crack_inside(surface: Surface, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F,) whether each crack face's centroid lies inside E."""
    centroids = np.ascontiguousarray(vertices[faces].mean(axis=1))
    return np.asarray(_core.surface_contains(surface.vertices, surface.faces, centroids))


def mean_strength(strength, surface: Surface, vertices: np.ndarray, faces: np.ndarray) -> float | None:  # noqa: ANN001
    """Area-weighted mean strength s over the crack faces inside E (None when none is)."""
    if len(faces) == 0:
        return None
    p = vertices[faces]
    area = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
    inside = _crack_inside(surface, vertices, faces)
    w = area * inside
    if w.sum() <= 0:
        return None
    s = np.asarray(strength.strength(np.ascontiguousarray(p.mean(axis=1))))
    return float((s * w).sum() / w.sum())


def _schedule(crack: Crack, surface: Surface, settings: Settings) -> tuple[float, int]:
    """The target edge and the number of rounds refinement uses (resolved from 0 = automatic):
    the one definition of ``fracref refine``'s refinement policy (the core's defaults are per
    call, this sizes them to the vertex budget and E).

    Refinement splits edges coarse to fine (round r down to 3 × target × 2^(rounds − 1 − r)), and
    the flow travels far only on the coarse rounds: each step moves a vertex at most a quarter
    of its shortest edge. The target edge (automatic: 1/8 of the mean low-res edge ℓ) is made
    fine enough for the splits to reach the vertex budget, from the crack's area (faces outside
    E count at the coarse factor's resolution); every halving below ℓ/8 adds a round, so the
    first three rounds still flow on the low-res crack whatever the budget.
    """
    from .field.separation import mean_edge_length

    r = settings.refine
    ell = mean_edge_length(crack)
    target = r.target_edge
    if target <= 0.0:
        p = crack.vertices[crack.faces]
        area = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
        inside = _crack_inside(surface, crack.vertices, crack.faces)
        effective = float(area[inside].sum() + area[~inside].sum() / 16.0)
        # Split edges end between 1.5 and 3 targets (about 2.2 on average), and a triangle mesh
        # of edge m has about 1.15 area / m² vertices; aim 20 % finer so the budget is reached.
        needed = 0.8 * np.sqrt(1.15 * effective / max(r.vertex_budget, 1)) / 2.2
        target = min(ell / 8.0, needed) if needed > 0 else ell / 8.0
    rounds = r.iterations
    if rounds <= 0:
        rounds = _core.defaults()["refine"]["iterations"] + max(0, int(np.ceil(np.log2(ell / 8.0 / target) - 1e-9)))
    return target, rounds


def _copies(fragments: Fragments) -> tuple[np.ndarray, np.ndarray]:
    """Pairs (i, j) of output vertices (global rows) at the same material position in different
    fragments: the two copies of a crack vertex."""
    rows, keys = [], []
    offset = 0
    for frag in fragments:
        on_crack = np.flatnonzero(np.asarray(frag.vertex_crack_face) >= 0)
        rows.append(on_crack + offset)
        keys.append(frag.vertices[on_crack])
        offset += len(frag.vertices)
    if not rows or sum(len(r) for r in rows) == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    rows_all = np.concatenate(rows)
    keys_all = np.concatenate(keys)
    _, group = np.unique(keys_all, axis=0, return_inverse=True)
    group = group.reshape(-1)
    order = np.argsort(group, kind="stable")
    g, r = group[order], rows_all[order]
    first = np.r_[True, g[1:] != g[:-1]]
    leader = r[np.maximum.accumulate(np.where(first, np.arange(len(g)), 0))]
    keep = ~first
    return leader[keep], r[keep]


def refine(
    lowres: str | os.PathLike[str] | LowresAnimation,
    *,
    surface: str | os.PathLike[str] | Surface | None = None,
    settings: Settings | None = None,
    progress: Progress | None = None,
    repair: bool = False,
) -> Result:
    """Run stages ①–⑦ on a low-res animation and return everything, with a report.

    ``surface`` is the exterior (render) mesh E in the animation's material space (default: the
    low-res tet boundary). ``settings`` holds every knob (:class:`fracref.config.Settings`);
    outputs named in ``settings.output`` are written atomically. E must be closed, manifold,
    outward and free of self-intersections, checked before any work; with ``repair`` its
    defects are repaired first (:meth:`fracref.surface.Surface.repair`; the same repair as
    ``fracref.sim.simulate(..., repair=True)``, so the two agree), and ``report["surface"]``
    says what was done.
    """
    from .assemble import DegenerateCrackError, assemble, validate_fragments
    from .export import MaterialOptions, write_fragments, write_sequence, write_usd
    from .export.usd import check_material_paths, parse_color
    from .field import separation_field
    from .refine import RefineStats, crack_intersections, refine_crack
    from .rig import bind

    settings = settings or Settings()
    stage = _Stages(progress)
    total_start = time.perf_counter()
    anim = lowres if isinstance(lowres, LowresAnimation) else load_animation(lowres)
    if surface is None:
        E = cage_surface(anim, inset=CAGE_INSET).validate()
    elif isinstance(surface, Surface):
        E = (surface.repair() if repair else surface.outward()).validate(self_intersections=True)
    else:
        E = load_surface(surface, repair=repair, self_intersections=True)
    _fit_check(anim, E)
    if surface is not None and _is_cage(anim, E):
        # The crack's boundary slides on the tet boundary: an E exactly there is only grazed by
        # it, so it is moved inside as the default E is (see cage_surface).
        E = dataclasses.replace(
            E,
            vertices=_inset(E.vertices, E.faces, CAGE_INSET),
            notes=E.notes + (f"{E.name}: is the low-res tet boundary itself; moved {CAGE_INSET:g} of a mean edge inward, as the default E is",),
        ).validate()
    out = settings.output
    from .atomic import check_folder, check_writable

    if out.usd:  # before any work: a folder that cannot take the output is refused now
        check_writable(out.usd)
    for key in ("obj_seq", "ply_seq", "fragments"):
        if getattr(out, key):
            check_folder(getattr(out, key))

    materials = MaterialOptions.from_surface(
        E,
        exterior_color=parse_color(out.exterior_color, "[output] exterior_color"),
        fracture_color=parse_color(out.fracture_color, "[output] fracture_color"),
        exterior=out.material_exterior,
        fracture=out.material_fracture,
    )
    check_material_paths(materials)

    with stage("extract") as note:
        crack = extract_crack(anim)
        note["summary"] = f"{crack.piece_count} pieces, {len(crack.faces)} crack faces"
    if len(crack.faces) == 0:
        # Nothing broke: E is animated whole, as one fragment; there is no crack to refine.
        strength, refined, retried = None, RefinedCrack.unrefined(anim), []
        refine_stats = RefineStats(**{f.name: () if f.name == "energies" else 0 for f in dataclasses.fields(RefineStats)})
        rounds = sweeps = 0
        E = dataclasses.replace(E, notes=E.notes + ("the animation never breaks: the surface is one fragment, with no crack to refine",))
        with stage("assemble") as note:
            fragments = assemble(E, refined, anim, crack=crack, check_self_intersections=surface is None)
            note["summary"] = f"{len(fragments)} fragment (nothing broke)"
    else:
        with stage("field") as note:
            strength = _strength_field(settings, crack)
            psi = separation_field(strength, crack, width=settings.field.band_width or None, surface=E)
            note["summary"] = f"{settings.strength.preset} strength, stress proxy"
        r = settings.refine
        target_edge, rounds = _schedule(crack, E, settings)
        sweeps, retried = r.travel_sweeps, []
        while True:
            with stage("refine") as note:
                refined, refine_stats = refine_crack(
                    anim,
                    psi,
                    surface=E,
                    target_edge=target_edge,
                    vertex_budget=r.vertex_budget,
                    iterations=rounds,
                    travel_sweeps=sweeps,
                    candidates=r.candidates,
                    seed=r.seed,
                    return_stats=True,
                )
                note["summary"] = f"{len(refined.vertices):,} crack vertices"
            try:
                with stage("assemble") as note:
                    fragments = assemble(E, refined, anim, crack=crack, check_self_intersections=surface is None)
                    note["summary"] = f"{len(fragments)} fragments, {fragments.vertex_count:,} vertices"
                break
            except DegenerateCrackError:
                # A near-contact the travelled crack made: travel less, as far as not at all.
                if sweeps == 0:
                    raise
                retried.append(sweeps)
                sweeps //= 2
    with stage("bind") as note:
        rig = bind(fragments, refined, crack, anim)
    with stage("animate") as note:
        a, b = _copies(fragments)
        switch = rig.switch_time
        gap = 0.0
        for _, t, x in rig.frames(anim):
            closed = (switch[a] > t) & (switch[b] > t)
            if closed.any():
                gap = max(gap, float(np.linalg.norm(x[a[closed]] - x[b[closed]], axis=1).max()))
        note["summary"] = f"{anim.frame_count} frames"
    with stage("export") as note:
        outputs: dict[str, Path] = {}
        if out.usd:
            outputs["usd"] = write_usd(out.usd, fragments, rig, anim, up_axis=out.up_axis or None, meters_per_unit=out.meters_per_unit or None, materials=materials)
        if out.obj_seq:
            outputs["obj_seq"] = write_sequence(out.obj_seq, fragments, rig, anim, format="obj")
        if out.ply_seq:
            outputs["ply_seq"] = write_sequence(out.ply_seq, fragments, rig, anim, format="ply")
        if out.fragments:
            outputs["fragments"] = write_fragments(out.fragments, fragments, rig=rig, anim=anim, materials=materials, up_axis=out.up_axis or None, meters_per_unit=out.meters_per_unit or None)
        note["summary"] = ", ".join(str(p) for p in outputs.values()) or "nothing requested"

    check = validate_fragments(fragments, E)
    report = {
        "stages": {name: stage.seconds.get(name, 0.0) for name in STAGES},
        "total_seconds": time.perf_counter() - total_start,
        "fragments": len(fragments),
        "output_vertices": fragments.vertex_count,
        "output_faces": fragments.face_count,
        "crack_vertices": int(len(refined.vertices)),
        "lowres": {"nodes": anim.node_count, "tets": anim.tet_count, "frames": anim.frame_count, "pieces": crack.piece_count},
        "refine": {
            "flow_seconds": refine_stats.flow_seconds,
            "remesh_seconds": refine_stats.remesh_seconds,
            "guard_seconds": refine_stats.guard_seconds,
            "target_edge": refine_stats.target_edge,
            "rounds": rounds,
            "travel_sweeps": sweeps,
            "travel_retried_from": retried,
        },
        "validation": {
            "all_closed": check.closed,
            "all_manifold": check.manifold,
            "problems": [str(p) for p in check.problems],
            "volume_relative_error": abs(check.total_volume - check.expected_volume) / abs(check.expected_volume),
            "max_gap_before_fracture": gap,
            "crack_intersecting_pairs": len(crack_intersections(refined.vertices, refined.faces)),
        },
        "mean_strength": {
            "lowres": None if strength is None else mean_strength(strength, E, crack.vertices, crack.faces),
            "refined": None if strength is None else mean_strength(strength, E, refined.vertices, refined.faces),
        },
        "surface": {
            "name": E.name,
            "notes": list(E.notes),
            "fill_faces": 0 if E.fill is None else int(E.fill.sum()),
        },
        "settings": settings.as_dict(),
        "outputs": {k: str(v) for k, v in outputs.items()},
    }
    return Result(anim, E, crack, refined, fragments, rig, report, outputs)
