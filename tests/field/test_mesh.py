"""Voxelized meshes: weak inside, strong outside, smooth and exact-gradient in between."""

from __future__ import annotations

import numpy as np
import pytest

from fracref import InputError
from fracref.field import voxelized

from fieldcases import assert_gradient_matches_fd, cube, write_obj


@pytest.mark.parametrize("source", ["arrays", "obj"])
def test_weak_inside_strong_outside(tmp_path, source):
    V, F = cube()
    mesh = (V, F)
    if source == "obj":
        write_obj(tmp_path / "cube.obj", V, F)
        mesh = tmp_path / "cube.obj"
    f = voxelized(mesh, width=0.1, s_min=0.2, voxel=0.02)
    rng = np.random.default_rng(0)
    inside = rng.uniform(0.1, 0.9, size=(500, 3))
    outside = rng.uniform(-1, 2, size=(3000, 3))
    outside = outside[np.any((outside < -0.1) | (outside > 1.1), axis=1)]
    assert np.allclose(f.strength(inside), 0.2)
    assert np.allclose(f.strength(outside), 1.0)
    s = f.strength(rng.uniform(-0.3, 1.3, size=(2000, 3)))
    assert s.min() >= 0.2 - 1e-12 and s.max() <= 1.0 + 1e-12
    assert_gradient_matches_fd(f, rng.uniform(-0.2, 1.2, size=(400, 3)), h=1e-7, tol=1e-5)


def test_strong_inside():
    f = voxelized(cube(), inside="strong", width=0.1, s_min=0.3)
    assert np.allclose(f.strength(np.array([[0.5, 0.5, 0.5]])), 1.0)
    assert np.allclose(f.strength(np.array([[3.0, 0.5, 0.5]])), 0.3)


def test_bad_meshes_and_options(tmp_path):
    V, F = cube()
    with pytest.raises(InputError, match="inside"):
        voxelized((V, F), inside="soft", width=0.1)
    with pytest.raises(InputError, match="width"):
        voxelized((V, F), width=0.0)
    with pytest.raises(InputError, match="s_min"):
        voxelized((V, F), width=0.1, s_min=0.0)
    with pytest.raises(InputError, match="refers to a vertex outside"):
        voxelized((V, F + 10), width=0.1)
    with pytest.raises(InputError, match="no such file"):
        voxelized(tmp_path / "none.obj", width=0.1)
    (tmp_path / "m.xyz").write_text("")
    with pytest.raises(InputError, match="unknown surface format"):
        voxelized(tmp_path / "m.xyz", width=0.1)
