"""Stage ④ from Python: fragments are valid, add up to E, carry provenance and E's UVs."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from assemble_cases import box, crack, junction_crack, plane_crack, single_piece_block, sphere, torus
from fracref.assemble import FACE_KINDS, AssembleError, Fragments, assemble, validate_fragments
from fracref.lowres import extract_crack, split_block
from fracref.refine import RefinedCrack
from fracref.surface import Surface, SurfaceError

BLOCK = single_piece_block()


def check(frags: Fragments, surface: Surface, refined: RefinedCrack) -> None:
    """Every invariant: valid, volumes add up, faces trace to their sources, UVs interpolate."""
    report = validate_fragments(frags, surface)
    assert report.ok, report.problems
    assert report.total_volume == pytest.approx(surface.volume(), rel=1e-6)
    for f in frags:
        assert f.volume() > 0
        ext = f.face_kind == FACE_KINDS.index("exterior")
        assert (f.face_source[ext] < len(surface.faces)).all()
        assert (f.face_source[~ext] < len(refined.faces)).all()
        assert ((f.vertex_crack_face >= -1) & (f.vertex_crack_face < len(refined.faces))).all()
        if (~ext).any():
            on_crack = np.unique(f.faces[~ext])
            assert (f.vertex_crack_face[on_crack] >= 0).all()
        if surface.corner_uv is not None:
            # The test UVs are (x, y) of the corner: linear, so interpolation is exact.
            xy = f.vertices[f.faces][:, :, :2]
            assert np.allclose(f.corner_uv[ext], xy[ext], atol=1e-9)
            assert np.isnan(f.corner_uv[~ext]).all()


def test_the_unrefined_crack_of_a_split_block_halves_a_sphere():
    anim = split_block((4, 2, 2), spacing=0.5)
    refined = RefinedCrack.unrefined(anim)
    e = sphere(centre=(1.013, 0.5, 0.5))
    frags = assemble(e, refined, anim)
    assert [f.piece for f in frags] == [0, 1]
    check(frags, e, refined)
    # Piece 1 is the half with x > 1 (split_block's default labels).
    assert frags[1].vertices[:, 0].mean() > frags[0].vertices[:, 0].mean()
    assert np.linalg.norm(frags.crack_offset) < 1e-4  # at most a tiny general-position shift (1e-5 × diagonal per attempt)


def test_a_slit_of_the_low_res_crack_is_kept_on_both_sides():
    anim = split_block((4, 2, 2), spacing=0.5, slit=lambda fc: (np.abs(fc[:, 2] - 0.5) < 1e-9) & (fc[:, 0] < 0.8))
    refined = RefinedCrack.unrefined(anim)
    assert (refined.face_pieces[:, 0] == refined.face_pieces[:, 1]).any()
    e = sphere(radius=0.45, centre=(1.01, 0.5, 0.5))
    frags = assemble(e, refined, anim)
    check(frags, e, refined)
    assert [f.piece for f in frags] == [0, 1]


def test_e_may_be_the_cage_itself():
    # The unrefined crack ends exactly on the block's boundary, which is E here.
    import trimesh

    anim = split_block((4, 2, 2), spacing=0.5)
    m = trimesh.creation.box(bounds=[[0, 0, 0], [2, 1, 1]]).subdivide()
    e = Surface.from_arrays(m.vertices, m.faces, name="cage")
    refined = RefinedCrack.unrefined(anim)
    frags = assemble(e, refined, anim)
    check(frags, e, refined)
    assert [f.volume() for f in frags] == pytest.approx([1.0, 1.0], abs=1e-4)  # the crack may be shifted by 1e-5 × diagonal
    with pytest.raises(AssembleError, match="says piece"):
        assemble(e, refined, anim, boundary_extension=0.0)


def test_a_sheet_and_a_slit_meeting_on_a_flat_side_of_e():
    """A sheet between pieces 0 and 1 ends on E's flat bottom (the cage's bottom there), and a
    slit of piece 1 leaves its bottom edge at 45°: the edges the two share lie on E without
    being a free boundary. They must be pushed out with the sheet's boundary, or the
    general-position shift moves them inside E and piece 0 meets piece 1 around them
    (scorpion_odedstein.obj, issue #21)."""
    import trimesh

    m = trimesh.creation.box(bounds=[[0.1, 0.1, 0.0], [1.9, 0.9, 0.9]]).subdivide()
    e = Surface.from_arrays(m.vertices, m.faces, name="flat bottom on the cage")
    x = 1.037
    rows = {}

    def vertex(p) -> int:  # noqa: ANN001
        return rows.setdefault(tuple(np.round(p, 12)), len(rows))

    faces, pieces = [], []
    for grid, piece in (((8, 6, lambda s, t: (x, -0.48 + 2 * s, 1.5 * t)), (0, 1)), ((2, 2, lambda s, t: (x + 0.3 * t, 0.27 + 0.5 * s, 0.3 * t)), (1, 1))):
        n, k, at = grid
        for i in range(n):
            for j in range(k):
                q = [vertex(at((i + a) / n, (j + b) / k)) for a, b in ((0, 0), (1, 0), (1, 1), (0, 1))]
                faces += [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]
                pieces += [piece, piece]
    V = np.array(sorted(rows, key=rows.get))
    refined = crack(V, faces, pieces)
    frags = assemble(e, refined, BLOCK)
    check(frags, e, refined)
    assert [f.piece for f in frags] == [0, 1]
    assert [f.volume() for f in frags] == pytest.approx([(x - 0.1) * 0.8 * 0.9, (1.9 - x) * 0.8 * 0.9], rel=1e-4)


@pytest.mark.parametrize("k", [3, 4])
def test_junctions_of_three_and_four_pieces(k):
    e = sphere(centre=(1.01, 0.49, 0.5))
    refined = junction_crack(k)
    frags = assemble(e, refined, BLOCK)
    assert [f.piece for f in frags] == list(range(k))
    check(frags, e, refined)


def test_a_plane_through_box_vertices_is_perturbed_deterministically():
    e = box()
    refined = plane_crack((1.0, 0.5, 0.5), (1.0, 0.0, 0.0))
    a = assemble(e, refined, BLOCK)
    b = assemble(e, refined, BLOCK)
    check(a, e, refined)
    assert a.crack_offset != (0.0, 0.0, 0.0)
    for fa, fb in zip(a, b):
        assert np.array_equal(fa.vertices, fb.vertices) and np.array_equal(fa.faces, fb.faces)


def test_far_patches_take_the_piece_of_their_low_res_tet():
    anim = split_block((4, 2, 2), spacing=0.5)
    pieces = extract_crack(anim).tet_piece
    e = sphere(radius=0.3, centre=(1.5, 0.5, 0.5))  # wholly in the half x > 1
    refined = plane_crack((5.0, 0.5, 0.5), (1.0, 0.0, 0.0))  # misses E
    frags = assemble(e, refined, anim)
    right = pieces[anim.rest_positions[anim.tets].mean(axis=1)[:, 0] > 1.0][0]
    assert [f.piece for f in frags] == [int(right)]
    assert len(frags[0].faces) == len(e.faces)


def test_a_crack_that_does_not_separate_its_pieces_is_an_error():
    e = sphere()
    refined = plane_crack((1.0, 0.5, 0.51), (0.0, 0.1, 1.0))
    pieces = np.array(refined.face_pieces)
    middle = np.argmin(np.linalg.norm(refined.vertices[refined.faces].mean(axis=1) - [1.0, 0.5, 0.51], axis=1))
    pieces[middle] = pieces[middle][::-1]
    bad = crack(refined.vertices, refined.faces, pieces)
    with pytest.raises(AssembleError, match="crack face .* says piece"):
        assemble(e, bad, BLOCK)


def test_bad_exterior_surfaces_are_named():
    e = sphere()
    with pytest.raises(SurfaceError, match="only one face"):
        assemble(Surface.from_arrays(e.vertices, e.faces[:-1]), plane_crack((1, 0.5, 0.5), (1, 0, 0)), BLOCK)
    F = e.faces.copy()
    F[0] = F[0][::-1]
    with pytest.raises(SurfaceError, match="orientations disagree"):
        assemble(Surface.from_arrays(e.vertices, F), plane_crack((1, 0.5, 0.5), (1, 0, 0)), BLOCK)
    other = sphere(centre=(1.2, 0.5, 0.5))
    both = Surface.from_arrays(
        np.concatenate([e.vertices, other.vertices]), np.concatenate([e.faces, other.faces + len(e.vertices)]), name="two spheres"
    )
    with pytest.raises(SurfaceError, match="two spheres: .*intersect each other"):
        assemble(both, plane_crack((1, 0.5, 0.5), (1, 0, 0)), BLOCK)


def test_validation_reports_and_raises():
    e = sphere()
    refined = plane_crack((1.0, 0.5, 0.5), (0.2, 0.1, 1.0))
    frags = assemble(e, refined, BLOCK)
    broken = Fragments(
        fragments=[frags[0], type(frags[1])(**{**frags[1].__dict__, "faces": frags[1].faces[:-1]})],
        exterior_volume=frags.exterior_volume,
    )
    report = validate_fragments(broken, e)
    assert not report.ok
    assert any("fragment 1" in p and "only one face" in p for p in report.problems)
    with pytest.raises(AssembleError, match="invalid fragments"):
        validate_fragments(broken, e, raise_on_error=True)
    half = Fragments(fragments=[frags[0]], exterior_volume=frags.exterior_volume)
    assert any("volumes sum" in p for p in validate_fragments(half).problems)


def test_validation_codes_say_which_property_failed():
    """The report's closed / manifold come from the problems' codes, not their words."""
    frags = assemble(sphere(), plane_crack((1.0, 0.5, 0.5), (0.2, 0.1, 1.0)), BLOCK)
    f = frags[1]
    n = len(f.vertices)

    def report(vertices, faces):  # noqa: ANN001, ANN202
        return validate_fragments(Fragments(fragments=[type(f)(**{**f.__dict__, "vertices": vertices, "faces": faces})]))

    assert report(f.vertices, f.faces).problems == []
    opened = report(f.vertices, f.faces[:-1])
    assert [p.code for p in opened.problems] == ["open"] and not opened.closed and opened.manifold
    # A second copy sharing one vertex with the first: closed, but pinched at that vertex.
    second = f.faces + n
    second[second == n] = 0
    pinched = report(np.concatenate([f.vertices, f.vertices + 3.0]), np.concatenate([f.faces, second]))
    assert "non_manifold_vertex" in {p.code for p in pinched.problems} and pinched.closed and not pinched.manifold
    fin = report(np.concatenate([f.vertices, [[9.0, 9.0, 9.0]]]), np.concatenate([f.faces, [[*f.faces[0][:2], n]]]))
    assert {"non_manifold_edge", "open"} <= {p.code for p in fin.problems} and not fin.closed and not fin.manifold
    half = Fragments(fragments=[frags[0]], exterior_volume=frags.exterior_volume)
    assert [p.code for p in validate_fragments(half).problems] == ["volume"]


SHAPES = {"sphere": sphere, "torus": torus, "box": box}


@settings(max_examples=12, deadline=None, derandomize=True)
@given(
    shape=st.sampled_from(sorted(SHAPES)),
    point=st.tuples(*[st.floats(-0.15, 0.15)] * 3),
    normal=st.tuples(*[st.floats(-1, 1)] * 3).filter(lambda v: np.linalg.norm(v) > 0.3),
    kind=st.sampled_from(["plane", "sphere", "wavy", "junction"]),
)
def test_random_cracks_cut_every_shape_validly(shape, point, normal, kind):
    e = SHAPES[shape]()
    c = np.array([1.0, 0.5, 0.5]) + np.array(point)
    if kind == "plane":
        refined = plane_crack(c, normal)
    elif kind == "junction":
        refined = junction_crack(3, centre=c, phase=float(normal[0]) * 3)
    elif kind == "sphere":
        import trimesh

        m = trimesh.creation.icosphere(subdivisions=1, radius=0.2 + 0.1 * abs(normal[1]))
        refined = crack(np.asarray(m.vertices) + c, m.faces, np.tile([1, 0], (len(m.faces), 1)))
    else:
        from assemble_cases import sheet

        amp = 0.1 * normal[2]
        V, F, P = sheet(12, 12, lambda s, t: np.array([2 * s, t * 1.2 - 0.1, c[2] + amp * np.sin(6 * s) * np.cos(5 * t)]), (0, 1))
        refined = crack(V, F, P)
    frags = assemble(e, refined, BLOCK)
    check(frags, e, refined)
