"""The built-in procedural shapes: closed, outward, manifold, detailed, on the ground."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from fracref import InputError
from fracref.shapes import SHAPES
from fracref.surface import BUILTINS, load_surface


@pytest.mark.parametrize("name", sorted(SHAPES))
def test_every_builtin_is_a_valid_detailed_surface_on_the_ground(name):
    s = load_surface(f"builtin:{name}")
    assert s.problems() == []
    assert len(s.faces) >= 10_000
    assert s.volume() > 0
    lo, hi = s.bounds()
    assert lo[1] == pytest.approx(0.0, abs=1e-12)
    assert 0.1 < np.linalg.norm(hi - lo) < 2.0  # metres, a tabletop object
    assert s.name == f"builtin:{name}"


def test_builtins_are_registered_and_deterministic():
    assert {"pot", "branch", "jello", "clay", "rock"} <= set(BUILTINS)
    from fracref import shapes

    a = shapes._star(3, lambda d: 1.0 + 0.3 * shapes._waves(11, 40, (1.5, 14.0), 1.0)(d), "a")
    b = shapes._star(3, lambda d: 1.0 + 0.3 * shapes._waves(11, 40, (1.5, 14.0), 1.0)(d), "b")
    assert np.array_equal(a.vertices, b.vertices)


def test_load_surface_finds_builtins_without_importing_the_shapes_module():
    code = (
        "import sys; from fracref.surface import load_surface; "
        "assert 'fracref.shapes' not in sys.modules; "
        "s = load_surface('builtin:clay'); print(len(s.faces))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert int(out.stdout) >= 10_000


def test_unknown_builtin_lists_the_known_ones():
    with pytest.raises(InputError, match="builtin:nope.*builtin:branch.*builtin:rock"):
        load_surface("builtin:nope")
