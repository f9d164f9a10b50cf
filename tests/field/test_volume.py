"""Strength volumes: .npy + sidecar and NRRD round trips, interpolation, gradients, bad files."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fracref import InputError
from fracref.field import load_volume, save_volume, volume
from fieldcases import assert_gradient_matches_fd



def raw(shape=(6, 5, 4)) -> np.ndarray:
    i, j, k = np.meshgrid(*(np.arange(n) for n in shape), indexing="ij")
    return 500.0 + 400.0 * np.sin(0.9 * i) * np.cos(0.7 * j + 0.3 * k)


ORIGIN, SPACING = (-0.5, 0.0, 0.25), (0.25, 0.5, 0.2)


def nodes(shape) -> np.ndarray:
    i, j, k = np.meshgrid(*(np.arange(n) for n in shape), indexing="ij")
    return np.stack([i, j, k], -1).reshape(-1, 3) * np.array(SPACING) + np.array(ORIGIN)


def test_npy_round_trip_reproduces_the_mapped_samples(tmp_path):
    data = raw()
    path = save_volume(tmp_path / "scan.npy", data, origin=ORIGIN, spacing=SPACING, value_range=(0, 1000), s_min=0.2)
    assert (tmp_path / "scan.json").is_file()
    assert json.loads((tmp_path / "scan.json").read_text())["value_range"] == [0.0, 1000.0]
    f = load_volume(path)
    s = f.strength(nodes(data.shape))
    assert np.allclose(s, 0.2 + 0.8 * data.reshape(-1) / 1000.0, rtol=0, atol=1e-12)
    inv = load_volume(path, invert=True)
    assert np.allclose(inv.strength(nodes(data.shape)), 1.2 - s, atol=1e-12)


def test_volume_gradient_matches_finite_differences():
    data = raw()
    f = volume(data, origin=ORIGIN, spacing=SPACING)
    hi = np.array(ORIGIN) + (np.array(data.shape) - 1) * np.array(SPACING)
    pts = np.random.default_rng(0).uniform(ORIGIN, hi, size=(400, 3))
    assert_gradient_matches_fd(f, pts, h=1e-7, tol=1e-5)


def test_outside_rule():
    data = raw()
    hi = np.array(ORIGIN) + (np.array(data.shape) - 1) * np.array(SPACING)
    clamp = volume(data, origin=ORIGIN, spacing=SPACING)
    const = volume(data, origin=ORIGIN, spacing=SPACING, outside=1.0)
    far = np.array([[hi[0] + 2.0, 0.6, 0.5]])
    edge = np.array([[hi[0], 0.6, 0.5]])
    assert clamp.strength(far)[0] == clamp.strength(edge)[0]
    assert const.strength(far)[0] == 1.0


def test_nrrd_round_trip(tmp_path):
    nrrd = pytest.importorskip("nrrd")
    data = raw()
    header = {"space": "left-posterior-superior", "space origin": np.array(ORIGIN), "space directions": np.diag(SPACING)}
    nrrd.write(str(tmp_path / "ct.nrrd"), data, header)
    f = load_volume(tmp_path / "ct.nrrd", value_range=(0, 1000), s_min=0.2)
    assert np.allclose(f.strength(nodes(data.shape)), 0.2 + 0.8 * data.reshape(-1) / 1000.0, atol=1e-12)
    skew = {"space": "left-posterior-superior", "space origin": np.zeros(3), "space directions": np.array([[1.0, 0.1, 0], [0, 1, 0], [0, 0, 1]])}
    nrrd.write(str(tmp_path / "skew.nrrd"), data, skew)
    with pytest.raises(InputError, match="axis-aligned"):
        load_volume(tmp_path / "skew.nrrd")


def test_wrong_dimensionality(tmp_path):
    np.save(tmp_path / "flat.npy", np.zeros((4, 5)))
    (tmp_path / "flat.json").write_text(json.dumps({"origin": [0, 0, 0], "spacing": 0.1}))
    with pytest.raises(InputError, match="3-D"):
        load_volume(tmp_path / "flat.npy")
    with pytest.raises(InputError, match="3-D"):
        volume(np.zeros((2, 2, 2, 2)), origin=ORIGIN, spacing=SPACING)


def test_missing_sidecar(tmp_path):
    np.save(tmp_path / "scan.npy", raw())
    with pytest.raises(InputError, match="scan.json"):
        load_volume(tmp_path / "scan.npy")


@pytest.mark.parametrize(
    "sidecar, word",
    [
        ("{not json", "JSON"),
        ('{"origin": [0, 0, 0]}', "spacing"),
        ('{"origin": [0, 0], "spacing": 0.1}', "origin"),
        ('{"origin": [0, 0, 0], "spacing": -0.1}', "spacing"),
        ('{"origin": [0, 0, 0], "spacing": 0.1, "colour": 3}', "unknown key"),
        ('{"origin": [0, 0, 0], "spacing": 0.1, "s_min": 0}', "s_min"),
        ('{"origin": [0, 0, 0], "spacing": 0.1, "value_range": [5, 5]}', "value_range"),
    ],
)
def test_bad_sidecars(tmp_path, sidecar, word):
    np.save(tmp_path / "scan.npy", raw())
    (tmp_path / "scan.json").write_text(sidecar)
    with pytest.raises(InputError, match=word):
        load_volume(tmp_path / "scan.npy")


def test_nans_are_reported_with_their_index(tmp_path):
    data = raw()
    data[1, 2, 3] = np.nan
    np.save(tmp_path / "scan.npy", data)
    (tmp_path / "scan.json").write_text(json.dumps({"origin": ORIGIN, "spacing": SPACING}))
    with pytest.raises(InputError, match=r"NaN.*\(1, 2, 3\)"):
        load_volume(tmp_path / "scan.npy")
    with pytest.raises(InputError, match="NaN"):
        save_volume(tmp_path / "out.npy", data, origin=ORIGIN, spacing=SPACING)
    assert not (tmp_path / "out.npy").exists() and not (tmp_path / "out.json").exists()


def test_missing_file_and_unknown_format(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        load_volume(tmp_path / "nope.npy")
    (tmp_path / "v.raw").write_bytes(b"\0" * 8)
    with pytest.raises(InputError, match="unknown volume format"):
        load_volume(tmp_path / "v.raw")
