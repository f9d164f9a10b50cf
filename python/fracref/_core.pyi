# Typed signatures of the native module `fracref._core` (crates/fracref-py).
# tests/test_core_stub.py keeps this file and the module in step.
from collections.abc import Callable
import os
from typing import Any

import numpy as np
import numpy.typing as npt

from .export.normals import NormalMotion
from .rig import Rig as _Rig
from .sim import Material

__version__: str

F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]
# Grouped inputs by key (crates/fracref-py/src/convert.rs): a crack {vertices, faces, face_pieces,
# face_times}, a low-res mesh {rest_positions, tets, tet_piece}, bind points {positions, piece, crack_face}.
Arrays = dict[str, F64 | I64]

def defaults() -> dict[str, dict[str, Any]]: ...
def reference_kernel_seconds(iterations: int | None = None) -> float: ...
def cancel_request() -> None: ...
def cancel_reset() -> None: ...
def cancel_requested() -> bool: ...
def duplicate_nodes(tets: I64, rest_vertex: I64, separated_pairs: I64) -> tuple[I64, I64]: ...
def rest_vertices(rest_positions: F64, node_origin: I64 | None = None) -> I64: ...
def bind(lowres: Arrays, crack: Arrays, points: Arrays) -> dict[str, Any]: ...
def surface_problems(vertices: F64, faces: I64) -> list[str]: ...
def surface_volume(vertices: F64, faces: I64) -> float: ...
def surface_contains(vertices: F64, faces: I64, points_in: F64) -> npt.NDArray[np.bool_]: ...
def self_intersections(vertices: F64, faces: I64) -> I64: ...
def lattice_tetmesh(
    vertices: F64, faces: I64, *, tets: int | None = None, cell: float | None = None
) -> tuple[F64, I64, F64, float]: ...
def interior_faces(tets: I64, node_count: int) -> tuple[I64, I64]: ...
def simulate(
    scene: Scene, material: Material, *, duration: float | None = None, fps: float | None = None,
    substeps: int | None = None, iterations: int | None = None, seed: int | None = None,
    max_separations: int | None = None, min_piece: float | None = None, heal_slits: float | None = None,
    progress: Callable[[int, int], object] | None = None,
) -> dict[str, Any]: ...
def refine_crack(
    animation: Animation,
    field: Field,
    surface_vertices: F64 | None = None,
    surface_faces: I64 | None = None,
    *,
    target_edge: float | None = None,
    max_edge: float | None = None,
    coarse_factor: float | None = None,
    vertex_budget: int | None = None,
    iterations: int | None = None,
    flow_steps: int | None = None,
    travel_sweeps: int | None = None,
    candidates: int | None = None,
    resolve_tolerance: float | None = None,
    cage_margin: float | None = None,
    seed: int | None = None,
    check_invariants: bool | None = None,
) -> tuple[dict[str, Any], dict[str, Any]]: ...
def assemble(
    vertices: F64,
    faces: I64,
    crack: Arrays,
    lowres: Arrays,
    *,
    perturbation: float = 1e-9,
    max_attempts: int = 6,
    boundary_extension: float = 1e-7,
    validate: bool = True,
) -> dict[str, Any]: ...
def validate_fragments(meshes: list[tuple[int, F64, I64]], exterior_volume: float | None = None) -> list[tuple[str, str]]: ...

class Body:
    """The object of a scenario (fracref_core::sim::Body): a tet mesh in its own units."""

    def __init__(
        self, rest: F64, tets: I64, inside_fraction: F64, *, face_strength: F64 | None = None, meters_per_unit: float = 1.0
    ) -> None: ...

class Scene:
    """A scenario's scene (fracref_core::sim::Scene): the body placed, with its ground, colliders, grips."""

    @staticmethod
    def drop(body: Body, *, height: float, tilt: float) -> Scene: ...
    @staticmethod
    def smash(body: Body, *, speed: float, radius: float | None = None, impact_time: float) -> Scene: ...
    @staticmethod
    def tear(body: Body, *, pull_speed: float, grip: float) -> Scene: ...
    @staticmethod
    def bend(body: Body, *, push_speed: float, grip: float, grain: float, duration: float) -> Scene: ...
    @staticmethod
    def squash(body: Body, *, squash_speed: float | None = None, squash: float, release: float | None = None, duration: float) -> Scene: ...

class Field:
    """A separation field ψ sampled in Rust (see crates/fracref-py/src/field.rs)."""

    @staticmethod
    def uniform(strength: float) -> Field: ...
    @staticmethod
    def preset(
        name: str,
        *,
        scale: float | None = None,
        s_min: float | None = None,
        contrast: float | None = None,
        seed: int | None = None,
        axis: list[float] | None = None,
        center: list[float] | None = None,
        strength: float | None = None,
    ) -> Field: ...
    @staticmethod
    def volume(
        values: npt.NDArray[np.float64],
        origin: list[float],
        spacing: list[float],
        value_range: tuple[float, float],
        s_min: float,
        *,
        invert: bool = False,
        outside: float | None = None,
    ) -> Field: ...
    @staticmethod
    def voxelized(
        vertices: F64, faces: I64, inside: float, outside: float, width: float, *, voxel: float | None = None
    ) -> Field: ...
    @staticmethod
    def combine(fields: list[Field], op: str, weights: list[float] | None = None) -> Field: ...
    def with_stress(
        self,
        crack_vertices: F64,
        crack_faces: I64,
        *,
        width: float | None = None,
        narrow_band: bool = True,
        band_radius: float | None = None,
        voxel: float | None = None,
        eager_band: bool = False,
        surface_vertices: F64 | None = None,
        surface_faces: I64 | None = None,
        surface_width: float | None = None,
        surface_voxel: float | None = None,
    ) -> Field: ...
    def band_info(self) -> dict[str, float] | None: ...
    def fill_band(self) -> None: ...
    def is_strength(self) -> bool: ...
    def sample(self, points_in: F64) -> tuple[F64, F64]: ...
    def strength(self, points_in: F64) -> F64: ...

class Animation:
    """A low-res animation converted once into the native core (crates/fracref-py/src/lowres.rs)."""

    def __init__(
        self,
        rest_positions: F64,
        tets: I64,
        times: F64,
        frame_positions: F64,
        crack_tets: I64 | None = None,
        crack_times: F64 | None = None,
        node_origin: I64 | None = None,
    ) -> None: ...
    def validate(self) -> list[tuple[str, str]]: ...
    def extract_crack(self, *, separation_tolerance: float = 1e-3) -> dict[str, Any]: ...
    def unrefined_crack(self) -> dict[str, Any]: ...

class Rig:
    """A bound rig evaluated in Rust (see crates/fracref-py/src/rig.rs)."""

    def __init__(self, rig: _Rig) -> None: ...
    def evaluate(self, frame: F64, time: float) -> F64: ...
    def evaluate_f32(self, frame: F64, time: float, out: npt.NDArray[np.float32], offsets: I64) -> npt.NDArray[np.float32]: ...
    def __len__(self) -> int: ...

def move_normals(frame: F64, motion: NormalMotion, time: float, out: npt.NDArray[np.float32]) -> None: ...
def smooth_fans(faces: npt.NDArray[np.uint32], kind: npt.NDArray[np.uint8], unit_normals: F64, cos_crease: float) -> npt.NDArray[np.uint32]:
    """(3m,) the smooth fan of every face corner, numbered by first corner: corners of a vertex
    joined through edges whose faces are of one ``kind`` and meet at a cosine ≥ ``cos_crease``."""

class SequenceWriter:
    """The static parts of an OBJ or PLY frame sequence; writes batches of frames in parallel
    (see crates/fracref-py/src/export.rs)."""

    def __init__(
        self,
        format: str,
        offsets: I64,
        face_offsets: I64,
        faces: I64,
        face_kind: npt.NDArray[np.uint8],
        corner_uv: F64 | None = None,
        names: list[str] | None = None,
    ) -> None: ...
    def write(self, rig: Rig, frames: F64, times: F64, folder: str | os.PathLike[str], files: list[str], headers: list[str]) -> list[int]: ...
    def write_positions(self, positions: F64, folder: str | os.PathLike[str], file: str, header: str) -> int: ...
    def __len__(self) -> int: ...
