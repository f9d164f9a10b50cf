"""Looking at a field: a planar slice as an array, and as a PNG with a colour bar."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .. import _core
from ..atomic import atomic_file
from ..errors import InputError

__all__ = ["slice_image", "slice_points", "render_png", "AXES"]

AXES = ("x", "y", "z")

# Viridis at nine stops (dark purple = low = weak, yellow = high = strong).
_VIRIDIS = np.array(
    [
        [68, 1, 84], [71, 44, 122], [59, 81, 139], [44, 113, 142], [33, 144, 141],
        [39, 173, 129], [92, 200, 99], [170, 220, 50], [253, 231, 37],
    ],
    dtype=np.float64,
)


def slice_points(axis: str, value: float, bounds: tuple[float, float, float, float], resolution: int) -> np.ndarray:
    """``(rows, cols, 3)`` sample points of the plane ``axis = value``.

    The plane's other two axes, in x, y, z order, are ``u`` (columns) and ``v`` (rows);
    ``bounds = (u_min, u_max, v_min, v_max)``; row 0 is ``v_max`` (image order: up is +v).
    The longer side gets ``resolution`` samples, the other in proportion.
    """
    if axis not in AXES:
        raise InputError(f"axis = {axis!r}; use one of x, y, z")
    u0, u1, v0, v1 = (float(b) for b in bounds)
    if not (np.isfinite([u0, u1, v0, v1, value]).all() and u1 > u0 and v1 > v0):
        raise InputError(f"bounds = {bounds!r}: need finite u_min < u_max and v_min < v_max")
    if int(resolution) < 2:
        raise InputError(f"resolution = {resolution}: need at least 2 samples")
    aspect = (v1 - v0) / (u1 - u0)
    cols = int(resolution) if aspect <= 1 else max(2, round(resolution / aspect))
    rows = max(2, round(cols * aspect)) if aspect <= 1 else int(resolution)
    a = AXES.index(axis)
    others = [k for k in range(3) if k != a]
    uu, vv = np.meshgrid(np.linspace(u0, u1, cols), np.linspace(v1, v0, rows))
    pts = np.empty((rows, cols, 3))
    pts[..., a] = float(value)
    pts[..., others[0]] = uu
    pts[..., others[1]] = vv
    return pts


def slice_image(
    field: _core.Field,
    *,
    axis: str,
    value: float,
    bounds: tuple[float, float, float, float] = (0.0, 1.0, 0.0, 1.0),
    resolution: int = 256,
    quantity: str = "psi",
) -> np.ndarray:
    """The field on the plane ``axis = value`` as a ``(rows, cols)`` float64 array.

    ``quantity``: ``"psi"`` (ψ; equal to s for a strength field) or ``"strength"`` (s). See
    :func:`slice_points` for the layout (columns along the first remaining axis, row 0 on top).
    """
    if quantity not in ("psi", "strength"):
        raise InputError(f"quantity = {quantity!r}; use \"psi\" or \"strength\"")
    pts = slice_points(axis, value, bounds, resolution)
    flat = np.ascontiguousarray(pts.reshape(-1, 3))
    out = field.sample(flat)[0] if quantity == "psi" else field.strength(flat)
    return np.asarray(out).reshape(pts.shape[:2])


def _colour(t: np.ndarray) -> np.ndarray:
    t = np.clip(t, 0.0, 1.0) * (len(_VIRIDIS) - 1)
    i = np.minimum(t.astype(int), len(_VIRIDIS) - 2)
    f = (t - i)[..., None]
    return ((1 - f) * _VIRIDIS[i] + f * _VIRIDIS[i + 1]).astype(np.uint8)


def render_png(
    image: np.ndarray,
    path: str | os.PathLike[str],
    *,
    label: str = "s",
    title: str | None = None,
    vmin: float | None = None,
    vmax: float | None = None,
) -> Path:
    """Write ``image`` (rows, cols) as a PNG with a colour bar labelled ``label``, atomically."""
    from PIL import Image, ImageDraw, ImageFont

    a = np.asarray(image, dtype=np.float64)
    if a.ndim != 2 or not np.all(np.isfinite(a)):
        raise InputError("render_png: give a 2-D array of finite values")
    lo = float(a.min()) if vmin is None else float(vmin)
    hi = float(a.max()) if vmax is None else float(vmax)
    if not hi > lo:
        hi = lo + 1e-9 if lo == hi else hi
    rows, cols = a.shape
    bar_w, margin, text_w = 16, 10, 64
    top = 24 if title else margin
    canvas = Image.new("RGB", (cols + 2 * margin + bar_w + text_w, rows + top + margin), "white")
    canvas.paste(Image.fromarray(_colour((a - lo) / (hi - lo))), (margin, top))
    ramp = np.linspace(1.0, 0.0, rows)[:, None].repeat(bar_w, axis=1)
    x_bar = cols + 2 * margin
    canvas.paste(Image.fromarray(_colour(ramp)), (x_bar, top))
    draw = ImageDraw.Draw(canvas)
    font = ImageFont.load_default()
    draw.rectangle([x_bar - 1, top - 1, x_bar + bar_w, top + rows], outline="black")
    for k in range(5):
        frac = k / 4
        y = top + round((1 - frac) * (rows - 1))
        draw.line([x_bar + bar_w, y, x_bar + bar_w + 4, y], fill="black")
        draw.text((x_bar + bar_w + 6, y - 6), f"{lo + frac * (hi - lo):.3g}", fill="black", font=font)
    # Pillow's built-in font has no Greek letters.
    draw.text((x_bar, max(0, top - 14)), label.replace("ψ", "psi"), fill="black", font=font)
    if title:
        draw.text((margin, 6), title.replace("ψ", "psi"), fill="black", font=font)
    target = Path(path)
    if target.suffix.lower() != ".png":
        raise InputError(f"{target}: the slice is written as .png")
    with atomic_file(target, suffix=".png") as tmp:
        # A 256-colour palette keeps the file small (the colour map has 256 levels anyway).
        canvas.quantize(colors=256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE).save(tmp, format="PNG", optimize=True)
    return target
