"""Stage ②: the separation field ψ(x) = s(x) · (1 + (d(x)/w)²) (DESIGN.md §3).

The refined crack goes where ψ is low: where the material is weak (the strength s, the
artist's control) and near the simulated crack (the stress proxy). Every field is a
:class:`fracref._core.Field`, sampled in Rust in parallel (``field.sample(points)`` → ψ and
∇ψ, ``field.strength(points)`` → s).

- Strength s ∈ [s_min, 1]: :func:`preset` (:data:`PRESETS`), :func:`load_volume` /
  :func:`volume` (``.npy`` + JSON sidecar, NRRD), :func:`voxelized` (weak or strong inside a
  closed mesh), :func:`combine` (min, max, multiply, blend).
- ψ: :func:`separation_field` (strength + low-res crack, optional exterior surface; sparse
  narrow band).
- Looking at it: :func:`slice_image` (an array) and :func:`render_png` (with a colour bar).
"""

from .image import render_png, slice_image, slice_points
from .mesh import voxelized
from .presets import DEFAULTS, PARAMETERS, PRESETS, preset, uniform
from .separation import combine, crack_arrays, default_width, mean_edge_length, separation_field
from .volume import load_volume, save_volume, sidecar_path, volume

__all__ = [
    "DEFAULTS",
    "PARAMETERS",
    "PRESETS",
    "combine",
    "crack_arrays",
    "default_width",
    "load_volume",
    "mean_edge_length",
    "preset",
    "render_png",
    "save_volume",
    "separation_field",
    "sidecar_path",
    "slice_image",
    "slice_points",
    "uniform",
    "volume",
    "voxelized",
]
