"""Region labels for the procedural fixtures (importable from tests; see pyproject pythonpath)."""

from __future__ import annotations

import numpy as np


def thirds(c: np.ndarray) -> np.ndarray:
    """Three regions of a 2 × 2 × 1 block meeting along x = y = 1: x ≥ 1 → 2, y ≥ 1 → 1."""
    return np.where(c[:, 0] >= 1.0, 2, np.where(c[:, 1] >= 1.0, 1, 0))
