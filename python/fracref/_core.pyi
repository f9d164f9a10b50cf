# Typed signatures of the native module `fracref._core` (crates/fracref-py).
# tests/test_core_stub.py keeps this file and the module in step.
from collections.abc import Callable
from typing import Any

import numpy as np
import numpy.typing as npt

__version__: str

F64 = npt.NDArray[np.float64]
I64 = npt.NDArray[np.int64]

def validate_lowres(
    rest_positions: F64,
    tets: I64,
    times: F64,
    frames: F64,
    crack_tets: I64 | None = None,
    crack_times: F64 | None = None,
    node_origin: I64 | None = None,
) -> list[tuple[str, str]]: ...
def extract_crack(
    rest_positions: F64,
    tets: I64,
    times: F64,
    frames: F64,
    crack_tets: I64 | None = None,
    crack_times: F64 | None = None,
    node_origin: I64 | None = None,
    *,
    separation_tolerance: float = 1e-3,
) -> dict[str, Any]: ...
def duplicate_nodes(tets: I64, rest_vertex: I64, separated_pairs: I64) -> tuple[I64, I64]: ...
def rest_vertices(rest_positions: F64, node_origin: I64 | None = None) -> I64: ...
def unrefined_crack(
    rest_positions: F64,
    tets: I64,
    times: F64,
    frames: F64,
    crack_tets: I64 | None = None,
    crack_times: F64 | None = None,
    node_origin: I64 | None = None,
) -> dict[str, Any]: ...
def surface_problems(vertices: F64, faces: I64) -> list[str]: ...
def surface_volume(vertices: F64, faces: I64) -> float: ...
def lattice_tetmesh(
    vertices: F64, faces: I64, *, tets: int | None = None, cell: float | None = None
) -> tuple[F64, I64, F64, float]: ...
def interior_faces(tets: I64, node_count: int) -> tuple[I64, I64]: ...
def simulate(
    rest: F64,
    tets: I64,
    inside_fraction: F64,
    positions: F64,
    velocities: F64,
    *,
    gravity: F64,
    ground: float | None,
    spheres: F64,
    plates: F64,
    prescribed_nodes: I64,
    prescribed_velocities: F64,
    face_strength: F64 | None,
    density: float,
    youngs: float,
    poisson: float,
    strength: float,
    strength_jitter: float,
    damping: float,
    yield_strain: float,
    plastic_rate: float,
    friction: float,
    duration: float,
    fps: float,
    substeps: int,
    iterations: int,
    seed: int,
    max_separations: int,
    progress: Callable[[int, int], object] | None = None,
) -> dict[str, Any]: ...

class Field:
    """A separation field ψ sampled in Rust (see crates/fracref-py/src/field.rs)."""

    @staticmethod
    def uniform(strength: float) -> Field: ...
    def sample(self, points_in: F64) -> tuple[F64, F64]: ...
    def strength(self, points_in: F64) -> F64: ...
