"""Stage ⑤/⑥: binding fragments to the low-res tets and evaluating frames."""

from __future__ import annotations

import numpy as np
import pytest
from blockfragments import bend, block_fragments, rigid_motion

from fracref import InputError
from fracref.lowres import extract_crack, split_block
from fracref.refine import RefinedCrack
from fracref.rig import bind, load_rig
from regions import thirds


def setup(anim, levels=1):  # noqa: ANN001, ANN201
    crack = extract_crack(anim)
    refined = RefinedCrack.unrefined(anim)
    frags = block_fragments(anim, crack, levels=levels)
    return crack, refined, frags, bind(frags, refined, crack, anim)


def copies(frags):  # noqa: ANN001, ANN201
    """Pairs of rows (in the concatenated order) of vertices of different fragments at the
    same rest position."""
    V = np.concatenate([f.vertices for f in frags])
    P = np.concatenate([np.full(len(f.vertices), f.piece) for f in frags])
    _, inv = np.unique(V, axis=0, return_inverse=True)
    inv = inv.ravel()
    pairs = []
    for g in np.flatnonzero(np.bincount(inv) > 1):
        rows = np.flatnonzero(inv == g)
        pairs += [(a, b) for i, a in enumerate(rows) for b in rows[i + 1 :] if P[a] != P[b]]
    return np.array(pairs)


def test_a_rigidly_moving_piece_moves_exactly_rigidly_after_the_switch():
    base = split_block((4, 2, 2), spacing=0.5, frames=11, separate_at=10.0)
    crack0 = extract_crack(base)
    anim, transform = rigid_motion(base, crack0, piece=1, t0=0.4)
    crack, refined, frags, rig = setup(anim)
    rows = rig.fragment_slice(next(i for i, f in enumerate(frags) if f.piece == 1))
    checked = 0
    for _, t, x in rig.frames(anim):
        follows_own = (t >= rig.switch_time[rows]) | np.isposinf(rig.switch_time[rows])
        want = transform(frags[1].vertices, t)
        err = np.linalg.norm(x[rows] - want, axis=1)[follows_own]
        assert err.max(initial=0.0) < 1e-12
        checked += int(follows_own.sum()) if t > 0.4 else 0
    assert checked > 0.8 * len(frags[1].vertices) * 6


@pytest.mark.parametrize("levels", [0, 2])
def test_before_any_separation_the_fragments_close_up_into_the_embedded_body(levels):
    anim = bend(split_block((4, 4, 2), spacing=0.5, label=thirds, frames=11, separate_at=[0.3, 0.5, 0.7]))
    crack, refined, frags, rig = setup(anim, levels=levels)
    first = crack.face_times.min()
    pairs = copies(frags)
    assert len(pairs) > 0
    rest = np.concatenate([f.vertices for f in frags])
    # The intact body: each vertex interpolated in some tet that contains it (brute force).
    P = anim.rest_positions[anim.tets]
    for k, t, x in rig.frames(anim):
        if t >= first:
            break
        assert np.array_equal(x[pairs[:, 0]], x[pairs[:, 1]]), f"a crack opened before t = {first}"
        frame = anim.frames[k].astype(np.float64)[anim.tets]
        for i in range(0, len(rest), 7):
            lam = np.linalg.solve(np.transpose(P[:, 1:] - P[:, :1], (0, 2, 1)), (rest[i] - P[:, 0])[..., None])[..., 0]
            lam = np.column_stack([1 - lam.sum(1), lam])
            tet = int(np.flatnonzero(lam.min(1) > -1e-9)[0])
            want = lam[tet] @ frame[tet]
            assert np.linalg.norm(x[i] - want) < 1e-12


def test_after_separation_the_gap_is_the_low_res_gap_at_the_same_material_points():
    anim = bend(split_block((4, 4, 2), spacing=0.5, label=thirds, frames=21, separate_at=[0.2, 0.4, 0.6]))
    crack, refined, frags, rig = setup(anim, levels=2)
    pairs = copies(frags)
    rest = np.concatenate([f.vertices for f in frags])
    piece = np.concatenate([np.full(len(f.vertices), f.piece) for f in frags])
    node_piece = np.empty(anim.node_count, dtype=np.int64)
    node_piece[anim.tets.ravel()] = np.repeat(crack.tet_piece, 4)
    opened = 0
    for k, t, x in rig.frames(anim):
        frame = anim.frames[k].astype(np.float64)
        for a, b in pairs:
            if t < max(rig.switch_time[a], rig.switch_time[b]):
                continue
            # Low-res gap: the point on each side, interpolated on that side's nodes of the
            # crack face through it (the twins of the face corners, in the piece of each side).
            sides = []
            for row in (a, b):
                between = {piece[a], piece[b]}
                face = [f for f, fp in zip(crack.faces, crack.face_pieces) if set(fp) == between and _on_triangle(rest[row], crack.vertices[f])]
                tri = crack.vertices[face[0]]
                mu = _bary2(rest[row], tri)
                nodes = [np.flatnonzero((np.linalg.norm(anim.rest_positions - v, axis=1) < 1e-12) & (node_piece == piece[row]))[0] for v in tri]
                sides.append(mu @ frame[nodes])
            low = sides[0] - sides[1]
            assert np.linalg.norm((x[a] - x[b]) - low) < 1e-9
            opened += np.linalg.norm(low) > 1e-3
    assert opened > 0
    jumps = rig.switch_jumps(anim)
    gaps = [np.linalg.norm(rig.evaluate(f, t)[pairs[:, 0]] - rig.evaluate(f, t)[pairs[:, 1]], axis=1).max() for f, t in zip(anim.frames, anim.times)]
    # A vertex jumps at most by the widest crack opening at the frame it switches.
    assert jumps.max() <= max(gaps) + 1e-12
    print(f"largest jump at a switch: {jumps.max():.4g} (frame spacing {anim.times[1] - anim.times[0]:.3g} s)")


def _bary2(p, tri):  # noqa: ANN001, ANN202
    e1, e2 = tri[1] - tri[0], tri[2] - tri[0]
    G = np.array([[e1 @ e1, e1 @ e2], [e1 @ e2, e2 @ e2]])
    u, v = np.linalg.solve(G, [e1 @ (p - tri[0]), e2 @ (p - tri[0])])
    return np.array([1 - u - v, u, v])


def _on_triangle(p, tri):  # noqa: ANN001, ANN202
    mu = _bary2(p, tri)
    return mu.min() > -1e-9 and np.linalg.norm(mu @ tri - p) < 1e-9


def test_save_and_load_round_trip_exactly(tmp_path):
    anim = split_block((4, 2, 2), spacing=0.5, frames=5)
    crack, refined, frags, rig = setup(anim)
    path = rig.save(tmp_path / "block.rig.npz")
    back = load_rig(path)
    for key in ("before_tet", "before_nodes", "before_weights", "after_tet", "after_nodes", "after_weights", "switch_time", "offsets"):
        a, b = getattr(rig, key), getattr(back, key)
        assert a.dtype == b.dtype and np.array_equal(a, b), key
    assert back.node_count == rig.node_count
    assert np.array_equal(back.evaluate(anim.frames[-1], 1.0), rig.evaluate(anim.frames[-1], 1.0))
    assert [p.name for p in tmp_path.iterdir()] == ["block.rig.npz"]


def test_streaming_matches_evaluate_and_splits_per_fragment():
    anim = split_block((4, 4, 2), spacing=0.5, label=thirds, frames=6, separate_at=[0.2, 0.4, 0.6])
    crack, refined, frags, rig = setup(anim)
    seen = 0
    for k, t, x in rig.frames(anim):
        assert np.array_equal(x, rig.evaluate(anim.frames[k], t))
        parts = rig.split(x)
        assert [len(p) for p in parts] == [len(f.vertices) for f in frags]
        seen += 1
    assert seen == anim.frame_count
    assert len(rig) == frags.vertex_count


def test_every_vertex_in_its_own_piece_never_switches():
    anim = split_block((4, 2, 2), spacing=0.5, frames=5)
    crack, refined, frags, rig = setup(anim, levels=1)
    own = crack.tet_piece[rig.before_tet] == np.concatenate([np.full(len(f.vertices), f.piece) for f in frags])
    assert np.all(np.isposinf(rig.switch_time[own]))
    assert np.array_equal(rig.before_tet[own], rig.after_tet[own])
    assert np.all(np.isfinite(rig.switch_time[~own]))
    assert (~own).sum() > 0  # the crack copies on the side of the other piece's tet


def test_bad_input_is_a_clear_error(tmp_path):
    anim = split_block((4, 2, 2), spacing=0.5, frames=5)
    crack, refined, frags, rig = setup(anim, levels=0)
    with pytest.raises(InputError, match="frame positions have shape"):
        rig.evaluate(anim.frames[0][:-1], 0.0)
    other = split_block((2, 2, 2), spacing=0.5, frames=3)
    with pytest.raises(InputError, match="bind again"):
        next(rig.frames(other))
    f0 = frags[0]
    broken = type(frags)(fragments=[type(f0)(**{**f0.__dict__, "vertex_crack_face": np.full(len(f0.vertices), 10_000)})])
    with pytest.raises(InputError, match="fragment 0: vertex 0 lies on refined-crack face 10000"):
        bind(broken, refined, crack, anim)
    moved = type(frags)(fragments=[type(f0)(**{**f0.__dict__, "vertices": np.where(np.arange(len(f0.vertices))[:, None] == 3, np.nan, f0.vertices)})])
    with pytest.raises(InputError, match="vertex 3 has a non-finite position"):
        bind(moved, refined, crack, anim)
    with pytest.raises(InputError, match="no such file"):
        load_rig(tmp_path / "missing.rig.npz")
    (tmp_path / "junk.rig.npz").write_bytes(b"not a zip")
    with pytest.raises(InputError, match="not a readable"):
        load_rig(tmp_path / "junk.rig.npz")
    np.savez(tmp_path / "partial.rig.npz", switch_time=np.zeros(3))
    with pytest.raises(InputError, match="missing"):
        load_rig(tmp_path / "partial.rig.npz")
    d = {k: getattr(rig, k) for k in ("before_tet", "before_nodes", "before_weights", "after_tet", "after_nodes", "after_weights", "switch_time", "offsets")}
    d["after_nodes"] = d["after_nodes"] + 10_000
    np.savez(tmp_path / "wrong.rig.npz", node_count=rig.node_count, **d)
    with pytest.raises(InputError, match="re-bind"):
        load_rig(tmp_path / "wrong.rig.npz")
    with pytest.raises(InputError, match="not writable|does not exist"):
        rig.save(tmp_path / "nope" / "x.rig.npz")


def test_binding_is_bit_identical_whatever_the_thread_count(tmp_path):
    """RAYON_NUM_THREADS is read once per process, so each thread count binds in its own, from
    the same inputs: the animation saved, the fragments and cracks pickled."""
    import os
    import pickle
    import subprocess
    import sys

    from fracref.lowres import save_lowres

    anim = split_block((4, 4, 2), spacing=0.5, label=thirds, frames=5, separate_at=[0.2, 0.4, 0.6])
    crack = extract_crack(anim)
    save_lowres(anim, tmp_path / "a.lowres.npz")
    (tmp_path / "inputs.pkl").write_bytes(pickle.dumps((block_fragments(anim, crack, levels=2), RefinedCrack.unrefined(anim), crack)))
    script = (
        "import pickle, sys\n"
        "from fracref.lowres import load_lowres\n"
        "from fracref.rig import bind\n"
        "with open(sys.argv[1], 'rb') as f:\n"
        "    bind(*pickle.load(f), load_lowres(sys.argv[2])).save(sys.argv[3])\n"
    )
    for threads in (1, 2):
        env = {**os.environ, "RAYON_NUM_THREADS": str(threads)}
        args = [str(tmp_path / "inputs.pkl"), str(tmp_path / "a.lowres.npz"), str(tmp_path / f"{threads}.rig.npz")]
        subprocess.run([sys.executable, "-c", script, *args], check=True, env=env)
    one, two = load_rig(tmp_path / "1.rig.npz"), load_rig(tmp_path / "2.rig.npz")
    for key in ("before_tet", "before_weights", "after_tet", "after_weights", "switch_time"):
        assert np.array_equal(getattr(one, key), getattr(two, key)), key
