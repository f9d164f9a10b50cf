"""Colour measures of rendered images (importable from tests; see pyproject pythonpath)."""

from __future__ import annotations

import numpy as np


def colour_fraction(img: np.ndarray, rgb: tuple) -> float:
    """The fraction of pixels of colour ``rgb`` (0–1 floats), whatever their shading."""
    target = np.array(rgb) * 255
    # Shading darkens colours: compare chromaticity (normalised RGB) instead of raw values.
    pix = img[..., :3].astype(float) + 1e-6
    return float((np.abs(pix / pix.sum(-1, keepdims=True) - target / target.sum()).max(-1) < 0.02).mean())
