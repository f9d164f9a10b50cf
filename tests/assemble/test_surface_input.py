"""Checking and repairing the exterior surface E before it is cut."""

from __future__ import annotations

import numpy as np
import pytest

from assemble_cases import sphere
from fracref.surface import Surface, SurfaceError, load_surface


def test_self_intersections_are_found_and_located():
    a, b = sphere(), sphere(centre=(1.3, 0.5, 0.5))
    both = Surface.from_arrays(np.concatenate([a.vertices, b.vertices]), np.concatenate([a.faces, b.faces + len(a.vertices)]), name="pair")
    assert not both.problems()  # topologically fine
    problems = both.problems(self_intersections=True)
    assert len(problems) == 1 and "intersect each other" in problems[0]
    with pytest.raises(SurfaceError, match="pair: .*faces \\d+ and \\d+"):
        both.validate(self_intersections=True)
    far = sphere(centre=(3.0, 0.5, 0.5))
    apart = Surface.from_arrays(np.concatenate([a.vertices, far.vertices]), np.concatenate([a.faces, far.faces + len(a.vertices)]))
    assert not apart.problems(self_intersections=True)


def test_repair_merges_split_vertices_fixes_winding_and_fills_a_hole():
    s = sphere()
    # Every face with its own three vertices, a few faces flipped, one face missing.
    V = s.vertices[s.faces].reshape(-1, 3) + 1e-13
    F = np.arange(len(V)).reshape(-1, 3)
    F[[3, 10, 17]] = F[[3, 10, 17]][:, ::-1]
    broken = Surface.from_arrays(V, F[:-1], corner_uv=V[F[:-1]][:, :, :2].copy(), name="broken")
    assert broken.problems()
    fixed = broken.repair()
    assert not fixed.problems()
    assert len(fixed.vertices) == len(s.vertices)
    assert fixed.volume() == pytest.approx(s.volume(), rel=1e-2)
    # UVs followed their faces (they are the (x, y) of each corner) and the hole filler has none.
    uv = fixed.corner_uv
    known = ~np.isnan(uv[:, 0, 0])
    assert known.sum() == len(F) - 1
    assert np.allclose(uv[known], fixed.vertices[fixed.faces[known]][:, :, :2], atol=1e-9)


def test_an_inward_surface_is_turned_outward_on_loading(tmp_path):
    s = sphere(uv=False)
    path = tmp_path / "inward.obj"
    lines = [f"v {x} {y} {z}" for x, y, z in s.vertices] + [f"f {a + 1} {c + 1} {b + 1}" for a, b, c in s.faces]
    path.write_text("\n".join(lines) + "\n")
    for fixed in (load_surface(path), load_surface(path, repair=True)):
        assert fixed.volume() == pytest.approx(s.volume())
        assert len(fixed.notes) == 1 and "pointed inward" in fixed.notes[0]


def test_repair_says_what_it_could_not_fix():
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float)
    # Two triangles of a tetrahedron: filled, the hole closes into a flat, zero-volume surface.
    with pytest.raises(SurfaceError, match="flat: could not be repaired"):
        Surface.from_arrays(V[:3], np.array([[0, 1, 2]]), name="flat").repair()
