"""The built-in fracture simulator: materials, scenarios, and :func:`simulate`.

The solver and the scenarios are Rust (``fracref_core::sim``: XPBD with corotated constraints,
fracture along tet faces by node duplication; ``Scene::drop`` etc. place the object, its ground,
colliders and gripped nodes); this module checks the arguments, meshes the source and turns the
result into a :class:`~fracref.lowres.LowresAnimation`. Units are SI (metres, seconds,
kilograms); y is up and the ground is the plane ``y = 0`` under the object's cage.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import _core
from ..errors import InputError
from ..lowres import LowresAnimation
from ..surface import Surface, load_surface
from .mesh import TET_SUFFIXES, load_tetmesh, tetmesh

__all__ = ["Material", "MATERIALS", "SCENARIOS", "DEFAULT_MATERIAL", "SCENARIO_PARAMS", "simulate", "interior_faces"]

_SIM = _core.defaults()["sim"]  # SimOptions::default(): the one definition of these defaults


@dataclass(frozen=True)
class Material:
    """Material parameters (SI). See ``fracref_core::sim::Material`` for each field."""

    density: float
    """kg/m³."""
    youngs: float
    """Young's modulus, Pa."""
    poisson: float
    """Poisson's ratio, in [0, 0.49)."""
    strength: float
    """Tensile strength, Pa (``inf``: unbreakable)."""
    strength_jitter: float
    """Relative random variation of the per-face strength, in [0, 1)."""
    damping: float
    """Stiffness-proportional damping time, s."""
    yield_strain: float
    """Deviatoric log strain where plastic flow starts (``inf``: elastic)."""
    plastic_rate: float
    """Fraction of the excess strain that flows per substep, in (0, 1]."""
    friction: float
    """Coulomb friction against the ground, the colliders and other pieces."""
    crack_stretch: float = np.inf
    """Stretch along a face's normal at which it separates whatever the stress (``inf``: never);
    for the elastic presets the most an element stretches before it breaks."""
    max_stretch: float = np.inf
    """Most an edge may grow by plastic flow, over its rest length (``inf``: unbounded)."""

    def replace(self, **changes: float) -> Material:
        """A copy with some parameters changed."""
        return dataclasses.replace(self, **changes)


MATERIALS: dict[str, Material] = {name: Material(**m) for name, m in _core.defaults()["materials"].items()}
"""The presets: Rust's ``Material::brittle()``, ``wood()``, ``jello()``, ``clay()``."""

SCENARIOS = ("drop", "smash", "tear", "bend", "squash")
"""drop: fall onto the ground. smash: a sphere hits the object resting on the ground. tear:
both ends are gripped and pulled apart. bend: one end is held, the other pushed down. squash: a
plate presses the object onto the ground, then lifts."""

DEFAULT_MATERIAL = {"drop": "brittle", "smash": "brittle", "tear": "jello", "bend": "wood", "squash": "clay"}
"""The material each scenario uses unless told otherwise (the paper's four examples)."""

SCENARIO_PARAMS: dict[str, dict[str, float | None]] = {
    "drop": {"height": 1.0, "tilt": 20.0},
    "smash": {"speed": 8.0, "radius": None, "impact_time": 0.1},
    "tear": {"pull_speed": 0.5, "grip": 0.2},
    "bend": {"push_speed": 0.3, "grip": 0.15, "grain": 3.0},
    "squash": {"squash_speed": None, "squash": 0.6, "release": None},
}
"""Scenario parameters and their defaults (``None``: derived from the object's size or the
duration). drop: ``height`` of the lowest point (m), ``tilt`` about z (degrees). smash:
projectile ``speed`` (m/s) along −x, ``radius`` (default 0.3 × the object's size),
``impact_time`` (s); the frictionless projectile vanishes once it has passed through. tear: ``pull_speed`` of each gripped end (m/s), ``grip`` (fraction of the
length held at each end). bend: ``push_speed`` of the free end (m/s, downward), ``grip``,
``grain`` (how much weaker faces along the fibres are than faces across them; the fibres run
along the branch's long axis, so the crack splinters along them).
squash: plate ``squash_speed`` (m/s; default: press by ``squash`` × the height by ``release``),
``release`` time (s; default 0.7 × the duration)."""


def interior_faces(tets: np.ndarray, node_count: int) -> tuple[np.ndarray, np.ndarray]:
    """The interior faces of a tet mesh in the simulator's order: ``(tet_pairs (K, 2), nodes
    (K, 3))``. A per-face ``strength`` array follows this order."""
    return _core.interior_faces(np.ascontiguousarray(tets, dtype=np.int64), int(node_count))


def _face_strength(strength: Any, V: np.ndarray, T: np.ndarray) -> np.ndarray | None:
    """Per-face strength multipliers from a per-face array, a per-node array, a field with a
    ``strength(points)`` method (such as :class:`fracref._core.Field`), or a callable."""
    if strength is None:
        return None
    _, nodes = interior_faces(T, len(V))
    centroids = np.ascontiguousarray(V[nodes].mean(axis=1))
    if hasattr(strength, "strength"):
        values = np.asarray(strength.strength(centroids), dtype=np.float64)
    elif callable(strength):
        values = np.asarray(strength(centroids), dtype=np.float64)
    else:
        arr = np.asarray(strength, dtype=np.float64)
        if arr.ndim == 1 and len(arr) == len(nodes):
            values = arr
        elif arr.ndim == 1 and len(arr) == len(V):
            values = arr[nodes].mean(axis=1)
        else:
            raise InputError(
                f"strength has shape {arr.shape}; give one value per interior face ({len(nodes)}) "
                f"or per node ({len(V)}), a field, or a callable of points"
            )
    values = values.reshape(-1)
    if len(values) != len(nodes):
        raise InputError(f"strength gave {len(values)} values for {len(nodes)} faces")
    if not (np.all(np.isfinite(values) | (values == np.inf)) and np.all(values > 0)):
        bad = int(np.argmax(~(values > 0)))
        raise InputError(f"strength at face {bad} is {values[bad]}; strengths must be positive")
    return np.ascontiguousarray(values)


def _source(source: Any, tets: int | None, repair: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray, str, tuple[str, ...]]:
    """(V, T, inside_fraction, name, surface notes) from a surface, a path, ``builtin:NAME`` or (V, T)."""
    if isinstance(source, Surface):
        surface = (source.repair() if repair else source.outward()).validate(self_intersections=True)
        V, T, frac = tetmesh(surface, tets=tets)
        return V, T, frac, source.name, surface.notes
    if isinstance(source, tuple) and len(source) in (2, 3):
        V = np.ascontiguousarray(source[0], dtype=np.float64)
        T = np.ascontiguousarray(source[1], dtype=np.int64)
        frac = np.ascontiguousarray(source[2] if len(source) == 3 else np.ones(len(T)), dtype=np.float64)
        return V, T, frac, "tet mesh", ()
    if isinstance(source, (str, os.PathLike)):
        text = os.fspath(source)
        if Path(text).suffix.lower() in TET_SUFFIXES:
            V, T, frac = load_tetmesh(text)
            return V, T, frac, text, ()
        surface = load_surface(text, repair=repair, self_intersections=True)
        V, T, frac = tetmesh(surface, tets=tets)
        return V, T, frac, text, surface.notes
    raise InputError(f"cannot simulate a {type(source).__name__}; give a Surface, a path or builtin:NAME, or (V, T)")


def simulate(
    source: Any,
    *,
    scenario: str = "drop",
    material: str | Material | None = None,
    tets: int | None = 3000,
    duration: float = _SIM["duration"],
    fps: float = _SIM["fps"],
    seed: int = _SIM["seed"],
    substeps: int | None = None,
    iterations: int = _SIM["iterations"],
    size: float | None = None,
    strength: Any = None,
    min_piece: float = _SIM["min_piece"],
    heal_slits: float | None = None,
    progress: Callable[[int, int], object] | None = None,
    repair: bool = False,
    **params: Any,
) -> LowresAnimation:
    """Simulate ``source`` breaking and return the validated low-res animation.

    ``source``: a :class:`~fracref.surface.Surface`, a surface path or ``builtin:NAME`` (meshed
    by the lattice with about ``tets`` tets), a tet mesh file (``.msh``, ``.mesh``, ``.vtu``), or
    ``(V, T[, inside_fraction])`` arrays. ``material``: a preset name of :data:`MATERIALS`, a
    :class:`Material`, or None for the scenario's default (:data:`DEFAULT_MATERIAL`).
    ``substeps`` per frame default to about 1200 per second. ``strength``: an optional
    per-face or per-node strength multiplier array, a field with ``strength(points)``, or a
    callable of rest points (uniform when None). ``min_piece``: nothing smaller than this fraction of the
    object's volume (and never fewer than a few tets) breaks off. ``heal_slits``: partial cracks
    (slits) whose sides never move apart by more than this fraction of the mean edge are closed
    again afterwards (None: the core's default; 0 keeps them all). ``params``: the scenario's parameters
    (:data:`SCENARIO_PARAMS`). ``progress(done, total)`` is called after every frame.

    ``size``: simulate as if the object's bounding-box diagonal were this many metres. By
    default the mesh's units are metres when that makes it 5 cm to 3 m across, else the object
    is simulated at 0.4 m (a 150-unit bunny in millimetres behaves like a 0.4 m one). Rest
    positions and frames stay in the mesh's units either way, so the animation matches the
    exterior surface E.

    A surface must be closed, manifold and free of self-intersections (checked before any
    work); with ``repair`` its defects are repaired first, the same way ``fracref refine
    --repair`` repairs E (:meth:`fracref.surface.Surface.repair`), and ``meta["surface_notes"]``
    says what was done.

    Raises :class:`~fracref.errors.InputError` for bad input or unstable parameters.
    """
    if scenario not in SCENARIOS:
        raise InputError(f"unknown scenario {scenario!r}; choose one of {', '.join(SCENARIOS)}")
    known = SCENARIO_PARAMS[scenario]
    unknown = sorted(set(params) - set(known))
    if unknown:
        raise InputError(f"scenario {scenario} has no parameter {unknown[0]!r}; it takes {', '.join(known)}")
    merged = {**known, **{k: v for k, v in params.items() if v is not None}}
    if material is None:
        material = DEFAULT_MATERIAL[scenario]
    if isinstance(material, str):
        if material not in MATERIALS:
            raise InputError(f"unknown material {material!r}; choose one of {', '.join(MATERIALS)}")
        mat = MATERIALS[material]
        material_name = material
    else:
        mat, material_name = material, "custom"
    for name, value in (("duration", duration), ("fps", fps)):
        if not (np.isfinite(value) and value > 0):
            raise InputError(f"{name} = {value} must be positive")
    if substeps is None:
        substeps = max(1, int(np.ceil(1200.0 / fps)))
    if substeps < 1 or iterations < 1:
        raise InputError("substeps and iterations must be at least 1")
    if not (np.isfinite(min_piece) and 0 <= min_piece < 0.5):
        raise InputError(f"min_piece = {min_piece} must be a fraction of the object's volume in [0, 0.5)")
    if heal_slits is not None and not (np.isfinite(heal_slits) and heal_slits >= 0):
        raise InputError(f"heal_slits = {heal_slits} must be a fraction of the mean edge, 0 or more")
    if not (0 <= int(seed) < 2**64):
        raise InputError(f"seed = {seed} must be a non-negative integer below 2**64")
    V, T, frac, name, notes = _source(source, tets, repair)
    diag = float(np.linalg.norm(V.max(0) - V.min(0)))
    if size is not None:
        if not (np.isfinite(size) and size > 0):
            raise InputError(f"size = {size} must be a positive length in metres")
        scale = float(size) / diag
    else:
        scale = 1.0 if 0.05 <= diag <= 3.0 else 0.4 / diag
    body = _core.Body(V, T, frac, face_strength=_face_strength(strength, V, T), meters_per_unit=scale)
    timed = {"duration": float(duration)} if scenario in ("bend", "squash") else {}
    scene = getattr(_core.Scene, scenario)(body, **merged, **timed)  # fracref_core::sim::Scene::drop etc.
    out = _core.simulate(
        scene, mat, duration=float(duration), fps=float(fps), substeps=int(substeps), iterations=int(iterations),
        seed=int(seed), min_piece=float(min_piece), heal_slits=heal_slits, progress=progress,
    )
    meta = {
        "fps": float(fps),
        # The keys the USD export reads: gravity is along -y, and one mesh unit is
        # `meters_per_unit` simulated metres.
        "up_axis": "Y",
        "source": f"fracref simulate ({name})",
        "scenario": scenario,
        "material": material_name,
        "material_parameters": {k: float(v) for k, v in dataclasses.asdict(mat).items()},
        "scenario_parameters": {k: (None if v is None else float(v)) for k, v in merged.items()},
        "seed": int(seed),
        "min_piece": float(min_piece),
        "meters_per_unit": scale,
        "substeps_per_frame": int(substeps),
        "pieces": int(out["pieces"]),
        "separated_faces": int(out["separated_faces"]),
        "healed_faces": int(out["healed_faces"]),
    }
    if notes:
        meta["surface_notes"] = list(notes)
    anim = LowresAnimation.from_arrays(
        V[out["node_origin"]],
        out["tets"],
        out["times"],
        out["frames"] / scale if scale != 1.0 else out["frames"],
        crack_tets=out["crack_tets"],
        crack_times=out["crack_times"],
        node_origin=out["node_origin"],
        meta=meta,
    )
    return anim.validate()
