"""The real test meshes of ../shared/data/meshes (see its SOURCES.md), never copied here.

Tests that need one call :func:`mesh_path`, which skips the test cleanly when the folder or the
file is absent. ``FRACREF_MESHES`` overrides the folder.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
MESHES = Path(os.environ.get("FRACREF_MESHES", ROOT.parent / "shared" / "data" / "meshes"))


def mesh_path(name: str) -> Path:
    """The path of a shared mesh, or skip the calling test when it is not there."""
    path = MESHES / name
    if not path.is_file():
        pytest.skip(f"shared mesh {name} not found in {MESHES}")
    return path
