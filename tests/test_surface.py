"""Closed surfaces: loading, merging seams, and the named defects."""

from __future__ import annotations

import numpy as np
import pytest

from fracref import InputError
from fracref.surface import Surface, SurfaceError, load_surface
from meshes import mesh_path


def box() -> Surface:
    V = np.array([[x, y, z] for z in (0, 1) for y in (0, 1) for x in (0, 1)], dtype=float)
    F = np.array(
        [[0, 2, 1], [1, 2, 3], [4, 5, 6], [5, 7, 6], [0, 1, 4], [1, 5, 4],
         [2, 6, 3], [3, 6, 7], [0, 4, 2], [2, 4, 6], [1, 3, 5], [3, 7, 5]]
    )
    return Surface.from_arrays(V, F, name="box")


def test_a_box_is_valid_with_unit_volume():
    assert box().validate().volume() == pytest.approx(1.0)


def test_defects_are_named():
    b = box()
    open_box = Surface.from_arrays(b.vertices, b.faces[:-1], name="open")
    with pytest.raises(SurfaceError, match="open: 3 edge.*only one face"):
        open_box.validate()
    inward = Surface.from_arrays(b.vertices, b.faces[:, ::-1], name="inward")
    with pytest.raises(SurfaceError, match="point inward"):
        inward.validate()
    F = b.faces.copy()
    F[0] = F[0][::-1]
    with pytest.raises(SurfaceError, match="orientations disagree"):
        Surface.from_arrays(b.vertices, F).validate()
    with pytest.raises(SurfaceError, match=r"face 1 \[6, 7, 8\] refers to a vertex outside 0..7"):
        Surface.from_arrays(b.vertices, b.faces + 5)


def test_obj_with_uv_seams_is_merged_and_keeps_corner_uvs(tmp_path):
    b = box()
    # Write every face with its own three vertices and UVs: a fully split OBJ.
    lines = []
    for k, f in enumerate(b.faces):
        for v in f:
            lines.append("v {} {} {}".format(*b.vertices[v]))
        for c in range(3):
            lines.append(f"vt {0.1 * c} {0.01 * k}")
    for k in range(len(b.faces)):
        i = 3 * k + 1
        lines.append(f"f {i}/{i} {i + 1}/{i + 1} {i + 2}/{i + 2}")
    path = tmp_path / "split.obj"
    path.write_text("\n".join(lines) + "\n")
    s = load_surface(path)
    assert len(s.vertices) == 8 and len(s.faces) == 12
    assert s.corner_uv is not None and s.corner_uv.shape == (12, 3, 2)
    assert np.allclose(s.corner_uv[5, 2], [0.2, 0.05])
    assert s.volume() == pytest.approx(1.0)


def test_missing_unknown_and_unreadable_files(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        load_surface(tmp_path / "none.obj")
    (tmp_path / "a.xyz").write_text("1 2 3")
    with pytest.raises(InputError, match="unknown surface format"):
        load_surface(tmp_path / "a.xyz")
    with pytest.raises(InputError, match="unknown built-in shape"):
        load_surface("builtin:nonesuch")


@pytest.mark.parametrize(
    ("name", "fragment"),
    [
        ("bunny_stanford_zipper.obj", "223 edge(s) have only one face"),
        ("cow_viewpoint.obj", "single point"),
    ],
)
def test_real_meshes_with_known_defects(name, fragment):
    with pytest.raises(SurfaceError, match=fragment.replace("(", r"\(").replace(")", r"\)") + ".*--repair"):
        load_surface(mesh_path(name))


def test_an_inward_real_mesh_is_turned_outward_with_a_note():
    s = load_surface(mesh_path("horse.ply"))
    assert s.volume() > 0 and not s.problems()
    assert len(s.notes) == 1 and "pointed inward" in s.notes[0]


def test_real_watertight_bunny_loads():
    s = load_surface(mesh_path("bunny_watertight_quartet.obj"))
    assert (len(s.vertices), len(s.faces)) == (34834, 69664)
    assert s.volume() > 0
