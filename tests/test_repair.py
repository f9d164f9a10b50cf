"""Repair of the meshes artists have (fracref.repair): one small procedural case per defect."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from fracref.surface import Surface, SurfaceError, load_surface
from meshes import mesh_path


def cube(lo=(0.0, 0.0, 0.0), size: float = 1.0, subdivide: int = 1) -> tuple[np.ndarray, np.ndarray]:  # noqa: ANN001
    m = trimesh.creation.box(bounds=[lo, np.add(lo, size)])
    for _ in range(subdivide):
        m = m.subdivide()
    return np.asarray(m.vertices, dtype=float), np.asarray(m.faces, dtype=np.int64)


def join(*parts: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    Vs, Fs, n = [], [], 0
    for V, F in parts:
        Vs.append(V)
        Fs.append(F + n)
        n += len(V)
    return np.vstack(Vs), np.vstack(Fs)


def sound(s: Surface) -> Surface:
    assert s.problems(self_intersections=True) == []
    assert s.volume() > 0
    return s


def test_a_sound_surface_is_not_touched():
    s = Surface.from_arrays(*cube(), name="cube")
    assert s.repair() is s and load_surface("builtin:rock", repair=True).notes == ()


def test_an_open_box_is_filled_and_the_fill_is_marked():
    V, F = cube(subdivide=0)
    s = Surface.from_arrays(V, F[2:], corner_uv=V[F[2:]][:, :, :2].copy(), name="open box")
    with pytest.raises(SurfaceError, match="open box: .*only one face.*--repair"):
        s.validate()
    r = sound(s.repair())
    assert r.volume() == pytest.approx(1.0)
    assert r.fill is not None and r.fill.sum() == 2 and len(r.faces) == 12
    assert np.isnan(r.corner_uv[r.fill]).all() and not np.isnan(r.corner_uv[~r.fill]).any()
    assert np.allclose(r.corner_uv[~r.fill], r.vertices[r.faces[~r.fill]][:, :, :2])
    assert any("filled 1 hole(s) with 2 face(s)" in n for n in r.notes)


def test_a_sphere_with_a_cap_cut_off_is_closed():
    m = trimesh.creation.icosphere(subdivisions=3)
    V, F = np.asarray(m.vertices), np.asarray(m.faces, dtype=np.int64)
    keep = V[F].mean(axis=1)[:, 2] < 0.6
    r = sound(Surface.from_arrays(V, F[keep], name="capless").repair())
    assert r.fill.sum() > 0 and 0.9 * m.volume < r.volume() < m.volume


def test_an_inward_sphere_is_turned_outward_without_repair_with_a_note(tmp_path):
    m = trimesh.creation.icosphere(subdivisions=2)
    path = tmp_path / "inward.obj"
    V, F = np.asarray(m.vertices), np.asarray(m.faces)[:, ::-1]
    path.write_text("".join(f"v {x} {y} {z}\n" for x, y, z in V) + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in F))
    s = sound(load_surface(path))
    assert s.volume() == pytest.approx(m.volume)
    assert len(s.notes) == 1 and "pointed inward; turned them outward" in s.notes[0]
    assert len(s.faces) == len(F) and s.fill is None


def test_inconsistent_winding_is_made_consistent():
    V, F = cube()
    F = F.copy()
    F[[1, 7, 30]] = F[[1, 7, 30]][:, ::-1]
    s = Surface.from_arrays(V, F, name="wound")
    with pytest.raises(SurfaceError, match="orientations disagree"):
        s.validate()
    r = sound(s.repair())
    assert r.volume() == pytest.approx(1.0)
    assert any("3 face(s) flipped" in n for n in r.notes)


def test_a_bow_tie_vertex_is_split():
    a = cube(subdivide=0)
    b = (a[0] + 1.0, a[1])  # touches the first cube at the corner (1, 1, 1) only
    V, F = join(a, b)
    s = load_surface_arrays(V, F, "bow tie")
    with pytest.raises(SurfaceError, match="single point"):
        s.validate()
    r = sound(s.repair())
    assert r.volume() == pytest.approx(2.0, rel=1e-6)
    assert len(r.vertices) == 16 and any("split 1 vertex(es)" in n for n in r.notes)


def test_an_edge_shared_by_four_faces_is_split():
    a = cube(subdivide=0)
    b = (a[0] + [1.0, 1.0, 0.0], a[1])  # the two cubes share the edge x = y = 1
    V, F = join(a, b)
    s = load_surface_arrays(V, F, "edge")
    with pytest.raises(SurfaceError, match="three or more faces"):
        s.validate()
    r = sound(s.repair())
    assert r.volume() == pytest.approx(2.0, rel=1e-6)


def load_surface_arrays(V: np.ndarray, F: np.ndarray, name: str) -> Surface:
    """Arrays written out and merged the way a file is read (vertices at one position joined)."""
    merged, inverse = np.unique(V, axis=0, return_inverse=True)
    return Surface.from_arrays(merged, inverse.reshape(-1)[F], name=name)


def test_two_overlapping_cubes_become_their_union():
    import manifold3d as m3

    a, b = cube(), cube(lo=(0.53, 0.41, 0.37))
    V, F = join(a, b)
    s = Surface.from_arrays(V, F, name="two cubes")
    assert s.problems() == [] and "intersect each other" in s.problems(self_intersections=True)[0]
    r = sound(s.repair())
    union = (m3.Manifold(m3.Mesh64(vert_properties=a[0], tri_verts=a[1].astype(np.uint64)))
             + m3.Manifold(m3.Mesh64(vert_properties=b[0], tri_verts=b[1].astype(np.uint64))))
    assert r.volume() == pytest.approx(union.volume(), rel=1e-9) == pytest.approx(2 - 0.47 * 0.59 * 0.63)
    # Nothing moved: the corners outside the other cube are kept, and every output vertex is an
    # input vertex or a point of the intersection curve (on both cubes' boundaries). Vertices
    # inside flat faces may go (manifold3d joins coplanar triangles).
    lo = np.array([0.53, 0.41, 0.37])
    on = lambda v, o: (((o <= v) & (v <= o + 1)).all() and (np.isclose(v, o) | np.isclose(v, o + 1)).any())  # noqa: E731
    inputs = {tuple(v) for v in V.tolist()}
    assert all(tuple(v) in inputs or (on(v, np.zeros(3)) and on(v, lo)) for v in r.vertices)
    corners = [np.array(c, dtype=float) for c in np.ndindex(2, 2, 2)]
    out = {tuple(v) for v in r.vertices.tolist()}
    assert all(tuple(c) in out for c in corners if not ((lo < c) & (c < lo + 1)).all())
    assert all(tuple(c + lo) in out for c in corners if not ((0 < c + lo) & (c + lo < 1)).all())
    assert any("2 overlapping shells united exactly" in n for n in r.notes)


def test_a_fold_over_in_one_shell_is_cut_out_and_refilled():
    m = trimesh.creation.icosphere(subdivisions=3)
    V, F = np.asarray(m.vertices).copy(), np.asarray(m.faces, dtype=np.int64)
    v = 7
    ring = np.unique(F[(F == v).any(axis=1)])
    u = ring[ring != v][0]
    V[v] = V[u] + 0.8 * (V[u] - V[v])  # dragged past its neighbour: its fan folds over
    s = Surface.from_arrays(V, F, name="folded")
    assert s.problems() == [] and s.problems(self_intersections=True)
    r = sound(s.repair())
    assert r.volume() == pytest.approx(m.volume, rel=0.01)
    assert any("cut out" in n for n in r.notes)
    # Far from the fold nothing changed.
    far = np.linalg.norm(m.vertices - m.vertices[u], axis=1) > 0.5
    out = {tuple(x) for x in r.vertices.tolist()}
    assert all(tuple(x) in out for x in V[far].tolist())


def test_what_cannot_be_repaired_is_said():
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], dtype=float)
    with pytest.raises(SurfaceError, match="lone: could not be repaired"):
        Surface.from_arrays(V, np.array([[0, 1, 2]]), name="lone").repair()


def test_repair_is_deterministic():
    V, F = join(cube(), cube(lo=(0.5, 0.5, 0.5)))
    a = Surface.from_arrays(V, F[3:]).repair()
    b = Surface.from_arrays(V, F[3:]).repair()
    assert np.array_equal(a.vertices, b.vertices) and np.array_equal(a.faces, b.faces)


@pytest.mark.parametrize(
    "name", ["bunny_stanford_zipper.obj", "cow_viewpoint.obj", "horse.ply", "suzanne.obj", "teapot.obj", "wingnut_odedstein.obj"]
)
def test_real_meshes_are_repaired(name):
    s = load_surface(mesh_path(name), repair=True)
    sound(s)
    assert s.notes


def _scene():  # noqa: ANN202
    from fracref.config import Settings
    from fracref.lowres import split_block
    from regions import thirds

    anim = split_block((6, 6, 3), spacing=0.33, label=thirds, frames=5, separate_at=[0.3, 0.4, 0.5])
    s = Settings()
    s.refine.vertex_budget = 1500
    s.refine.iterations = 2
    return anim, s


def _inner_box(lo, hi):  # noqa: ANN001, ANN202
    V, F = cube(subdivide=1)
    return V * (np.asarray(hi) - lo) + lo, F


def test_refine_refuses_a_broken_surface_before_any_work_and_repairs_it_when_asked():
    from fracref.pipeline import refine

    anim, settings = _scene()
    V, F = _inner_box([0.2, 0.2, 0.2], [1.7, 1.7, 0.8])
    open_box = Surface.from_arrays(V, F[:-3], name="open box")
    seen = []
    with pytest.raises(SurfaceError, match="open box: .*only one face.*--repair") as err:
        refine(anim, surface=open_box, settings=settings, progress=lambda stage, msg: seen.append(stage))
    assert seen == [] and "\n" not in str(err.value)
    result = refine(anim, surface=open_box, settings=settings, repair=True)
    v = result.report["validation"]
    assert v["problems"] == [] and v["volume_relative_error"] < 1e-6 and v["crack_intersecting_pairs"] == 0
    assert result.report["surface"]["fill_faces"] == int(result.surface.fill.sum()) > 0
    assert any("filled 1 hole(s)" in n for n in result.report["surface"]["notes"])
    assert sum(f.volume() for f in result.fragments) == pytest.approx(result.surface.volume(), rel=1e-6)
    # Fill faces stay exterior faces of the fragments, findable through their source face.
    filled = [result.surface.fill[f.face_source[f.face_kind == 0]].sum() for f in result.fragments]
    assert sum(filled) > 0


def test_a_sound_surface_gives_the_same_fragments_with_and_without_repair():
    from fracref.pipeline import refine

    anim, settings = _scene()
    box = Surface.from_arrays(*_inner_box([0.2, 0.2, 0.2], [1.7, 1.7, 0.8]), name="box")
    a = refine(anim, surface=box, settings=settings).fragments
    b = refine(anim, surface=box, settings=settings, repair=True).fragments
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert np.array_equal(x.vertices, y.vertices) and np.array_equal(x.faces, y.faces)


def test_simulate_refuses_a_self_intersecting_mesh_before_any_work_and_repairs_it_when_asked():
    from fracref.sim import simulate

    V, F = join(cube(), cube(lo=(0.53, 0.41, 0.37)))
    s = Surface.from_arrays(V, F, name="two cubes")
    with pytest.raises(SurfaceError, match="two cubes: .*intersect each other.*--repair") as err:
        simulate(s, tets=300, duration=0.05, fps=20, progress=lambda done, total: pytest.fail("simulated"))
    assert "\n" not in str(err.value)
    anim = simulate(s, tets=300, duration=0.05, fps=20, repair=True)
    assert any("united exactly" in n for n in anim.meta["surface_notes"])


def test_cli_refuses_in_one_line_before_any_work_and_repairs_with_the_flag(tmp_path, capsys):
    from fracref.cli import main
    from fracref.lowres import save_lowres

    V, F = _inner_box([0.2, 0.2, 0.2], [1.7, 1.7, 0.8])
    mesh = tmp_path / "open.obj"
    mesh.write_text("".join(f"v {x} {y} {z}\n" for x, y, z in V) + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in F[:-3]))
    out = tmp_path / "o.lowres.npz"
    assert main(["simulate", "--mesh", str(mesh), "--tets", "200", "--duration", "0.05", "-o", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "only one face" in err and "--repair" in err and not out.exists()
    assert main(["simulate", "--mesh", str(mesh), "--tets", "200", "--duration", "0.05", "-o", str(out), "--quiet", "--repair"]) == 0
    assert "repaired: filled 1 hole(s)" in capsys.readouterr().out
    anim, _ = _scene()
    lowres = save_lowres(anim, tmp_path / "block.lowres.npz")
    usd = tmp_path / "out.usda"
    base = ["refine", str(lowres), "--surface", str(mesh), "--vertex-budget", "1500", "--refine-iterations", "2", "-o", str(usd)]
    assert main(base) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "only one face" in err and not usd.exists()
    assert main(base + ["--repair"]) == 0
    assert "repaired: filled 1 hole(s)" in capsys.readouterr().out and usd.exists()
