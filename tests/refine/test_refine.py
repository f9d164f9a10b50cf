"""Stage ③ from Python: refine_crack, RefinedCrack.validate/save, crack_intersections."""

from __future__ import annotations

import numpy as np
import pytest

from fracref import InputError, LowresError
from fracref._core import Field
from fracref.lowres import extract_crack
from fracref.refine import RefinedCrack, RefineStats, crack_intersections, refine_crack

SMALL = dict(iterations=2, flow_steps=4, vertex_budget=300, check_invariants=True)


def read_ply(path):
    """Parse the binary PLY RefinedCrack.save writes (header, then packed records)."""
    data = path.read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode("ascii").splitlines()
    nv = int(next(h for h in header if h.startswith("element vertex")).split()[-1])
    nf = int(next(h for h in header if h.startswith("element face")).split()[-1])
    vt = np.dtype([("x", "<f8"), ("y", "<f8"), ("z", "<f8"), ("kind", "u1"), ("source_face", "<i4")])
    ft = np.dtype([("n", "u1"), ("v", "<i4", (3,)), ("piece0", "<i4"), ("piece1", "<i4"),
                   ("tet0", "<i4"), ("tet1", "<i4"), ("time", "<f8"), ("source", "<i4")])
    v = np.frombuffer(data, dtype=vt, count=nv, offset=end)
    f = np.frombuffer(data, dtype=ft, count=nf, offset=end + nv * vt.itemsize)
    assert end + nv * vt.itemsize + nf * ft.itemsize == len(data)
    return v, f


def test_uniform_field_keeps_the_planar_crack_planar_and_valid(two_pieces):
    crack, stats = refine_crack(two_pieces, Field.uniform(1.0), target_edge=0.05, return_stats=True, **SMALL)
    assert isinstance(stats, RefineStats)
    assert stats.vertices_out == len(crack.vertices) > stats.vertices_in
    crack.validate()
    np.testing.assert_allclose(crack.vertices[:, 0], 1.0, rtol=0, atol=1e-12)
    assert len(crack_intersections(crack.vertices, crack.faces)) == 0
    for phase in stats.energies:
        assert all(b < a for a, b in zip(phase, phase[1:]))


def test_junctions_and_times_survive(three_pieces):
    low = extract_crack(three_pieces)
    crack = refine_crack(three_pieces, Field.uniform(0.5), **SMALL)
    crack.validate()
    pairs = lambda p: {tuple(r) for r in p.tolist()}  # noqa: E731
    assert pairs(crack.face_pieces) == pairs(low.face_pieces)
    np.testing.assert_array_equal(crack.face_times, low.face_times[crack.face_source])
    assert (crack.vertex_kind == 1).sum() >= 3
    assert len(crack_intersections(crack.vertices, crack.faces)) == 0


def test_same_seed_same_crack(three_pieces):
    a = refine_crack(three_pieces, Field.uniform(0.5), seed=3, **SMALL)
    b = refine_crack(three_pieces, Field.uniform(0.5), seed=3, **SMALL)
    np.testing.assert_array_equal(a.vertices, b.vertices)
    np.testing.assert_array_equal(a.faces, b.faces)


def test_ply_export_round_trips(tmp_path, slit):
    crack = refine_crack(slit, Field.uniform(1.0), **SMALL)
    out = crack.save(tmp_path / "crack.ply")
    v, f = read_ply(out)
    np.testing.assert_array_equal(np.stack([v["x"], v["y"], v["z"]], axis=1), crack.vertices)
    np.testing.assert_array_equal(v["kind"], crack.vertex_kind)
    np.testing.assert_array_equal(f["v"], crack.faces)
    np.testing.assert_array_equal(np.stack([f["piece0"], f["piece1"]], axis=1), crack.face_pieces)
    np.testing.assert_array_equal(f["time"], crack.face_times)
    assert [p.name for p in tmp_path.iterdir()] == ["crack.ply"]


def test_obj_export_groups_faces_by_sides(tmp_path, three_pieces):
    crack = RefinedCrack.unrefined(three_pieces)
    text = crack.save(tmp_path / "crack.obj").read_text()
    assert text.count("\nv ") + text.startswith("v ") == len(crack.vertices)
    assert text.count("\nf ") == len(crack.faces)
    assert {line for line in text.splitlines() if line.startswith("g ")} == {
        f"g sides_{p}_{q}" for p, q in {tuple(r) for r in crack.face_pieces.tolist()}
    }


def test_bad_export_leaves_nothing_behind(tmp_path, two_pieces):
    crack = RefinedCrack.unrefined(two_pieces)
    with pytest.raises(InputError, match="use .ply or .obj"):
        crack.save(tmp_path / "crack.stl")
    with pytest.raises(InputError, match="does not exist"):
        crack.save(tmp_path / "missing" / "crack.ply")
    assert list(tmp_path.iterdir()) == []


def test_validate_names_the_broken_invariant(two_pieces):
    crack = RefinedCrack.unrefined(two_pieces)
    crack.validate()
    faces = crack.faces.copy()
    faces[3] = faces[2]
    broken = RefinedCrack.from_dict({**crack.__dict__, "faces": faces})
    with pytest.raises(InputError, match="same three vertices"):
        broken.validate()


def test_intersections_are_found():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.2, 0.2, -1], [0.2, 0.2, 1], [1, 1, 1]], dtype=float)
    assert crack_intersections(v, np.array([[0, 1, 2], [3, 4, 5]])).tolist() == [[0, 1]]
    with pytest.raises(InputError, match="outside"):
        crack_intersections(v, np.array([[0, 1, 9]]))


def test_bad_options_and_inputs_are_input_errors(two_pieces, no_crack):
    with pytest.raises(InputError, match="max_edge"):
        refine_crack(two_pieces, Field.uniform(1.0), target_edge=0.1, max_edge=0.1)
    with pytest.raises(InputError, match="non-negative integer"):
        refine_crack(two_pieces, Field.uniform(1.0), iterations=-1)
    with pytest.raises(InputError, match="Field"):
        refine_crack(two_pieces, 1.0)
    with pytest.raises(InputError, match="face 0"):
        refine_crack(two_pieces, Field.uniform(1.0), surface=(np.zeros((3, 3)), np.array([[0, 1, 5]])))
    broken = two_pieces.replace(times=two_pieces.times[::-1].copy())
    with pytest.raises(LowresError):
        refine_crack(broken, Field.uniform(1.0))


def test_exterior_surface_is_accepted(two_pieces):
    lo, hi = np.array([-0.1, -0.1, -0.1]), np.array([2.1, 1.1, 0.3])
    corners = np.array([[(hi if i & (1 << k) else lo)[k] for k in range(3)] for i in range(8)])
    quads = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]]
    faces = np.array([t for q in quads for t in ([q[0], q[1], q[2]], [q[0], q[2], q[3]])])
    crack = refine_crack(two_pieces, Field.uniform(1.0), surface=(corners, faces), target_edge=0.03,
                         iterations=1, flow_steps=0, vertex_budget=5000)
    crack.validate()
    low = crack.vertices[:, 2] < 0.3
    assert low.sum() > 2 * (crack.vertices[:, 2] > 0.7).sum()


def voronoi_block(cells, spacing, seeds, seed):  # noqa: ANN001, ANN201
    """A Kuhn block broken into Voronoi cells of random sites: many sheets, junctions, and
    sheets of different pieces ending on one cage edge."""
    from fracref.lowres import split_block

    ext = np.asarray(cells) * spacing
    sites = np.random.default_rng(seed).uniform(0.0, 1.0, (seeds, 3)) * ext
    anim = split_block(cells, spacing=spacing, frames=3,
                       label=lambda c: np.argmin(((c[:, None, :] - sites[None]) ** 2).sum(-1), axis=1))
    return anim, ext


@pytest.mark.parametrize("seed", [0, 2])
def test_the_refined_crack_of_a_broken_block_still_separates_its_pieces_in_e(seed):
    # Regression: with E strictly inside the cage, the refined crack used to let pieces leak
    # into one region of E (AssembleError "the crack does not separate its pieces there"):
    # edges on the cage where two sheets end were free to move into E, cage curves slid into
    # chords through the material, and faces swung through each other around junctions.
    from assemble_cases import box

    from fracref.assemble import assemble, validate_fragments
    from fracref.field import preset, separation_field

    anim, ext = voronoi_block((6, 4, 4), 0.25, 5, seed)
    crack = extract_crack(anim)
    surface = box(lo=np.full(3, 0.03), hi=ext - 0.03)
    field = separation_field(preset("rock", scale=float(np.linalg.norm(ext)) / 8), crack, surface=surface,
                             narrow_band=False)
    refined = refine_crack(anim, field, surface=(surface.vertices, surface.faces), vertex_budget=1500)
    refined.validate()
    assert len(refined.vertices) > 2 * len(crack.vertices)
    assert len(crack_intersections(refined.vertices, refined.faces)) == 0
    fragments = assemble(surface, refined, anim, crack=crack)
    report = validate_fragments(fragments, surface)
    assert report.problems == []
    assert sum(report.volumes) == pytest.approx(surface.volume(), rel=1e-6)
    assert sorted({int(f.piece) for f in fragments}) == sorted(set(crack.face_pieces.ravel().tolist()))
