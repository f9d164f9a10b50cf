"""ψ = s · (1 + (d/w)²): the stress proxy, the narrow band, composition, the exterior surface."""

from __future__ import annotations

import numpy as np
import pytest

from fracref import InputError, _core
from fracref.field import combine, default_width, mean_edge_length, preset, separation_field
from fracref.lowres import extract_crack
from fieldcases import assert_gradient_matches_fd, cube

WIDTH_EDGES = _core.defaults()["stress"]["width_edges"]  # the default band width in mean crack edges


def distance_to_plane_square(p: np.ndarray) -> np.ndarray:
    """Distance to the crack of the two_pieces fixture: x = 1, 0 ≤ y ≤ 1, 0 ≤ z ≤ 1."""
    q = np.stack([np.ones(len(p)), np.clip(p[:, 1], 0, 1), np.clip(p[:, 2], 0, 1)], 1)
    return np.linalg.norm(p - q, axis=1)


def test_direct_psi_is_strength_times_the_stress_proxy(two_pieces):
    crack = extract_crack(two_pieces)
    s = preset("clay", seed=1)
    w = default_width(crack)
    # Legs of 0.5 and diagonals of 0.5·√2: the mean edge lies strictly between.
    assert WIDTH_EDGES * 0.5 < w < WIDTH_EDGES * 0.5 * np.sqrt(2)
    psi = separation_field(s, crack, narrow_band=False)
    pts = np.random.default_rng(0).uniform(-0.5, 2.5, size=(1000, 3))
    d = distance_to_plane_square(pts)
    expect = s.strength(pts) * (1 + (d / w) ** 2)
    assert np.allclose(psi.sample(pts)[0], expect, rtol=1e-12, atol=0)
    assert np.array_equal(psi.strength(pts), s.strength(pts))
    assert_gradient_matches_fd(psi, pts)


def test_band_gradient_is_that_of_the_interpolant(two_pieces):
    psi = separation_field(preset("rock", seed=3), two_pieces, voxel=0.03)
    pts = np.random.default_rng(1).uniform([0.6, 0, 0], [1.4, 1, 1], size=(1000, 3))
    assert_gradient_matches_fd(psi, pts, h=1e-9, tol=1e-4)
    assert "narrow band" in repr(psi)


def test_band_is_close_to_the_direct_field(two_pieces):
    s = preset("clay", seed=3)
    band = separation_field(s, two_pieces, voxel=0.02)
    direct = separation_field(s, two_pieces, narrow_band=False)
    pts = np.random.default_rng(2).uniform([0.5, 0, 0], [1.5, 1, 1], size=(2000, 3))
    err = np.abs(band.sample(pts)[0] - direct.sample(pts)[0])
    assert err.max() < 0.05 and err.mean() < 0.01
    far = np.array([[1.0, 0.5, 9.0]])
    assert band.sample(far)[0][0] == direct.sample(far)[0][0]


def test_band_fills_lazily_with_the_values_of_an_eager_fill(two_pieces):
    s = preset("rock", seed=4)
    lazy = separation_field(s, two_pieces, voxel=0.03)
    eager = separation_field(s, two_pieces, voxel=0.03, eager=True)
    info = lazy.band_info()
    assert info["filled"] == 0 and info["blocks"] == eager.band_info()["filled"] > 1
    assert info["bytes"] < info["bytes_filled"] == eager.band_info()["bytes"]
    pts = np.random.default_rng(5).uniform([0.9, 0.0, 0.0], [1.1, 0.2, 0.2], size=(3000, 3))
    a = lazy.sample(pts)
    touched = lazy.band_info()["filled"]
    assert 0 < touched < info["blocks"]
    assert all(np.array_equal(x, y) for x, y in zip(a, eager.sample(pts)))
    assert all(np.array_equal(x, y) for x, y in zip(a, lazy.sample(pts)))
    assert lazy.band_info()["filled"] == touched
    lazy.fill_band()
    assert lazy.band_info()["filled"] == info["blocks"]
    assert separation_field(s, two_pieces, narrow_band=False).band_info() is None


def test_sampling_reads_any_memory_layout(two_pieces):
    psi = separation_field(preset("rock", seed=6), two_pieces, voxel=0.05)
    pts = np.random.default_rng(7).uniform([0.5, 0, 0], [1.5, 1, 1], size=(400, 3))
    psi_c, grad_c = psi.sample(pts)
    assert grad_c.shape == (400, 3) and psi_c.shape == (400,)
    for layout in (np.asfortranarray(pts), np.ascontiguousarray(np.repeat(pts, 2, axis=0))[::2]):
        v, g = psi.sample(layout)
        assert np.array_equal(v, psi_c) and np.array_equal(g, grad_c)


def test_default_voxel_is_the_refinement_target_edge_for_fine_features(two_pieces):
    edge = mean_edge_length(extract_crack(two_pieces))
    fine = separation_field(preset("rock", scale=1e-3), two_pieces).band_info()
    assert fine["voxel"] == pytest.approx(edge / 8, rel=1e-12)
    flat = separation_field(preset("uniform"), two_pieces).band_info()
    assert flat["voxel"] == pytest.approx(WIDTH_EDGES * edge / 4, rel=1e-12)


def test_psi_is_positive_and_lowest_on_the_crack(two_pieces):
    psi = separation_field(preset("uniform"), two_pieces)
    on = np.array([[1.0, 0.5, 0.5]])
    off = np.array([[1.5, 0.5, 0.5], [0.2, 0.3, 0.9]])
    assert np.allclose(psi.sample(on)[0], 1.0)
    assert np.all(psi.sample(off)[0] > 1.0)
    assert psi.sample(np.random.default_rng(3).uniform(-5, 5, (1000, 3)))[0].min() > 0


def test_exterior_surface_forces_full_strength_outside(two_pieces):
    V, F = cube(0.0, 1.0)
    V = V * np.array([2.0, 1.0, 1.0]) * 0.8 + 0.1
    psi = separation_field(preset("rock"), two_pieces, surface=(V, F), surface_width=0.05, narrow_band=False)
    plain = separation_field(preset("rock"), two_pieces, narrow_band=False)
    rng = np.random.default_rng(4)
    inside = rng.uniform([0.15, 0.15, 0.15], [1.6, 0.8, 0.8], size=(500, 3))
    assert np.array_equal(psi.strength(inside), plain.strength(inside))
    outside = rng.uniform([-1, 1.05, -1], [3, 2, 2], size=(500, 3))
    assert np.all(psi.strength(outside) == 1.0)


def test_combine():
    rock, clay = preset("rock", seed=1), preset("clay", seed=2)
    pts = np.random.default_rng(5).uniform(-1, 1, size=(500, 3))
    a, b = rock.strength(pts), clay.strength(pts)
    assert np.allclose(combine(rock, clay, op="min").strength(pts), np.minimum(a, b), atol=1e-15)
    assert np.allclose(combine(rock, clay, op="max").strength(pts), np.maximum(a, b), atol=1e-15)
    assert np.allclose(combine(rock, clay, op="multiply").strength(pts), a * b, atol=1e-15)
    blend = combine([rock, clay], op="blend", weights=[1, 3])
    assert np.allclose(blend.strength(pts), 0.25 * a + 0.75 * b, atol=1e-15)
    for op in ("min", "max", "multiply", "blend"):
        assert_gradient_matches_fd(combine(rock, clay, op=op), pts)


def test_bad_inputs(two_pieces, no_crack):
    rock = preset("rock")
    psi = separation_field(rock, two_pieces, voxel=0.05)
    with pytest.raises(InputError, match="stress proxy"):
        combine(rock, psi)
    with pytest.raises(InputError, match="stress proxy"):
        separation_field(psi, two_pieces)
    with pytest.raises(InputError, match="op"):
        combine(rock, rock, op="average")
    with pytest.raises(InputError, match="weights"):
        combine(rock, rock, op="min", weights=[1, 2])
    with pytest.raises(InputError, match="weight"):
        combine(rock, rock, op="blend", weights=[1])
    with pytest.raises(InputError, match="no faces"):
        separation_field(rock, no_crack)
    with pytest.raises(InputError, match="width"):
        separation_field(rock, two_pieces, width=-1.0)
    with pytest.raises(InputError, match="voxel"):
        separation_field(rock, two_pieces, voxel=1e-6)


def test_sampling_is_identical_on_one_and_two_threads(tmp_path, two_pieces):
    """RAYON_NUM_THREADS is read once per process, so each thread count runs in its own; each
    prints a fingerprint (SHA-256) of its samples, which must be this process's, bit for bit."""
    import hashlib
    import os
    import subprocess
    import sys

    from fracref.lowres import save_lowres

    def fingerprint(seed: int) -> str:
        psi = separation_field(preset("wood", seed=seed), two_pieces, voxel=0.04)
        v, g = psi.sample(np.random.default_rng(0).uniform(-0.5, 2.5, size=(50000, 3)))
        return hashlib.sha256(v.tobytes() + g.tobytes()).hexdigest()

    path = save_lowres(two_pieces, tmp_path / "a.lowres.npz")
    script = (
        "import hashlib, sys, numpy as np\n"
        "from fracref.field import preset, separation_field\n"
        "from fracref.lowres import load_lowres\n"
        "psi = separation_field(preset('wood', seed=2), load_lowres(sys.argv[1]), voxel=0.04)\n"
        "p = np.random.default_rng(0).uniform(-0.5, 2.5, size=(50000, 3))\n"
        "v, g = psi.sample(p)\n"
        "print(hashlib.sha256(v.tobytes() + g.tobytes()).hexdigest())\n"
    )
    digests = []
    for threads in ("1", "2"):
        env = {**os.environ, "RAYON_NUM_THREADS": threads}
        out = subprocess.run([sys.executable, "-c", script, str(path)], env=env, capture_output=True, text=True, check=True)
        digests.append(out.stdout.strip())
    # The same field and points give the same samples in every process and thread count ...
    assert digests[0] == digests[1] == fingerprint(2)
    # ... and the fingerprint tells fields apart: another seed's samples differ.
    assert fingerprint(3) != fingerprint(2)
