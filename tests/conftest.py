"""Shared procedural fixtures: low-res block animations with known pieces and cracks."""

from __future__ import annotations

import numpy as np
import pytest

from fracref.lowres import LowresAnimation, split_block
from regions import thirds




@pytest.fixture
def two_pieces() -> LowresAnimation:
    """A 2 × 1 × 1 block split at x = 1; both halves drift apart from t = 0.5."""
    return split_block((4, 2, 2), spacing=0.5, frames=11, separate_at=0.5)


@pytest.fixture
def three_pieces() -> LowresAnimation:
    """A 2 × 2 × 1 block in three pieces meeting at a junction, separating at 0.2, 0.4, 0.6."""
    return split_block((4, 4, 2), spacing=0.5, label=thirds, frames=11, separate_at=[0.2, 0.4, 0.6])


@pytest.fixture
def slit() -> LowresAnimation:
    """One piece with a partial crack: the faces on x = 1 with y < 0.5."""
    return split_block(
        (4, 2, 2),
        spacing=0.5,
        label=lambda c: np.zeros(len(c), dtype=int),
        slit=lambda f: (np.abs(f[:, 0] - 1.0) < 1e-9) & (f[:, 1] < 0.5),
        frames=5,
    )


@pytest.fixture
def no_crack() -> LowresAnimation:
    """An intact block falling under gravity."""
    base = split_block((2, 2, 2), spacing=0.5, label=lambda c: np.zeros(len(c), dtype=int), frames=9)
    t = base.times
    frames = base.rest_positions[None] + np.array([0.0, 0.0, -1.0])[None, None] * 4.9 * t[:, None, None] ** 2
    return base.replace(frames=frames, node_origin=None)
