# Typed signatures of the native module `fracref._core` (crates/fracref-py).
# tests/test_core_stub.py keeps this file and the module in step.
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
def surface_self_intersections(vertices: F64, faces: I64) -> I64: ...
def assemble(
    vertices: F64,
    faces: I64,
    crack_vertices: F64,
    crack_faces: I64,
    crack_face_pieces: I64,
    lowres_positions: F64,
    lowres_tets: I64,
    tet_piece: I64,
    *,
    perturbation: float = 1e-9,
    max_attempts: int = 6,
    boundary_extension: float = 1e-7,
    validate: bool = True,
) -> dict[str, Any]: ...
def validate_fragments(meshes: list[tuple[int, F64, I64]], exterior_volume: float | None = None) -> list[str]: ...

class Field:
    """A separation field ψ sampled in Rust (see crates/fracref-py/src/field.rs)."""

    @staticmethod
    def uniform(strength: float) -> Field: ...
    def sample(self, points_in: F64) -> tuple[F64, F64]: ...
    def strength(self, points_in: F64) -> F64: ...
