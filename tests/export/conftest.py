"""A small bound scene shared by the export tests."""

from __future__ import annotations

from dataclasses import dataclass

import pytest
from blockfragments import block_fragments

from fracref.assemble import Fragments
from fracref.lowres import LowresAnimation, extract_crack, split_block
from fracref.refine import RefinedCrack
from fracref.rig import Rig, bind
from regions import thirds


@dataclass
class Scene:
    anim: LowresAnimation
    fragments: Fragments
    rig: Rig


@pytest.fixture
def scene() -> Scene:
    """Three pieces of a 2 × 2 × 1 block, 9 frames, exterior UVs from E."""
    anim = split_block((4, 4, 2), spacing=0.5, label=thirds, frames=9, separate_at=[0.2, 0.4, 0.6], meta={"units": "cm"})
    crack = extract_crack(anim)
    frags = block_fragments(anim, crack, levels=1, uv=True)
    return Scene(anim, frags, bind(frags, RefinedCrack.unrefined(anim), crack, anim))
