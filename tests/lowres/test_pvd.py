"""PVD + VTU series: exact round trips, per-frame node sharing, series from other tools."""

from __future__ import annotations

import meshio
import numpy as np
import pytest

from fracref import InputError, LowresError
from fracref.lowres import extract_crack, load_pvd, save_pvd


def test_round_trip_is_exact(tmp_path, three_pieces):
    path = save_pvd(three_pieces.replace(meta={"fps": 10}), tmp_path / "anim.pvd")
    back = load_pvd(path)
    for key in ("rest_positions", "tets", "times", "frames", "node_origin"):
        a, b = getattr(three_pieces, key), getattr(back, key)
        assert a.dtype == b.dtype and np.array_equal(a, b), key
    assert back.meta["fps"] == 10
    ca, cb = extract_crack(three_pieces), extract_crack(back)
    for key in ("faces", "face_tets", "face_times", "tet_piece"):
        assert np.array_equal(getattr(ca, key), getattr(cb, key)), key


def test_round_trip_keeps_given_rows(tmp_path, two_pieces):
    crack = extract_crack(two_pieces)
    anim = two_pieces.replace(crack_tets=crack.face_tets[::-1, ::-1], crack_times=crack.face_times[::-1] + 0.01)
    back = load_pvd(save_pvd(anim, tmp_path / "a.pvd"))
    assert np.array_equal(back.crack_tets, anim.crack_tets)
    assert np.array_equal(back.crack_times, anim.crack_times)


def test_frames_share_nodes_until_their_faces_separate(tmp_path, two_pieces):
    save_pvd(two_pieces, tmp_path / "a.pvd")
    counts = [len(meshio.read(tmp_path / "a" / f"frame_{k:04d}.vtu").points) for k in range(11)]
    merged = len(np.unique(two_pieces.rest_positions, axis=0))
    separated_from = int(np.argmax(two_pieces.times >= extract_crack(two_pieces).face_times.min()))
    assert counts[:separated_from] == [merged] * separated_from
    assert counts[separated_from:] == [two_pieces.node_count] * (11 - separated_from)


def test_series_without_crack_data_takes_times_from_the_topology(tmp_path, two_pieces):
    path = save_pvd(two_pieces, tmp_path / "a.pvd")
    last = tmp_path / "a" / "frame_0010.vtu"
    mesh = meshio.read(last)
    meshio.write(last, meshio.Mesh(mesh.points, mesh.cells, point_data={"rest_position": mesh.point_data["rest_position"]}))
    back = load_pvd(path)
    crack = extract_crack(back)
    # The nodes split in the first frame at or after the separation: the same time here.
    assert np.allclose(crack.face_times, extract_crack(two_pieces).face_times)
    assert back.node_origin is None


def test_bad_series(tmp_path, two_pieces):
    with pytest.raises(InputError, match="no such file"):
        load_pvd(tmp_path / "none.pvd")
    (tmp_path / "x.pvd").write_text("<VTKFile><Collection/></VTKFile>")
    with pytest.raises(InputError, match="no <Collection><DataSet>"):
        load_pvd(tmp_path / "x.pvd")
    path = save_pvd(two_pieces, tmp_path / "a.pvd")
    first = tmp_path / "a" / "frame_0000.vtu"
    mesh = meshio.read(first)
    meshio.write(first, meshio.Mesh(mesh.points, mesh.cells))
    with pytest.raises(InputError, match="frame_0000.vtu: has no point data 'rest_position'"):
        load_pvd(path)
    with pytest.raises(InputError, match="needs a .pvd"):
        save_pvd(two_pieces, tmp_path / "a.vtu")


def test_saving_an_invalid_animation_writes_nothing(tmp_path, two_pieces):
    times = two_pieces.times.copy()
    times[3] = times[2]
    with pytest.raises(LowresError):
        save_pvd(two_pieces.replace(times=times), tmp_path / "a.pvd")
    assert list(tmp_path.iterdir()) == []
