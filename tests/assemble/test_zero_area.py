"""Assembly never emits zero-area faces: slivers of the cut are flipped away, and the
validation reports any that are left (as exported: vertices rounded to float32)."""

from __future__ import annotations

import numpy as np
import pytest

from assemble_cases import plane_crack, single_piece_block, sphere
from fracref.assemble import Fragments, assemble, validate_fragments
from fracref.assemble.assemble import SLIVER, ZERO, _areas2, _collapse_needles, _flip_slivers, _zero_area_faces
from fracref.assemble.fragments import Fragment

BLOCK = single_piece_block()


def zero_area(frags: Fragments) -> int:
    return sum(_zero_area_faces(f.vertices, f.faces) for f in frags)


@pytest.mark.parametrize("offset", [3e-12, 2e-10, 1e-8])
def test_a_cut_passing_a_hair_from_e_vertices_leaves_no_zero_area_face(offset):
    e = sphere(centre=(1.0, 0.5, 0.5))
    # The plane runs `offset` beside an E vertex: its cut triangles have a corner almost on the cut.
    x = e.vertices[np.argmin(np.abs(e.vertices[:, 0] - 1.05)), 0] + offset
    frags = assemble(e, plane_crack((x, 0.5, 0.5), (1.0, 0.0, 0.0)), BLOCK)
    report = validate_fragments(frags, e)
    assert report.ok, report.problems
    assert zero_area(frags) == 0
    assert report.total_volume == pytest.approx(e.volume(), rel=1e-9)
    # UVs are the corners' (x, y) on E: still true on the faces the flips touched.
    for f in frags:
        ext = f.face_kind == 0
        assert np.allclose(f.corner_uv[ext], f.vertices[f.faces[ext]][:, :, :2], atol=1e-6)


def test_a_sliver_is_flipped_without_moving_a_vertex():
    # A square pyramid whose base is split through a point a hair from the base diagonal.
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0.5, 0.5 - 1e-12, 0], [0.5, 0.5, 1.0]])
    # The base faces down; (2, 4, 0) is a sliver along the diagonal 0–2; then the four sides.
    F = np.array([[0, 4, 1], [1, 4, 2], [2, 4, 0], [0, 3, 2], [0, 1, 5], [1, 2, 5], [2, 3, 5], [3, 0, 5]])
    frag = Fragment(0, V, F, np.zeros(len(F), np.uint8), np.arange(len(F)), np.full(len(V), -1))
    before = frag.volume()
    assert _zero_area_faces(V, F) == 1
    kind, source, faces = frag.face_kind.copy(), frag.face_source.copy(), F.copy()
    changed = _flip_slivers(V, faces, kind, source)
    assert len(changed) == 2 and _zero_area_faces(V, faces) == 0
    flipped = Fragments([Fragment(0, V, faces, kind, source, frag.vertex_crack_face)])
    assert validate_fragments(flipped).ok
    assert flipped[0].volume() == pytest.approx(before, rel=1e-12)


def test_the_validation_reports_zero_area_faces():
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [0.5, 0.5 + 1e-13, 0]])
    # A tetrahedron whose bottom face is split at a point on its edge: two faces, one a sliver.
    F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 4, 3], [4, 2, 3], [1, 2, 4]])
    frags = Fragments([Fragment(0, V, F, np.zeros(6, np.uint8), np.arange(6), np.full(5, -1))])
    problems = validate_fragments(frags).problems
    assert any("zero-area face" in p for p in problems)


def test_a_needle_is_collapsed_keeping_the_crack_vertex():
    # An octahedron with one vertex doubled a hair away: the faces between the two are needles.
    V = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1], [0, 0, 1 - 1e-11]], dtype=float)
    # The faces 1-3-4 and 3-0-4 of the upper half use the double 6; the needles 1-6-4, 6-0-4 close it.
    F = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 6], [3, 0, 6], [1, 6, 4], [6, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]])
    crack_face = np.array([-1, -1, -1, -1, -1, -1, 7])  # vertex 6 is a crack vertex, 4 an E vertex
    frag = Fragment(0, V, F, np.zeros(len(F), np.uint8), np.arange(len(F)), crack_face)
    assert validate_fragments(Fragments([frag])).problems == ["fragment 0 (piece 0): 2 zero-area face(s) (as exported in float32)"]
    kind, source = frag.face_kind.copy(), frag.face_source.copy()
    V2, F2, kind2, source2, crack2, alive, touched = _collapse_needles(V, F.copy(), kind, source, crack_face)
    assert len(V2) == 6 and len(F2) == 8 and alive.sum() == 8 and touched.sum() == 2
    assert crack2.tolist().count(7) == 1 and [0, 0, 1 - 1e-11] in V2.tolist()  # the crack vertex stayed
    out = Fragments([Fragment(0, V2, F2, kind2, source2, crack2)])
    assert validate_fragments(out).ok
    assert out[0].volume() == pytest.approx(4 / 3, rel=1e-9)


def test_a_flip_never_makes_a_face_of_three_collinear_cut_points():
    # Three points of one cut line, P, M and far R (M between), and an E vertex Q a few
    # micrometres from P and M: the small triangle (P, M, Q) is a sliver by area, its longest
    # edge M–Q, and across it lies (Q, M, R). Flipping M–Q would make (P, M, R): zero-area in
    # float64, though rounding to float32 lifts M off the line (as USD stores it, it looks
    # fine). Seen on the default E of the pipeline block, where such a face then blocked the
    # collapse of the real needle beside it (every move of its corners looked like a fold).
    base = np.array([1.0, 0.002011844635, 0.997988155365])
    P = base + np.array([8.2063e-6, 6.42e-8, 0.0])
    direction = np.array([4.15e-8, 8.1172e-6, 0.0])
    M, R = P + direction, P + 3600 * direction
    Q = base
    far = [base + [0.0, 0.0, -1.0], base + [-1.0, 0.0, 0.0]]
    V = np.array([P, M, Q, R, *far])
    F = np.array([[0, 1, 2], [2, 1, 3], [2, 3, 4], [4, 5, 2]])
    assert _areas2(V, F[:1])[0] <= SLIVER  # the extent is about 1
    assert _areas2(V, np.array([[0, 1, 3]]))[0] <= ZERO <= _areas2(V.astype(np.float32).astype(float), np.array([[0, 1, 3]]))[0]
    faces, kind, source = F.copy(), np.zeros(len(F), np.uint8), np.arange(len(F))
    _flip_slivers(V, faces, kind, source)
    assert (_areas2(V, faces) > ZERO).all(), faces.tolist()


def test_a_cluster_of_cut_points_nanometres_apart_is_collapsed_whole():
    # An octahedron whose face 0-2-4 is split around a point a, and again around b and c, each
    # a nanometre from a: in float32 the three are one point, so the small triangle (a, b, c)
    # and the needles beside it are all zero-area. Each collapse moves a needle that already
    # was a sliver; refusing it for being one (as if the collapse had made it) left them all.
    V = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=float)
    a = (V[0] + V[2] + V[4]) / 3
    V = np.vstack([V, a, a + [1e-9, 0, 0], a + [0, 1e-9, 0]])
    F = np.array([[0, 2, 6], [2, 4, 6], [4, 0, 6], [0, 2, 7], [6, 0, 7], [2, 6, 8], [6, 7, 8], [7, 2, 8],
                  [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]])
    F = np.delete(F, 0, axis=0)  # face 0-2-6 was split by 7 and 8
    frag = Fragment(0, V, F, np.zeros(len(F), np.uint8), np.arange(len(F)), np.full(len(V), -1))
    assert validate_fragments(Fragments([frag])).problems != []  # closed, but zero-area faces
    V2, F2, kind2, source2, crack2, alive, touched = _collapse_needles(V, F.copy(), frag.face_kind.copy(), frag.face_source.copy(), frag.vertex_crack_face)
    out = Fragments([Fragment(0, V2, F2, kind2, source2, crack2)])
    assert validate_fragments(out).ok, validate_fragments(out).problems
    assert len(V2) == 7 and len(F2) == 10
    assert out[0].volume() == pytest.approx(4 / 3, rel=1e-9)
