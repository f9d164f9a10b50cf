"""Strength presets: exact gradients, range, determinism, anisotropy, errors."""

from __future__ import annotations

import numpy as np
import pytest

from fracref import InputError
from fracref.field import PRESETS, preset, uniform
from fieldcases import assert_gradient_matches_fd, random_points


@pytest.mark.parametrize("name", list(PRESETS))
def test_preset_gradient_matches_finite_differences(name):
    assert_gradient_matches_fd(preset(name, seed=4), random_points(400, seed=1))


@pytest.mark.parametrize("name", list(PRESETS))
def test_preset_is_positive_and_at_most_one(name):
    f = preset(name, seed=2)
    psi, _ = f.sample(random_points(2000, seed=2))
    s = f.strength(random_points(2000, seed=2))
    assert np.array_equal(psi, s)  # no stress proxy: ψ = s
    assert s.min() > 0 and s.max() <= 1.0
    if name != "uniform":
        assert s.max() - s.min() > 0.02


def test_s_min_is_the_floor():
    s = preset("rock", s_min=0.4).strength(random_points(5000, seed=3))
    assert s.min() >= 0.4 - 1e-12 and s.min() < 0.45


def test_same_seed_same_field():
    pts = random_points(500, seed=5)
    for name in ("rock", "clay", "wood", "marble", "glass"):
        a = preset(name, seed=9).sample(pts)
        b = preset(name, seed=9).sample(pts)
        c = preset(name, seed=10).sample(pts)
        assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
        assert not np.array_equal(a[0], c[0])


def test_wood_is_anisotropic_along_its_axis():
    f = preset("wood", axis=(0, 1, 0), seed=1)
    starts = np.random.default_rng(6).uniform(0.2, 0.6, size=(30, 3))
    t = np.linspace(0.0, 0.4, 100)

    def variance(direction):
        d = np.asarray(direction, dtype=float)
        lines = starts[:, None, :] + t[None, :, None] * d
        s = f.strength(lines.reshape(-1, 3)).reshape(len(starts), len(t))
        return s.var(axis=1).mean()

    assert variance((1, 0, 0)) > 5 * variance((0, 1, 0))
    _, g = f.sample(random_points(2000, seed=7))
    assert (g[:, 0] ** 2).mean() > 50 * (g[:, 1] ** 2).mean()


def test_unknown_preset_lists_the_valid_ones():
    with pytest.raises(InputError) as e:
        preset("granite")
    for name in PRESETS:
        assert name in str(e.value)


@pytest.mark.parametrize("s_min", [0.0, -0.1, 1.5, float("nan")])
def test_non_positive_s_min_is_an_input_error(s_min):
    with pytest.raises(InputError, match="s_min"):
        preset("clay", s_min=s_min)


@pytest.mark.parametrize(
    "kwargs, word",
    [
        ({"scale": 0.0}, "scale"),
        ({"scale": float("inf")}, "scale"),
        ({"contrast": -1.0}, "contrast"),
        ({"seed": -3}, "seed"),
        ({"axis": (0, 0, 0)}, "axis"),
        ({"axis": (1, 2)}, "axis"),
        ({"strength": 0.5}, "strength"),
    ],
)
def test_bad_parameters_are_input_errors(kwargs, word):
    with pytest.raises(InputError, match=word):
        preset("wood", **kwargs)


def test_uniform():
    f = preset("uniform", strength=0.5)
    psi, g = f.sample(random_points(10))
    assert np.all(psi == 0.5) and np.all(g == 0)
    with pytest.raises(InputError):
        uniform(0.0)
    with pytest.raises(InputError, match="only strength"):
        preset("uniform", scale=1.0)
