"""The .lowres.npz data model: validation errors and round trips."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fracref import LowresError
from fracref.lowres import LowresAnimation, load_lowres, save_lowres


def arrays(anim: LowresAnimation) -> dict:
    out = {k: getattr(anim, k) for k in ("rest_positions", "tets", "times", "frames")}
    for k in ("crack_tets", "crack_times", "node_origin"):
        if getattr(anim, k) is not None:
            out[k] = getattr(anim, k)
    return out


def write(path, **arrays):
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)
    return path


def test_round_trip_is_exact(tmp_path, three_pieces):
    path = save_lowres(three_pieces.replace(meta={"fps": 10, "units": "m"}), tmp_path / "a.lowres.npz")
    back = load_lowres(path)
    for key, value in arrays(three_pieces).items():
        got = getattr(back, key)
        assert got.dtype == value.dtype and np.array_equal(got, value), key
    assert back.meta == {"fps": 10, "units": "m"}


def test_float32_frames_survive(tmp_path, two_pieces):
    anim = two_pieces.replace(frames=two_pieces.frames.astype(np.float32))
    back = load_lowres(save_lowres(anim, tmp_path / "f.npz"))
    assert back.frames.dtype == np.float32 and np.array_equal(back.frames, anim.frames)


def problem_of(tmp_path, **changes) -> LowresError:
    base = changes.pop("base")
    data = {**arrays(base), **changes}
    data = {k: v for k, v in data.items() if v is not None}
    path = write(tmp_path / "bad.lowres.npz", **data)
    with pytest.raises(LowresError) as info:
        load_lowres(path)
    assert str(path) in str(info.value)
    assert isinstance(info.value, ValueError)
    return info.value


def test_missing_key(tmp_path, two_pieces):
    err = problem_of(tmp_path, base=two_pieces, times=None)
    assert err.problems == [("times", "is missing")]


@pytest.mark.parametrize(
    ("key", "value", "fragment"),
    [
        ("rest_positions", np.zeros((5, 2)), "expected (n, 3)"),
        ("tets", np.zeros((3, 4), dtype=np.float64), "expected integers"),
        ("tets", np.zeros((3, 3), dtype=np.int64), "expected (n, 4)"),
        ("times", np.zeros((2, 2)), "expected (n,)"),
    ],
)
def test_wrong_shape_or_dtype(tmp_path, two_pieces, key, value, fragment):
    err = problem_of(tmp_path, base=two_pieces, **{key: value})
    assert err.problems[0][0] == key and fragment in err.problems[0][1]


def test_non_finite_values(tmp_path, two_pieces):
    frames = two_pieces.frames.copy()
    frames[3, 7, 1] = np.nan
    err = problem_of(tmp_path, base=two_pieces, frames=frames)
    assert err.problems[0][0] == "frames" and "(3, 7, 1)" in err.problems[0][1]


def test_node_index_out_of_range(tmp_path, two_pieces):
    tets = two_pieces.tets.copy()
    tets[5, 1] = 999
    err = problem_of(tmp_path, base=two_pieces, tets=tets)
    assert err.problems[0][0] == "tets" and "row 5 refers to node 999" in err.problems[0][1]
    tets[5, 1] = -1
    err = problem_of(tmp_path, base=two_pieces, tets=tets)
    assert "negative" in err.problems[0][1]


def test_inverted_and_degenerate_tets_list_ids(tmp_path, two_pieces):
    tets = two_pieces.tets.copy()
    tets[[2, 9]] = tets[[2, 9]][:, [1, 0, 2, 3]]
    tets[4, 3] = tets[4, 2]
    err = problem_of(tmp_path, base=two_pieces, tets=tets)
    assert [k for k, _ in err.problems] == ["tets", "tets"]
    inverted, degenerate = (m for _, m in err.problems)
    assert "2 tet(s) are inverted" in inverted and "[2, 9]" in inverted
    assert "1 tet(s) are degenerate" in degenerate and "[4]" in degenerate


def test_times_not_increasing(tmp_path, two_pieces):
    times = two_pieces.times.copy()
    times[4] = times[3]
    err = problem_of(tmp_path, base=two_pieces, times=times)
    assert err.problems[0][0] == "times" and "times[4]" in err.problems[0][1]


def test_frames_of_the_wrong_shape(tmp_path, two_pieces):
    err = problem_of(tmp_path, base=two_pieces, frames=two_pieces.frames[:, :-1])
    assert err.problems[0][0] == "frames" and "expected" in err.problems[0][1]


def test_crack_pair_not_sharing_a_face(tmp_path, two_pieces):
    from fracref.lowres import extract_crack

    crack = extract_crack(two_pieces)
    pairs = crack.face_tets.copy()
    pairs[0] = [0, two_pieces.tet_count - 1]
    err = problem_of(tmp_path, base=two_pieces, crack_tets=pairs, crack_times=crack.face_times)
    assert ("crack_tets", f"row 0 pairs tets 0 and {two_pieces.tet_count - 1}, which did not share a face at rest; list only pairs of face neighbours") in err.problems


def test_crack_tets_without_times(tmp_path, two_pieces):
    err = problem_of(tmp_path, base=two_pieces, crack_tets=np.zeros((1, 2), dtype=np.int64))
    assert err.problems[0][0] == "crack_tets" and "without crack_times" in err.problems[0][1]


def test_twins_with_different_rest_positions(tmp_path, two_pieces):
    rest = two_pieces.rest_positions.copy()
    twin = int(np.nonzero(two_pieces.node_origin != np.arange(two_pieces.node_count))[0][0])
    rest[twin, 2] += 0.01
    err = problem_of(tmp_path, base=two_pieces, rest_positions=rest)
    assert err.problems[0][0] == "node_origin" and f"node {twin}" in err.problems[0][1]


def test_bad_meta_and_unreadable_files(tmp_path, two_pieces):
    data = arrays(two_pieces)
    path = write(tmp_path / "m.npz", **data, meta=np.array("{not json"))
    with pytest.raises(LowresError, match="meta"):
        load_lowres(path)
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="not a readable .npz"):
        load_lowres(junk)
    with pytest.raises(ValueError, match="no such file"):
        load_lowres(tmp_path / "absent.npz")


def test_saving_an_invalid_animation_writes_nothing(tmp_path, two_pieces):
    times = two_pieces.times.copy()
    times[2] = times[1]
    bad = two_pieces.replace(times=times)
    with pytest.raises(LowresError):
        save_lowres(bad, tmp_path / "x.lowres.npz")
    assert list(tmp_path.iterdir()) == []


def test_meta_is_stored_as_json(tmp_path, two_pieces):
    path = save_lowres(two_pieces, tmp_path / "a.npz")
    with np.load(path) as data:
        assert json.loads(str(data["meta"]))["source"] == "fracref.lowres.split_block"
