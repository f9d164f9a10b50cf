"""Offscreen previews of USD files: contact sheets and MP4s."""

from __future__ import annotations

import numpy as np
import pytest
from colours import colour_fraction

from fracref import InputError
from fracref.cli import main
from fracref.preview import EXTERIOR_RGB, FRACTURE_RGB, read_usd_animation, render_preview

pytest.importorskip("pyvista")
pytest.importorskip("imageio_ffmpeg")


def cube(offset: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    V = np.array([[x, y, z] for z in (0, 1) for y in (0, 1) for x in (0, 1)], dtype=float) + offset
    F = np.array(
        [[0, 2, 1], [1, 2, 3], [4, 5, 6], [5, 7, 6], [0, 1, 4], [1, 5, 4],
         [2, 6, 3], [3, 6, 7], [0, 4, 2], [2, 4, 6], [1, 3, 5], [3, 7, 5]]
    )
    return V, F


@pytest.fixture
def two_cubes_usd(tmp_path):
    """Two unit cubes drifting apart over 5 frames; each cube's +x/-x side is a fracture face."""
    from pxr import Gf, Sdf, Usd, UsdGeom, Vt

    path = tmp_path / "cubes.usda"
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    stage.SetTimeCodesPerSecond(10)
    stage.SetStartTimeCode(0)
    stage.SetEndTimeCode(4)
    root = UsdGeom.Xform.Define(stage, "/fracref")
    stage.SetDefaultPrim(root.GetPrim())
    for i, (offset, side) in enumerate(((np.array([-1.0, 0, 0]), [10, 11]), (np.zeros(3), [8, 9]))):
        V, F = cube(offset)
        mesh = UsdGeom.Mesh.Define(stage, f"/fracref/object/fragment_{i:03d}")
        mesh.CreateFaceVertexCountsAttr(Vt.IntArray([3] * len(F)))
        mesh.CreateFaceVertexIndicesAttr(Vt.IntArray(F.ravel().tolist()))
        pts = mesh.CreatePointsAttr()
        for k in range(5):
            moved = V + (2 * i - 1) * np.array([0.1 * k, 0, 0])
            pts.Set(Vt.Vec3fArray([Gf.Vec3f(*p) for p in moved]), Usd.TimeCode(k))
        subset = UsdGeom.Subset.Define(stage, mesh.GetPath().AppendChild("fracture"))
        subset.CreateElementTypeAttr("face")
        subset.CreateIndicesAttr(Vt.IntArray(side))
        subset.CreateFamilyNameAttr("materialBind")
    stage.GetRootLayer().Save()
    del Sdf
    return path


def test_reads_meshes_subsets_and_time_samples(two_cubes_usd):
    anim = read_usd_animation(two_cubes_usd)
    assert len(anim.meshes) == 2 and len(anim.times) == 5
    assert anim.up_axis == "Z" and anim.fps == 10
    assert [int(m.fracture.sum()) for m in anim.meshes] == [2, 2]
    assert np.allclose(anim.meshes[1].points[4] - anim.meshes[1].points[0], [0.4, 0, 0])


def test_polygons_are_read_as_triangle_fans_keeping_their_subset():
    from fracref.preview import _fan_split

    counts = np.array([3, 4, 5])  # a triangle, a quad, a pentagon
    indices = np.array([7, 8, 9, 0, 1, 2, 3, 10, 11, 12, 13, 14])
    faces, poly_of = _fan_split(counts, indices)
    assert faces.tolist() == [[7, 8, 9], [0, 1, 2], [0, 2, 3], [10, 11, 12], [10, 12, 13], [10, 13, 14]]
    assert poly_of.tolist() == [0, 1, 1, 2, 2, 2]


def test_contact_sheet_shows_both_exterior_and_fracture(two_cubes_usd, tmp_path):
    from PIL import Image

    out = render_preview(two_cubes_usd, tmp_path / "sheet.png", frames=[0, 4], size=(200, 150))
    img = np.asarray(Image.open(out))
    assert img.shape[:2] == (150, 400)
    right = img[:, 200:]  # frame 4: the cubes have moved apart and show their fracture faces
    assert colour_fraction(right, EXTERIOR_RGB) > 0.01
    assert colour_fraction(right, FRACTURE_RGB) > 0.001


def test_mp4_has_every_frame(two_cubes_usd, tmp_path):
    import imageio_ffmpeg

    out = render_preview(two_cubes_usd, tmp_path / "p.mp4", size=(160, 128))
    frames, seconds = imageio_ffmpeg.count_frames_and_secs(str(out))
    assert frames == 5 and seconds == pytest.approx(0.5)


def test_cli_preview_and_bad_input(two_cubes_usd, tmp_path, capsys):
    assert main(["preview", str(two_cubes_usd), "-o", str(tmp_path / "a.png"), "--frames", "0:5:2", "--size", "120x90"]) == 0
    assert (tmp_path / "a.png").is_file()
    assert main(["preview", str(two_cubes_usd), "-o", str(tmp_path / "a.gif")]) == 2
    assert main(["preview", str(two_cubes_usd), "-o", str(tmp_path / "b.png"), "--frames", "7"]) == 2
    assert main(["preview", str(tmp_path / "none.usd"), "-o", str(tmp_path / "c.png")]) == 2
    err = capsys.readouterr().err
    assert "out of range" in err and "no such file" in err and "Traceback" not in err
    assert not (tmp_path / "b.png").exists() and not (tmp_path / "c.png").exists()
    with pytest.raises(InputError):
        render_preview(two_cubes_usd, tmp_path / "x.mp4", frames=[9])


def test_framing_ignores_far_chips_and_follows_a_flying_object():
    from fracref.preview import frame_object

    up = np.array([0.0, 0.0, 1.0])
    times = np.linspace(0.0, 2.0, 21)
    V, _ = cube(np.zeros(3))
    rock = [V + np.array([0.0, 0.0, 0.0]) for _ in times]
    chip = [V * 0.05 + np.array([50.0 * t, 0.0, 0.0]) for t in times]  # a chip shot 100 units away
    f = frame_object([(rock, 1.0), (chip, 1e-4)], times, up)
    assert not f.tracking
    assert np.allclose(f.focus, 0.5) and f.radius == pytest.approx(np.sqrt(3) / 2)
    assert f.ground_height == 0.0
    # The whole object flies off: the camera follows its centre (smoothly: a straight line stays one).
    flying = [V + np.array([10.0 * t, 0.0, 0.0]) for t in times]
    g = frame_object([(flying, 1.0), (chip, 1e-4)], times, up)
    assert g.tracking
    assert np.allclose(g.focus, [[0.5 + 10.0 * t, 0.5, 0.5] for t in times])
    assert g.radius == pytest.approx(np.sqrt(3) / 2)
    assert g.ground_size > 20.0  # the ground lies under the whole flight


def test_clip_is_framed_on_the_object(two_cubes_usd, tmp_path):
    """The object fills the picture: most pixels near the centre are the cubes, not the floor."""
    from PIL import Image

    img = np.asarray(Image.open(render_preview(two_cubes_usd, tmp_path / "f.png", frames=[0], size=(200, 150))))
    middle = img[50:100, 67:133]
    assert colour_fraction(middle, EXTERIOR_RGB) + colour_fraction(middle, FRACTURE_RGB) > 0.5
