"""The exploded view: rest-pose fragments pulled apart, close-ups, before/after."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from colours import colour_fraction

from fracref import InputError
from fracref.cli import main
from fracref.config import Settings
from fracref.lowres import extract_crack, save_lowres, split_block
from fracref.pipeline import refine
from fracref.preview import EXTERIOR_RGB, FRACTURE_RGB, lowres_rest_pieces, read_rest_pieces, render_exploded
from regions import thirds

pytest.importorskip("pyvista")

W, H = 160, 120


@pytest.fixture(scope="module")
def three(tmp_path_factory):
    """A 2 × 2 × 1 block in three pieces (x < 1 | x ≥ 1, y < 1 | x ≥ 1, y ≥ 1), refined small."""
    folder = tmp_path_factory.mktemp("three")
    anim = split_block((4, 4, 2), spacing=0.5, label=thirds, frames=5, separate_at=[0.2, 0.4, 0.6])
    lowres = save_lowres(anim, folder / "three.lowres.npz")
    s = Settings()
    s.refine.vertex_budget = 800
    s.refine.iterations = 2
    s.output.usd = str(folder / "three.usdc")
    refine(anim, settings=s)
    return anim, Path(s.output.usd), lowres


def test_rest_pieces_tile_the_object(three):
    anim, usd, _ = three
    pieces, up = read_rest_pieces(usd)
    assert up == "Z" and sorted(p.piece for p in pieces) == [0, 1, 2]
    # The rest pose (not a deformed frame): E, the block [0, 2] × [0, 2] × [0, 1] moved inward by
    # the pipeline's inset, is what the pieces tile; volumes add up to E's.
    from fracref.pipeline import CAGE_INSET, cage_surface

    E = cage_surface(anim, inset=CAGE_INSET)
    p = E.vertices[E.faces]
    e_volume = float(np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() / 6)
    assert sum(p.volume for p in pieces) == pytest.approx(e_volume, rel=1e-6)  # float32 rest points
    pts = np.concatenate([p.points for p in pieces])
    assert np.allclose(pts.min(0), E.vertices.min(0)) and np.allclose(pts.max(0), E.vertices.max(0))
    low = lowres_rest_pieces(anim)
    assert [p.piece for p in low] == [0, 1, 2]
    assert sum(p.volume for p in low) == pytest.approx(4.0, rel=1e-9)
    crack = extract_crack(anim)
    # Each low-res crack face is drawn once on each side; nothing else is.
    assert sum(p.fracture_area() for p in low) == pytest.approx(2 * crack.face_areas().sum(), rel=1e-9)
    for p in low:  # closed: every edge in exactly two faces
        e = np.sort(p.faces[:, [[0, 1], [1, 2], [2, 0]]].reshape(-1, 2), axis=1)
        assert (np.unique(e, axis=0, return_counts=True)[1] == 2).all()


def test_close_up_faces_the_main_fracture_face():
    from fracref.preview import _main_fracture_direction

    anim = split_block((4, 2, 2), spacing=0.5, frames=3, separate_at=0.5)  # split at x = 1
    low = lowres_rest_pieces(anim)
    left = min(low, key=lambda p: p.centroid[0])
    assert np.allclose(_main_fracture_direction(left), [1, 0, 0])
    right = max(low, key=lambda p: p.centroid[0])
    assert np.allclose(_main_fracture_direction(right), [-1, 0, 0])


def test_exploded_sheet_size_and_colours(three, tmp_path):
    from PIL import Image

    _, usd, _ = three
    out = render_exploded(usd, tmp_path / "x.png", close_ups=2, size=(W, H))
    img = np.asarray(Image.open(out))
    assert img.shape == (2 * H, 3 * W, 3)
    overview, tiles = img[:, : 2 * W], [img[:H, 2 * W :], img[H:, 2 * W :]]
    assert colour_fraction(overview, EXTERIOR_RGB) > 0.02
    assert colour_fraction(overview, FRACTURE_RGB) > 0.01
    for tile in tiles:  # each close-up faces a fracture face: it fills much of the tile
        assert colour_fraction(tile, FRACTURE_RGB) > 0.1
    # Spread 0 draws the pieces in place: less background shows through between them.
    flat = np.asarray(Image.open(render_exploded(usd, tmp_path / "y.png", spread=0.0, close_ups=0, size=(W, H))))
    assert flat.shape == (2 * H, 2 * W, 3)
    assert not np.array_equal(flat, overview)


def test_before_after_draws_the_lowres_pieces_the_same_way(three, tmp_path):
    from PIL import Image

    anim, usd, _ = three
    out = render_exploded(usd, tmp_path / "ba.png", lowres=anim, close_ups=3, size=(W, H))
    img = np.asarray(Image.open(out))
    assert img.shape == (4 * H, 4 * W, 3)
    low_overview, refined_overview = img[: 2 * H, : 2 * W], img[: 2 * H, 2 * W :]
    for panel in (low_overview, refined_overview):
        assert colour_fraction(panel, FRACTURE_RGB) > 0.01
    for k in range(3):
        low_tile, refined_tile = img[2 * H : 3 * H, k * W : (k + 1) * W], img[3 * H :, k * W : (k + 1) * W]
        assert colour_fraction(low_tile, FRACTURE_RGB) > 0.1 and colour_fraction(refined_tile, FRACTURE_RGB) > 0.1


def test_cli_exploded_and_bad_options(three, tmp_path, capsys):
    from PIL import Image

    _, usd, lowres = three
    out = tmp_path / "crack.png"
    args = ["preview", str(usd), "--exploded", "-o", str(out), "--size", f"{W}x{H}"]
    assert main([*args, "--before-after", str(lowres), "--close-ups", "1"]) == 0
    assert np.asarray(Image.open(out)).shape == (4 * H, 4 * W, 3)
    capsys.readouterr()
    bad = [
        ["preview", str(usd), "--exploded", "-o", str(tmp_path / "a.mp4")],
        [*args, "--spread", "-1"],
        [*args, "--close-ups", "9"],
        [*args, "--frames", "0"],
        ["preview", str(usd), "-o", str(tmp_path / "b.png"), "--spread", "1"],
        [*args, "--size", "10x10"],
        [*args, "--before-after", str(tmp_path / "none.lowres.npz")],
        ["preview", str(usd), "--exploded", "-o", str(tmp_path / "no" / "such" / "folder.png")],
    ]
    for argv in bad:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, (argv, err)
    assert not (tmp_path / "a.mp4").exists() and not (tmp_path / "b.png").exists()
    with pytest.raises(InputError):
        render_exploded(usd, tmp_path / "c.png", close_ups=-1)


def test_gallery_columns_share_their_cameras(three, tmp_path):
    from PIL import Image

    from fracref.preview import render_gallery

    anim, usd, _ = three
    out = render_gallery([("a", usd), ("b", usd)], tmp_path / "g.png", lowres=anim, close_ups=2, size=(W, H))
    img = np.asarray(Image.open(out))
    assert img.shape == (3 * H, 3 * W, 3)  # overview + 2 close-ups; low-res, a, b
    tiles = [[img[r * H : (r + 1) * H, c * W : (c + 1) * W] for c in range(3)] for r in range(3)]
    for row in tiles:
        for tile in row:
            assert colour_fraction(tile, FRACTURE_RGB) > 0.005
        # The same result twice: the same pictures but for the title in the corner.
        assert np.array_equal(row[1][H // 5 :], row[2][H // 5 :])
        assert not np.array_equal(row[0][H // 5 :], row[1][H // 5 :])
    with pytest.raises(InputError):
        render_gallery([], tmp_path / "e.png")
