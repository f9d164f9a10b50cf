"""The refined crack leaves the low-res faces where the material pulls it (issue: crack detail).

Measured from the exported USD alone (fracture subset, `rest` primvar), the way
../shared/tools/crack_departure.py measures it: distances of the fracture faces to the low-res
crack faces in units of ℓ (the mean low-res crack edge), mean strength and area of the crack.
"""

from __future__ import annotations

import numpy as np
import pytest
from pxr import Usd, UsdGeom

from fracref.config import Settings
from fracref.lowres import split_block
from fracref.pipeline import refine
from fracref.shapes import icosphere
from fracref.surface import Surface


@pytest.fixture(scope="module")
def wavy():
    """A unit block of 8³ cubes broken in two along a wavy staircase, and a ball E inside."""
    anim = split_block((8, 8, 8), spacing=1.0 / 8, label=lambda c: (c[:, 0] + 0.15 * np.sin(6 * c[:, 1]) >= 0.5).astype(int),
                       frames=5, separate_at=0.5, speed=0.3)
    V, F = icosphere(3)
    return anim, Surface.from_arrays(V * 0.42 + 0.5, F, name="ball")


def _fracture(usd: str) -> tuple[np.ndarray, np.ndarray]:
    """Centroids and areas of every fracture face in the USD's rest pose."""
    stage = Usd.Stage.Open(usd)
    cents, areas = [], []
    for prim in stage.Traverse():
        if not prim.IsA(UsdGeom.Mesh):
            continue
        mesh = UsdGeom.Mesh(prim)
        F = np.array(mesh.GetFaceVertexIndicesAttr().Get()).reshape(-1, 3)
        R = np.array(UsdGeom.PrimvarsAPI(mesh).GetPrimvar("rest").Get(), float)
        for s in UsdGeom.Subset.GetAllGeomSubsets(mesh):
            if s.GetPrim().GetName() == "fracture":
                p = R[F[np.array(s.GetIndicesAttr().Get(), int)]]
                cents.append(p.mean(axis=1))
                areas.append(0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1))
    return np.concatenate(cents), np.concatenate(areas)


def _distance_to(points: np.ndarray, V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Distance of each point to the triangle set (V, F), through a dense sampling of it."""
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(0)
    p = V[F]
    area = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
    n = 200_000
    k = rng.choice(len(F), n, p=area / area.sum())
    r1, r2 = np.sqrt(rng.random(n)), rng.random(n)
    S = (1 - r1)[:, None] * p[k, 0] + (r1 * (1 - r2))[:, None] * p[k, 1] + (r1 * r2)[:, None] * p[k, 2]
    return cKDTree(S).query(points)[0]


def _run(anim, E, preset, tmp_path):
    s = Settings()
    s.strength.preset = preset
    s.refine.vertex_budget = 3000
    s.output.usd = str(tmp_path / f"{preset}.usdc")
    result = refine(anim, surface=E, settings=s)
    assert result.report["validation"]["problems"] == [] and result.report["validation"]["crack_intersecting_pairs"] == 0
    C, A = _fracture(s.output.usd)
    crack = result.crack
    ell = float(np.mean([np.linalg.norm(crack.vertices[f[i]] - crack.vertices[f[(i + 1) % 3]]) for f in crack.faces for i in range(3)]))
    return result, C, A, ell


def test_rock_crack_departs_from_the_lowres_faces_and_finds_weak_rock(wavy, tmp_path):
    anim, E = wavy
    result, C, A, ell = _run(anim, E, "rock", tmp_path)
    d = _distance_to(C, result.crack.vertices, result.crack.faces) / ell
    assert np.sqrt(np.mean(d**2)) >= 0.25, f"RMS departure {np.sqrt(np.mean(d ** 2)):.3f} ℓ"
    assert np.quantile(d, 0.9) >= 0.4
    m = result.report["mean_strength"]
    assert m["refined"] <= 0.75 * m["lowres"], m


def test_uniform_smooths_and_rock_roughens(wavy, tmp_path):
    anim, E = wavy
    # Both sides of every crack face appear once per fragment: half the area is the crack's.
    _, _, A_uniform, _ = _run(anim, E, "uniform", tmp_path)
    result, _, A_rock, _ = _run(anim, E, "rock", tmp_path)
    crack = result.crack
    p = crack.vertices[crack.faces]
    from fracref.pipeline import _crack_inside

    inside = _crack_inside(result.surface, crack.vertices, crack.faces)
    lowres_area = float((0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1))[inside].sum())
    assert A_uniform.sum() / 2 <= lowres_area
    assert A_rock.sum() > A_uniform.sum() * 1.05


def test_a_near_contact_after_travelling_is_refined_again_with_less_travel(wavy, monkeypatch):
    """Assembly refusing a crack that touches E without crossing it makes the pipeline refine
    again with half the travel sweeps, down to none; the result is valid and says so."""
    import fracref.assemble as assemble_module
    from fracref.assemble import DegenerateCrackError

    anim, E = wavy
    real = assemble_module.assemble
    seen = []

    def fussy(E, refined, *args, **kwargs):  # noqa: ANN001, ANN202, N803
        seen.append(len(refined.vertices))
        if len(seen) < 3:
            raise DegenerateCrackError("the crack stays in a degenerate position (test)")
        return real(E, refined, *args, **kwargs)

    monkeypatch.setattr(assemble_module, "assemble", fussy)
    s = Settings()
    s.refine.vertex_budget = 1500
    result = refine(anim, surface=E, settings=s)
    assert result.report["refine"]["travel_retried_from"] == [4, 2]
    assert result.report["refine"]["travel_sweeps"] == 1
    assert result.report["validation"]["problems"] == []
    # Down to no travel, then the error stands.
    seen.clear()
    monkeypatch.setattr(assemble_module, "assemble", lambda *a, **k: (_ for _ in ()).throw(DegenerateCrackError("always")))
    with pytest.raises(DegenerateCrackError):
        refine(anim, surface=E, settings=s)
