"""Shared meshes that once failed the whole pipeline (issue #21), run as ``bench/meshes.py``
runs them; each test skips cleanly when the shared mesh folder is absent."""

from __future__ import annotations

from fracref.config import Settings
from fracref.pipeline import refine
from fracref.sim import simulate
from meshes import mesh_path


def test_scorpion_repaired_gives_valid_fragments(tmp_path):
    """Self-intersecting, repaired. Its flat bottom lies on a lattice plane of the tet mesh, so
    the cage and E meet there, and a sheet and a slit of the drop end on it along shared edges:
    assembly found one crack face on both sides of one cell (PieceConflict) until those edges
    were pushed out with the sheets' free boundaries."""
    path = mesh_path("scorpion_odedstein.obj")
    anim = simulate(str(path), scenario="drop", tets=900, repair=True)
    settings = Settings()
    settings.strength.preset = "rock"
    settings.refine.vertex_budget = 6000
    result = refine(anim, surface=str(path), settings=settings, repair=True)
    v = result.report["validation"]
    assert v["problems"] == []
    assert v["crack_intersecting_pairs"] == 0 and v["max_gap_before_fracture"] == 0.0
    assert result.report["fragments"] >= 2
