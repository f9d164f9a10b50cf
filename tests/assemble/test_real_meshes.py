"""Every closed mesh SOURCES.md lists as watertight, cut by planar cracks and a junction network.

Meshes up to ``FRACREF_REAL_MESH_FACES`` faces (default 30 000) run in the default suite; set it
higher to run them all. Meshes that are watertight but not manifold (a pinched vertex) must be
refused with a clear error instead, and so must a watertight mesh that intersects itself.
"""

from __future__ import annotations

import os
import re

import numpy as np
import pytest

from assemble_cases import enclosing_block, junction_crack, plane_crack
from fracref.assemble import assemble, validate_fragments
from fracref.surface import SurfaceError, load_surface
from meshes import MESHES, mesh_path

LIMIT = int(os.environ.get("FRACREF_REAL_MESH_FACES", "30000"))


def watertight_rows() -> list[tuple[str, int, bool, bool]]:
    """(file, faces, manifold, outward) for every watertight row of SOURCES.md."""
    path = MESHES / "SOURCES.md"
    if not path.is_file():
        return []
    rows = []
    for line in path.read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) < 13 or not re.match(r".+\.(obj|off|ply|stl)$", cells[0]):
            continue
        if cells[5] != "yes":
            continue
        manifold = cells[9] == "0" and cells[10] == "0"
        rows.append((cells[0], int(cells[3]), manifold, cells[12] == "yes"))
    return rows


ROWS = watertight_rows()
SMALL = [r for r in ROWS if r[1] <= LIMIT] or [("bunny_odedstein.obj", 6598, True, True)]


@pytest.mark.parametrize("name,faces,manifold,outward", SMALL, ids=[r[0] for r in SMALL])
def test_watertight_meshes_cut_into_valid_fragments(name, faces, manifold, outward):
    path = mesh_path(name)
    if not manifold:
        with pytest.raises(SurfaceError, match="single point|2-manifold"):
            load_surface(path)
        return
    # An inward mesh is the one case repair exists for.
    surface = load_surface(path, repair=not outward)
    lo, hi = surface.bounds()
    centre = (lo + hi) / 2 + 0.0123 * (hi - lo)
    size = float(np.linalg.norm(hi - lo))
    anim = enclosing_block(surface)
    if surface.problems(self_intersections=True):
        # Watertight is not enough (wingnut_odedstein.obj has a folded face): refused, named.
        with pytest.raises(SurfaceError, match="intersect each other"):
            assemble(surface, plane_crack(centre, (1.0, 0.0, 0.0), half=size), anim)
        return
    cracks = [
        plane_crack(centre, (1.0, 0.2, 0.1), half=size, n=6),
        plane_crack(centre - 0.2 * (hi - lo), (0.1, 1.0, 0.3), half=size, n=6),
        junction_crack(3, centre=centre, r=size, n=12),
    ]
    for refined in cracks:
        frags = assemble(surface, refined, anim)
        assert len(frags) >= 2
        report = validate_fragments(frags, surface)
        assert report.ok, report.problems
