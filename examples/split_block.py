"""Write a procedural low-res fracture animation: a block that breaks into pieces.

    python examples/split_block.py block.lowres.npz [--pieces 2|3] [--slit] [--pvd]

The block is a grid of Kuhn-subdivided cubes; the pieces drift apart after they separate. The
result is a valid ``.lowres.npz`` (see DESIGN.md §2.1) for ``fracref info`` and later stages.
"""

from __future__ import annotations

import argparse

import numpy as np

from fracref.lowres import save_lowres, save_pvd, split_block


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("output", help="the .lowres.npz (or, with --pvd, .pvd) file to write")
    ap.add_argument("--pieces", type=int, choices=(2, 3), default=3, help="two halves, or three pieces meeting at a junction")
    ap.add_argument("--slit", action="store_true", help="add a partial crack that never opens")
    ap.add_argument("--frames", type=int, default=31, help="number of frames over one second")
    ap.add_argument("--pvd", action="store_true", help="write a PVD + VTU series instead of .npz")
    args = ap.parse_args()

    def thirds(c: np.ndarray) -> np.ndarray:
        return np.where(c[:, 0] >= 2.0, 2, np.where(c[:, 1] >= 1.0, 1, 0))

    def halves(c: np.ndarray) -> np.ndarray:
        return (c[:, 0] >= 2.0).astype(int)

    def slit(f: np.ndarray) -> np.ndarray:
        return (np.abs(f[:, 2] - 1.0) < 1e-9) & (f[:, 0] < 1.0)

    anim = split_block(
        (8, 4, 4),
        spacing=0.5,
        label=thirds if args.pieces == 3 else halves,
        slit=slit if args.slit else None,
        frames=args.frames,
        separate_at=[0.3, 0.4, 0.5],
        speed=0.8,
    )
    path = save_pvd(anim, args.output) if args.pvd else save_lowres(anim, args.output)
    print(f"wrote {path}: {anim.node_count} nodes, {anim.tet_count} tets, {anim.frame_count} frames")


if __name__ == "__main__":
    main()
