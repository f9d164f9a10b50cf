"""The lattice tet mesh: orientation, connectivity, enclosure, volume; tet mesh files."""

from __future__ import annotations

import meshio
import numpy as np
import pytest

from fracref import InputError
from fracref.shapes import icosphere
from fracref.sim import interior_faces, load_tetmesh, tetmesh
from fracref.surface import Surface, SurfaceError


def ball(level: int = 3, r: float = 0.1) -> Surface:
    V, F = icosphere(level)
    return Surface.from_arrays(V * r, F, name="ball")


def signed_volumes(V: np.ndarray, T: np.ndarray) -> np.ndarray:
    e = V[T[:, 1:]] - V[T[:, :1]]
    return np.einsum("ij,ij->i", e[:, 0], np.cross(e[:, 1], e[:, 2])) / 6.0


def components(T: np.ndarray, n: int) -> int:
    pairs, _ = interior_faces(T, n)
    parent = np.arange(len(T))

    def find(x: int) -> int:
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    for a, b in pairs:
        ra, rb = find(a), find(b)
        parent[max(ra, rb)] = min(ra, rb)
    return len({find(t) for t in range(len(T))})


def test_lattice_is_positive_connected_and_encloses_the_surface():
    s = ball()
    V, T, frac = tetmesh(s, tets=400)
    assert 250 < len(T) < 600
    vol = signed_volumes(V, T)
    edge = np.linalg.norm(V[T[:, 0]] - V[T[:, 1]], axis=1).max()
    assert (vol > 1e-3 * edge**3).all()  # BCC tets are all congruent: far from degenerate
    assert components(T, len(V)) == 1
    # Every surface vertex lies in some tet (barycentric coordinates all ≥ 0).
    P = s.vertices
    A = V[T[:, 0]]
    M = np.stack([V[T[:, k]] - A for k in (1, 2, 3)], axis=-1)  # (T, 3, 3)
    Minv = np.linalg.inv(M)
    lam = np.einsum("tij,ptj->pti", Minv, P[:, None, :] - A[None])
    inside = (lam >= -1e-9).all(-1) & (lam.sum(-1) <= 1 + 1e-9)
    assert inside.any(axis=1).all()
    # The inside-weighted volume is the solid's.
    assert (frac >= 0).all() and (frac <= 1).all()
    assert (vol * frac).sum() == pytest.approx(s.volume(), rel=0.05)
    for a in (V, T, frac):
        assert not a.flags.writeable


def test_cell_size_and_tet_count_agree():
    s = ball()
    V, T, _ = tetmesh(s, tets=400)
    cell = np.linalg.norm(V[T[:, 0]] - V[T[:, 1]], axis=1).min()  # centre-to-centre = the cell
    V2, T2, _ = tetmesh(s, cell=float(cell))
    assert len(T2) == len(T)


def test_bad_requests_are_clear():
    s = ball(1)
    with pytest.raises(InputError, match="too few"):
        tetmesh(s, tets=5)
    with pytest.raises(InputError, match="more than"):
        tetmesh(s, cell=1e-5)
    with pytest.raises(InputError, match="not both"):
        tetmesh(s, tets=100, cell=0.1)
    open_ball = Surface.from_arrays(s.vertices, s.faces[:-1], name="open ball")
    with pytest.raises(SurfaceError, match="open ball: 3 edge.*only one face.*vertices"):
        tetmesh(open_ball, tets=100)


def test_tet_mesh_files_are_read_and_reoriented(tmp_path):
    V, T, _ = tetmesh(ball(2), tets=200)
    flipped = np.asarray(T).copy()
    flipped[::2] = flipped[::2][:, [1, 0, 2, 3]]
    path = tmp_path / "m.vtu"
    meshio.write(path, meshio.Mesh(np.asarray(V), [("tetra", flipped)]))
    V2, T2, frac = load_tetmesh(path)
    assert (signed_volumes(V2, T2) > 0).all()
    assert len(T2) == len(T) and (frac == 1).all()
    with pytest.raises(InputError, match="no such file"):
        load_tetmesh(tmp_path / "missing.vtu")
    tri = tmp_path / "tri.vtu"
    meshio.write(tri, meshio.Mesh(np.asarray(V), [("triangle", np.asarray(T)[:, :3])]))
    with pytest.raises(InputError, match="no tetrahedra"):
        load_tetmesh(tri)


@pytest.mark.parametrize("name", ["branch", "pot"])
def test_thin_builtins_mesh_into_one_component_near_the_requested_count(name):
    from fracref.surface import load_surface

    V, T, _ = tetmesh(load_surface(f"builtin:{name}"), tets=300)
    assert components(np.asarray(T), len(V)) == 1
    assert 200 <= len(T) <= 420
