"""Stage ①: pieces, crack faces, orientation, times, edge kinds."""

from __future__ import annotations

import numpy as np
import pytest

from fracref.lowres import EDGE_KINDS, extract_crack
from regions import thirds


def centroids(anim, tets):
    return anim.rest_positions[anim.tets[tets]].mean(axis=-2)


def assert_oriented(anim, crack):
    n = crack.face_normals()
    d = centroids(anim, crack.face_tets[:, 1]) - centroids(anim, crack.face_tets[:, 0])
    assert (np.einsum("ij,ij->i", n, d) > 0).all()


def test_two_pieces(two_pieces):
    crack = extract_crack(two_pieces)
    assert crack.piece_count == 2
    assert crack.piece_tet_counts.tolist() == [48, 48]
    assert crack.faces.shape == (8, 3)
    assert np.all(crack.vertices[:, 0] == 1.0)
    assert_oriented(two_pieces, crack)
    assert not crack.face_partial.any()
    # Both halves start moving at t = 0.5; frames are 0.1 apart, so the gap opens at t = 0.6.
    assert np.allclose(crack.face_times, 0.6)
    assert crack.edge_count("boundary") == 8 and crack.edge_count("junction") == 0
    assert crack.face_areas().sum() == pytest.approx(1.0)


def test_three_pieces_meet_at_a_junction(three_pieces):
    crack = extract_crack(three_pieces)
    assert crack.piece_count == 3
    assert_oriented(three_pieces, crack)
    junction = crack.edges[crack.edge_kind == EDGE_KINDS.index("junction")]
    assert len(junction) == 2
    assert np.all(crack.vertices[junction][..., :2] == 1.0)
    # A face separates when the first of its two pieces starts moving (plus one frame).
    regions = thirds(centroids(three_pieces, crack.face_tets).reshape(-1, 3)).reshape(-1, 2)
    start = np.array([0.2, 0.4, 0.6])[regions].min(axis=1)
    assert np.allclose(crack.face_times, start + 0.1)


def test_slit_is_kept_and_flagged(slit):
    crack = extract_crack(slit)
    assert crack.piece_count == 1
    assert len(crack.faces) == 4 and crack.face_partial.all()
    assert crack.edge_count("tip") == 2
    tips = crack.edges[crack.edge_kind == EDGE_KINDS.index("tip")]
    assert np.all(crack.vertices[tips][..., 1] == 0.5)
    assert not crack.edge_on_cage[crack.edge_kind == EDGE_KINDS.index("tip")].any()
    # A slit that never opens separates, by the rule, at the last frame.
    assert np.all(crack.face_times == slit.times[-1])


def test_no_crack(no_crack):
    crack = extract_crack(no_crack)
    assert crack.piece_count == 1
    assert crack.faces.shape == (0, 3) and crack.vertices.shape == (0, 3)


def test_given_crack_data_agrees_with_the_derived(three_pieces):
    derived = extract_crack(three_pieces)
    given = extract_crack(three_pieces.replace(crack_tets=derived.face_tets, crack_times=derived.face_times))
    for key in ("faces", "face_tets", "face_times", "tet_piece", "edges", "edge_kind"):
        assert np.array_equal(getattr(given, key), getattr(derived, key)), key
    # Rows reversed and pairs flipped: faces follow the rows and point the other way.
    rows = derived.face_tets[::-1, ::-1]
    flipped = extract_crack(three_pieces.replace(crack_tets=rows, crack_times=derived.face_times[::-1]))
    assert np.array_equal(flipped.face_tets, rows)
    assert_oriented(three_pieces, flipped)


def test_twins_without_node_origin(two_pieces):
    a = extract_crack(two_pieces)
    b = extract_crack(two_pieces.replace(node_origin=None))
    assert np.array_equal(a.faces, b.faces) and np.array_equal(a.vertex_node, b.vertex_node)


def test_separation_tolerance_moves_the_derived_time(two_pieces):
    # The gap grows by 0.1 units per frame after t = 0.5 (both halves move at speed 1);
    # a tolerance of 1.5 mean edge lengths is passed only some frames later.
    early = extract_crack(two_pieces).face_times
    late = extract_crack(two_pieces, separation_tolerance=1.5).face_times
    assert (late > early).all()


def test_arrays_are_read_only(two_pieces):
    crack = extract_crack(two_pieces)
    with pytest.raises(ValueError):
        crack.faces[0, 0] = 1
