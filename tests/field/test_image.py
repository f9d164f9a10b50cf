"""Slices as arrays and PNGs, and the ``fracref field`` verb."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from fracref import InputError
from fracref.cli import main
from fracref.field import preset, render_png, save_volume, slice_image, slice_points
from fracref.lowres import save_lowres
from fieldcases import cube, write_obj



def test_slice_image_samples_the_plane():
    f = preset("marble", seed=2)
    img = slice_image(f, axis="y", value=0.3, bounds=(0, 2, -1, 0), resolution=64)
    assert img.shape == (32, 64)
    pts = slice_points("y", 0.3, (0, 2, -1, 0), 64)
    assert np.all(pts[..., 1] == 0.3)
    assert pts[0, 0, 2] == 0.0 and pts[-1, 0, 2] == -1.0  # row 0 on top (v max)
    assert np.array_equal(img.reshape(-1), f.strength(pts.reshape(-1, 3)))
    with pytest.raises(InputError):
        slice_image(f, axis="w", value=0.0)
    with pytest.raises(InputError):
        slice_image(f, axis="x", value=0.0, bounds=(1, 0, 0, 1))


def test_render_png_has_a_colour_bar(tmp_path):
    img = np.linspace(0.2, 1.0, 50 * 40).reshape(50, 40)
    path = render_png(img, tmp_path / "s.png", label="s")
    with Image.open(path) as im:
        assert im.width > 40 + 16 and im.height >= 50
    with pytest.raises(InputError):
        render_png(img, tmp_path / "s.jpg")


def test_cli_renders_presets_volumes_meshes_and_psi(tmp_path, capsys, two_pieces):
    out = tmp_path / "rock.png"
    assert main(["field", "rock", "--slice", "z=0.5", "-o", str(out), "--resolution", "64", "--seed", "3"]) == 0
    assert out.is_file() and "wrote" in capsys.readouterr().out
    anim = save_lowres(two_pieces, tmp_path / "a.lowres.npz")
    assert main(["field", "wood", "--slice", "x=1.0", "--lowres", str(anim), "-o", str(tmp_path / "psi.png"), "--resolution", "48", "--voxel", "0.05"]) == 0
    assert "ψ" in capsys.readouterr().out
    vol = save_volume(tmp_path / "v.npy", np.random.default_rng(0).uniform(size=(5, 5, 5)), origin=(0, 0, 0), spacing=0.25)
    assert main(["field", str(vol), "--slice", "z=0.5", "-o", str(tmp_path / "v.png"), "--resolution", "32"]) == 0
    V, F = cube()
    write_obj(tmp_path / "c.obj", V, F)
    assert main(["field", str(tmp_path / "c.obj"), "--slice", "z=0.5", "-o", str(tmp_path / "c.png"), "--resolution", "32"]) == 0


@pytest.mark.parametrize(
    "argv, word",
    [
        (["field", "granite", "--slice", "z=0"], "granite"),
        (["field", "rock", "--slice", "q=0"], "--slice"),
        (["field", "rock", "--slice", "z=abc"], "--slice"),
        (["field", "rock", "--slice", "z=0", "--s-min", "0"], "s_min"),
        (["field", "rock", "--slice", "z=0", "--bounds", "1,2"], "--bounds"),
        (["field", "rock", "--slice", "z=0", "--strength", "0.5"], "strength"),
        (["field", "nope.npy", "--slice", "z=0"], "nope.npy"),
    ],
)
def test_cli_errors_are_one_line_and_exit_2(tmp_path, capsys, argv, word):
    out = tmp_path / "x.png"
    assert main([*argv, "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert word in err and err.count("\n") == 0
    assert not out.exists()
