"""Cracks, not dust: the minimum piece, bounded stretch, wood grain, contact, measured on the output."""

from __future__ import annotations

import numpy as np
import pytest

from fracref import InputError
from fracref.lowres import LowresAnimation
from fracref.shapes import icosphere
from fracref.sim import MATERIALS, simulate, tetmesh
from fracref.sim.stats import lowres_stats, node_pieces, piece_penetration
from fracref.surface import Surface, load_surface


@pytest.fixture(scope="module")
def ball():
    V, F = icosphere(3)
    return tetmesh(Surface.from_arrays(V * 0.1, F, name="ball"), tets=400)


@pytest.fixture(scope="module")
def weak_drops(ball):
    """The same hard drop with three seeds of the strength variation: brittle fracture is
    bimodal here (one seed shatters into ~45 big pieces, others into 3-5), so what a drop
    gives is judged over seeds, not on one."""
    material = MATERIALS["brittle"].replace(strength=5e4)
    return [simulate(ball, material=material, duration=0.8, substeps=40, seed=seed) for seed in range(3)]


def _piece_volumes(anim: LowresAnimation) -> np.ndarray:
    T = anim.tets.astype(np.int64)
    label = node_pieces(T, anim.node_count)
    P = anim.rest_positions[T]
    vol = np.abs(np.einsum("ij,ij->i", np.cross(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0]), P[:, 3] - P[:, 0])) / 6
    _, piece = np.unique(label[T[:, 0]], return_inverse=True)
    pv = np.bincount(piece.ravel(), weights=vol)
    return pv / pv.sum()


def test_a_hard_drop_breaks_into_big_pieces_and_no_dust(weak_drops):
    big = []
    for anim in weak_drops:
        volumes = _piece_volumes(anim)
        # Nothing smaller than the minimum piece (1 % of the volume) ever breaks off.
        assert volumes.min() >= 0.01 - 1e-9
        s = lowres_stats(anim, penetration=False)
        assert s.dust_volume == 0.0
        # No tet is flattened or inverted by the landing.
        assert s.inverted_tets == 0
        # Separated pieces are not stretched into spikes.
        assert s.max_stretch < 2.0
        big.append(s.big_pieces)
    assert 4 <= sorted(big)[1] <= 40, big


def test_min_piece_is_obeyed(ball):
    anim = simulate(ball, material=MATERIALS["brittle"].replace(strength=2e4), duration=0.8, substeps=40, min_piece=0.03)
    volumes = _piece_volumes(anim)
    assert len(volumes) >= 2 and volumes.min() >= 0.03 - 1e-9
    with pytest.raises(InputError, match="min_piece"):
        simulate(ball, min_piece=0.7)


def test_same_seed_same_pieces(ball):
    weak = MATERIALS["brittle"].replace(strength=3e4)
    a = simulate(ball, material=weak, duration=0.7, substeps=30, seed=5)
    b = simulate(ball, material=weak, duration=0.7, substeps=30, seed=5)
    assert len(a.crack_tets) > 0
    assert np.array_equal(a.frames, b.frames) and np.array_equal(a.tets, b.tets)


def test_the_penetration_check_is_exact():
    """Two unit-ish tets in separate pieces, one node of the second pushed 0.1 into the first."""
    rest = np.array(
        [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [2, 0, 0], [3, 0, 0], [2, 1, 0], [2, 0, 1]], dtype=float
    )
    tets = np.array([[0, 1, 2, 3], [4, 5, 6, 7]])
    assert list(node_pieces(tets, 8)) == [0, 0, 0, 0, 4, 4, 4, 4]
    moved = rest.copy()
    moved[4] = [0.2, 0.2, 0.1]  # inside tet 0, 0.1 from its face z = 0 (the nearest)
    anim = LowresAnimation.from_arrays(rest, tets, np.array([0.0, 1.0]), np.stack([rest, moved]))
    assert piece_penetration(anim) == pytest.approx(0.1, abs=1e-12)
    assert piece_penetration(anim, [0]) == 0.0
    # A node on the other piece's surface is touching, not inside.
    moved[4] = [0.2, 0.2, 0.0]
    touching = LowresAnimation.from_arrays(rest, tets, np.array([0.0, 1.0]), np.stack([rest, moved]))
    assert piece_penetration(touching) == 0.0


def test_pieces_collide_with_each_other_and_the_ground(weak_drops):
    s = lowres_stats(weak_drops[0])
    assert s.pieces >= 4
    assert s.ground_penetration < 0.01
    # Measured exactly on every frame (see piece_penetration): issue 14's bound, 1 % of the
    # object's size (contact is settled on every kept frame).
    assert s.piece_penetration < 0.01


def test_clay_flows_with_bounded_stretch():
    clay = load_surface("builtin:clay")
    anim = simulate(clay, scenario="squash", tets=500, duration=1.2, fps=30)
    s = lowres_stats(anim, penetration=False)
    assert s.max_stretch <= 4.0
    # It flattened: the plate pressed it to well under its height.
    h0 = np.ptp(anim.frames[0, :, 1])
    assert np.ptp(anim.frames[int(0.8 * anim.frame_count), :, 1]) < 0.75 * h0


def test_wood_splits_along_its_grain():
    """With grain, the crack faces of a bent branch lie more along the fibres (normals across
    the axis) than without."""
    branch = load_surface("builtin:branch")

    def along_axis(grain: float) -> float:
        anim = simulate(branch, scenario="bend", tets=500, duration=1.2, fps=20, grain=grain)
        assert len(anim.crack_tets) > 0
        origin = anim.node_origin
        T = origin[anim.tets]
        R = np.zeros((int(T.max()) + 1, 3))
        R[T.ravel()] = anim.rest_positions[anim.tets.ravel()]
        cos = []
        for a, b in anim.crack_tets:
            f = np.intersect1d(T[a], T[b])
            n = np.cross(R[f[1]] - R[f[0]], R[f[2]] - R[f[0]])
            cos.append(abs(n[0]) / np.linalg.norm(n))  # the branch's long axis is x
        return float(np.mean(cos))

    assert along_axis(4.0) < along_axis(1.0)
    with pytest.raises(InputError, match="grain"):
        simulate(branch, scenario="bend", tets=300, duration=0.1, grain=0.5)

