"""The simulator from Python: scenarios, determinism, strength fields, bad input, the bunny."""

from __future__ import annotations

import numpy as np
import pytest

from fracref import InputError
from fracref._core import Field
from fracref.lowres import extract_crack
from fracref.shapes import icosphere
from fracref.sim import MATERIALS, SCENARIOS, interior_faces, simulate, tetmesh
from fracref.sim.stats import lowres_stats
from fracref.surface import Surface, load_surface
from meshes import mesh_path


@pytest.fixture(scope="module")
def ball_mesh():
    V, F = icosphere(3)
    return tetmesh(Surface.from_arrays(V * 0.1, F, name="ball"), tets=250)


def quick(mesh, **kw):
    kw.setdefault("duration", 0.6)
    kw.setdefault("fps", 30.0)
    kw.setdefault("substeps", 20)
    return simulate(mesh, **kw)


def test_drop_output_is_valid_and_records_its_setup(ball_mesh):
    anim = quick(ball_mesh)
    assert anim.problems() == []
    assert anim.frame_count == 19 and anim.times[-1] == pytest.approx(0.6)
    assert anim.crack_tets is not None and anim.node_origin is not None
    assert anim.meta["scenario"] == "drop" and anim.meta["material"] == "brittle"
    assert anim.meta["seed"] == 0 and anim.meta["up_axis"] == "Y" and anim.meta["meters_per_unit"] > 0
    # Rest positions are the lattice's, exactly, through node_origin.
    V, _, _ = ball_mesh
    assert np.array_equal(anim.rest_positions, V[anim.node_origin])


def test_unbreakable_stays_whole_and_weak_breaks(ball_mesh):
    whole = quick(ball_mesh, material=MATERIALS["brittle"].replace(strength=np.inf))
    assert len(whole.crack_tets) == 0 and whole.node_count == len(ball_mesh[0])
    weak = quick(ball_mesh, material=MATERIALS["brittle"].replace(strength=2e3))
    crack = extract_crack(weak)
    assert crack.piece_count >= 3
    # Nothing separates before the ball reaches the ground.
    assert weak.crack_times.min() > 0.35


def test_same_seed_same_output_and_the_seed_matters(ball_mesh):
    weak = MATERIALS["brittle"].replace(strength=5e4)
    a = quick(ball_mesh, material=weak, seed=3)
    b = quick(ball_mesh, material=weak, seed=3)
    c = quick(ball_mesh, material=weak, seed=4)
    assert len(a.crack_tets) > 0
    for key in ("tets", "frames", "crack_tets", "crack_times", "node_origin"):
        assert np.array_equal(getattr(a, key), getattr(b, key)), key
    assert not (a.frames.shape == c.frames.shape and np.array_equal(a.frames, c.frames))


def test_strength_field_array_and_callable_agree(ball_mesh):
    V, T, _ = ball_mesh
    weak = MATERIALS["brittle"].replace(strength=5e4, strength_jitter=0.0)
    pairs, _ = interior_faces(T, len(V))
    by_field = quick(ball_mesh, material=weak, strength=Field.uniform(0.5))
    by_faces = quick(ball_mesh, material=weak, strength=np.full(len(pairs), 0.5))
    by_nodes = quick(ball_mesh, material=weak, strength=np.full(len(V), 0.5))
    by_call = quick(ball_mesh, material=weak, strength=lambda p: np.full(len(p), 0.5))
    for other in (by_faces, by_nodes, by_call):
        assert np.array_equal(by_field.frames, other.frames)
    stronger = quick(ball_mesh, material=weak, strength=np.full(len(pairs), 1e6))
    assert len(stronger.crack_tets) == 0 < len(by_field.crack_tets)
    with pytest.raises(InputError, match="per interior face"):
        quick(ball_mesh, strength=np.ones(7))
    with pytest.raises(InputError, match="positive"):
        quick(ball_mesh, strength=np.zeros(len(pairs)))


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_every_scenario_runs_and_validates(ball_mesh, scenario):
    anim = quick(ball_mesh, scenario=scenario, duration=0.2)
    assert anim.problems() == []
    assert anim.meta["scenario"] == scenario


def test_tear_moves_the_gripped_ends_at_the_pull_speed(ball_mesh):
    anim = quick(ball_mesh, scenario="tear", duration=0.2, pull_speed=0.3)
    x0, x1 = anim.frames[0, :, 0], anim.frames[-1, :, 0]
    lo, hi = x0.min(), x0.max()
    left = x0 <= lo + 0.2 * (hi - lo)
    right = x0 >= hi - 0.2 * (hi - lo)
    assert np.allclose(x1[left] - x0[left], -0.3 * 0.2, atol=1e-9)
    assert np.allclose(x1[right] - x0[right], 0.3 * 0.2, atol=1e-9)


def test_bad_parameters_are_one_clear_error(ball_mesh):
    with pytest.raises(InputError, match="unknown scenario"):
        simulate(ball_mesh, scenario="melt")
    with pytest.raises(InputError, match="no parameter 'speed'"):
        simulate(ball_mesh, scenario="drop", speed=3.0)
    with pytest.raises(InputError, match="unknown material"):
        simulate(ball_mesh, material="cheese")
    with pytest.raises(InputError, match="duration"):
        simulate(ball_mesh, duration=-1.0)
    with pytest.raises(InputError, match="projectile moves .* per substep"):
        simulate(ball_mesh, scenario="smash", speed=5000.0, duration=0.1)
    with pytest.raises(InputError, match="poisson"):
        simulate(ball_mesh, material=MATERIALS["jello"].replace(poisson=0.5), duration=0.1)


def test_progress_is_reported_every_frame(ball_mesh):
    seen = []
    quick(ball_mesh, duration=0.1, progress=lambda done, total: seen.append((done, total)))
    assert seen == [(1, 3), (2, 3), (3, 3)]


def test_low_res_bunny_drop_breaks_into_several_pieces():
    bunny = load_surface(mesh_path("bunny_odedstein.obj"))
    anim = simulate(bunny, scenario="drop", tets=3000, duration=1.2, fps=20)
    assert anim.problems() == []
    # Big pieces, no dust, no spikes (issue 14); the full 2 s run leaves 4 (bench/simulate.py).
    s = lowres_stats(anim, penetration=False)
    assert s.big_pieces >= 2 and s.dust_volume <= 0.05 and s.max_stretch < 2.0
    # The lattice encloses the bunny, and its rest positions are in the mesh's own units.
    lo, hi = bunny.bounds()
    assert np.all(anim.rest_positions.min(axis=0) <= lo) and np.all(anim.rest_positions.max(axis=0) >= hi)


def test_a_mesh_in_millimetres_is_simulated_at_a_tabletop_size(ball_mesh):
    V, T, frac = ball_mesh
    mm = (np.asarray(V) * 1000.0, T, frac)  # a 200 mm ball in millimetre units
    anim = quick(mm, duration=0.2)
    assert anim.meta["meters_per_unit"] == pytest.approx(0.4 / (np.ptp(mm[0], axis=0) ** 2).sum() ** 0.5)
    assert np.array_equal(anim.rest_positions, mm[0][anim.node_origin])
    # Falling 1 m in simulated metres is 1 / meters_per_unit mesh units.
    fell = anim.frames[0, :, 1].min() - anim.frames[-1, :, 1].min()
    assert fell * anim.meta["meters_per_unit"] == pytest.approx(0.5 * 9.81 * 0.2**2, rel=0.05)


def test_breaking_never_adds_energy(ball_mesh):
    """Pieces do not explode: kinetic + potential energy never exceeds the energy at release."""
    V, T, frac = ball_mesh
    anim = quick(ball_mesh, duration=1.0, material=MATERIALS["brittle"].replace(strength=2e3))
    assert extract_crack(anim).piece_count >= 3
    R, Tt = anim.rest_positions, anim.tets
    e = R[Tt[:, 1:]] - R[Tt[:, :1]]
    vol = np.einsum("ij,ij->i", e[:, 0], np.cross(e[:, 1], e[:, 2])) / 6.0
    mass = np.zeros(anim.node_count)
    np.add.at(mass, Tt.ravel(), np.repeat(vol * np.clip(frac, 0.05, 1.0) * 2000.0 / 4.0, 4))
    v = np.diff(anim.frames, axis=0) * anim.fps
    kinetic = 0.5 * (mass * (v**2).sum(-1)).sum(-1)
    potential = (mass * 9.81 * anim.frames[1:, :, 1]).sum(-1)
    start = (mass * 9.81 * anim.frames[0, :, 1]).sum()
    assert np.all(kinetic + potential <= 1.01 * start)


def test_output_does_not_depend_on_the_thread_count():
    import os
    import subprocess
    import sys

    code = (
        "import hashlib, numpy as np; from fracref.shapes import icosphere; "
        "from fracref.surface import Surface; from fracref.sim import simulate, tetmesh, MATERIALS; "
        "V, F = icosphere(3); m = tetmesh(Surface.from_arrays(V * 0.1, F), tets=250); "
        "a = simulate(m, duration=0.6, substeps=20, material=MATERIALS['brittle'].replace(strength=5e4)); "
        "print(len(a.crack_tets), hashlib.sha256(a.frames.tobytes() + a.tets.tobytes()).hexdigest())"
    )
    outs = []
    for threads in ("1", "2"):
        env = dict(os.environ, RAYON_NUM_THREADS=threads)
        outs.append(subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True).stdout)
    assert outs[0] == outs[1] and int(outs[0].split()[0]) > 0
