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
        contrast: float = 1.0,
        seed: int = 0,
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
        surface_vertices: F64 | None = None,
        surface_faces: I64 | None = None,
        surface_width: float | None = None,
        surface_voxel: float | None = None,
    ) -> Field: ...
    def is_strength(self) -> bool: ...
    def sample(self, points_in: F64) -> tuple[F64, F64]: ...
    def strength(self, points_in: F64) -> F64: ...
