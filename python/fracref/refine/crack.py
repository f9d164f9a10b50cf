"""The refined crack network: the output of stage ③ and the input of ④ and ⑤."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import os
from pathlib import Path

from .. import _core
from ..atomic import atomic_file
from ..errors import InputError
from ..lowres.animation import LowresAnimation

__all__ = ["RefinedCrack", "VERTEX_KINDS", "crack_intersections"]

VERTEX_KINDS = ("interior", "junction", "boundary", "tip")
"""Names of the vertex kind codes: free in a sheet, on a junction curve, on a sheet boundary on
the cage surface, on a partial-crack tip."""


@dataclass(frozen=True, eq=False)
class RefinedCrack:
    """A non-manifold triangle mesh in material space.

    Face ``k`` separates pieces ``face_pieces[k] = (p, q)``; its normal points from the side of
    ``p`` (low-res tet ``face_tets[k, 0]``) into the side of ``q`` (``face_tets[k, 1]``).
    """

    vertices: np.ndarray
    """(V, 3) float64 material-space positions."""
    faces: np.ndarray
    """(F, 3) int64 triangles."""
    face_pieces: np.ndarray
    """(F, 2) int64 pieces on the two sides (equal for a slit)."""
    face_tets: np.ndarray
    """(F, 2) int64 low-res tets on the two sides."""
    face_times: np.ndarray
    """(F,) float64 separation time (that of the low-res face it came from)."""
    face_source: np.ndarray
    """(F,) int64 the low-res crack face (row of :class:`fracref.lowres.Crack`) it descends from."""
    vertex_source_face: np.ndarray
    """(V,) int64 the low-res crack face each vertex corresponds to."""
    vertex_source_bary: np.ndarray
    """(V, 3) float64 barycentric coordinates of that point in its low-res face."""
    vertex_kind: np.ndarray
    """(V,) uint8 codes into :data:`VERTEX_KINDS`."""

    @classmethod
    def from_dict(cls, d: dict) -> RefinedCrack:
        """Build from the dict of arrays ``fracref._core`` returns."""
        fields = {k: d[k] for k in cls.__dataclass_fields__}
        for v in fields.values():
            v.setflags(write=False)
        return cls(**fields)

    @classmethod
    def unrefined(cls, anim: LowresAnimation) -> RefinedCrack:
        """The low-res crack of ``anim`` as a refined crack, unchanged (no refinement)."""
        return cls.from_dict(anim.core.unrefined_crack())

    def face_areas(self) -> np.ndarray:
        """(F,) area of each face."""
        p = self.vertices[self.faces]
        return 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)

    def problems(self) -> list[str]:
        """Every broken invariant, as messages; empty when the crack is valid.

        Checks shapes, index ranges, non-degenerate and non-duplicate faces, used vertices,
        kind codes, finite times and correspondences that are points of a triangle
        (barycentric coordinates ≥ 0 summing to 1). Intersections are checked separately by
        :func:`crack_intersections`.
        """
        out: list[str] = []
        nv, nf = len(self.vertices), len(self.faces)
        shapes = {
            "vertices": (self.vertices, (nv, 3)),
            "faces": (self.faces, (nf, 3)),
            "face_pieces": (self.face_pieces, (nf, 2)),
            "face_tets": (self.face_tets, (nf, 2)),
            "face_times": (self.face_times, (nf,)),
            "face_source": (self.face_source, (nf,)),
            "vertex_source_face": (self.vertex_source_face, (nv,)),
            "vertex_source_bary": (self.vertex_source_bary, (nv, 3)),
            "vertex_kind": (self.vertex_kind, (nv,)),
        }
        for name, (a, shape) in shapes.items():
            if a.shape != shape:
                out.append(f"{name} has shape {a.shape}, expected {shape}")
        if out:
            return out
        f = self.faces
        if nf and (f.min() < 0 or f.max() >= nv):
            out.append(f"faces refer to vertices outside 0..{nv - 1}")
            return out
        same = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 0] == f[:, 2])
        if same.any():
            out.append(f"face {int(np.flatnonzero(same)[0])} repeats a vertex")
        zero = ~(self.face_areas() > 0)
        if zero.any():
            out.append(f"face {int(np.flatnonzero(zero)[0])} has zero area")
        if nf and len(np.unique(np.sort(f, axis=1), axis=0)) != nf:
            out.append("two faces use the same three vertices")
        used = np.zeros(nv, dtype=bool)
        used[f.reshape(-1)] = True
        if not used.all():
            out.append(f"vertex {int(np.flatnonzero(~used)[0])} is used by no face")
        if (self.vertex_kind > 3).any():
            out.append(f"vertex {int(np.flatnonzero(self.vertex_kind > 3)[0])} has an unknown kind code")
        if not np.isfinite(self.face_times).all():
            out.append("a face has a non-finite separation time")
        w = self.vertex_source_bary
        bad = (w < -1e-9).any(axis=1) | (np.abs(w.sum(axis=1) - 1.0) > 1e-9)
        if bad.any():
            out.append(f"vertex {int(np.flatnonzero(bad)[0])}: its correspondence is not a point of a triangle")
        return out

    def validate(self) -> None:
        """Raise :class:`~fracref.InputError` naming the first broken invariant, if any."""
        problems = self.problems()
        if problems:
            more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
            raise InputError(f"invalid refined crack: {problems[0]}{more}")

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the crack alone, for inspection, atomically; the format follows the extension.

        - ``.ply`` (binary): per vertex x, y, z, ``kind`` (code into :data:`VERTEX_KINDS`) and
          ``source_face``; per face its corners, ``piece0``/``piece1`` (the sides),
          ``tet0``/``tet1``, ``time`` (separation time) and ``source`` (low-res face).
        - ``.obj``: vertices and faces, one group ``sides_P_Q`` per pair of sides (OBJ has no
          per-face numbers: use PLY for times).
        """
        target = Path(path)
        ext = target.suffix.lower()
        if ext not in (".ply", ".obj"):
            raise InputError(f"{target}: unknown crack format {ext!r}; use .ply or .obj")
        with atomic_file(target, suffix=ext) as tmp:
            if ext == ".ply":
                self._write_ply(tmp)
            else:
                self._write_obj(tmp)
        return target

    def _write_ply(self, path: Path) -> None:
        nv, nf = len(self.vertices), len(self.faces)
        vt = np.dtype([("x", "<f8"), ("y", "<f8"), ("z", "<f8"), ("kind", "u1"), ("source_face", "<i4")])
        ft = np.dtype([("n", "u1"), ("v", "<i4", (3,)), ("piece0", "<i4"), ("piece1", "<i4"),
                       ("tet0", "<i4"), ("tet1", "<i4"), ("time", "<f8"), ("source", "<i4")])
        v = np.empty(nv, dtype=vt)
        v["x"], v["y"], v["z"] = self.vertices.T
        v["kind"] = self.vertex_kind
        v["source_face"] = self.vertex_source_face
        f = np.empty(nf, dtype=ft)
        f["n"] = 3
        f["v"] = self.faces
        f["piece0"], f["piece1"] = self.face_pieces.T
        f["tet0"], f["tet1"] = self.face_tets.T
        f["time"] = self.face_times
        f["source"] = self.face_source
        header = (
            "ply\nformat binary_little_endian 1.0\ncomment fracref refined crack\n"
            f"element vertex {nv}\nproperty double x\nproperty double y\nproperty double z\n"
            "property uchar kind\nproperty int source_face\n"
            f"element face {nf}\nproperty list uchar int vertex_indices\n"
            "property int piece0\nproperty int piece1\nproperty int tet0\nproperty int tet1\n"
            "property double time\nproperty int source\nend_header\n"
        )
        with open(path, "wb") as out:
            out.write(header.encode("ascii"))
            out.write(v.tobytes())
            out.write(f.tobytes())

    def _write_obj(self, path: Path) -> None:
        with open(path, "w", encoding="ascii") as out:
            out.write("# fracref refined crack; per-face times and tets are in the PLY export\n")
            np.savetxt(out, self.vertices, fmt="v %.17g %.17g %.17g")
            pairs = self.face_pieces
            for p, q in np.unique(pairs, axis=0):
                out.write(f"g sides_{p}_{q}\n")
                sel = (pairs[:, 0] == p) & (pairs[:, 1] == q)
                np.savetxt(out, self.faces[sel] + 1, fmt="f %d %d %d")


def crack_intersections(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Every intersecting face pair ``(i, j)``, ``i < j``, of a triangle mesh: a (k, 2) int64
    array, empty when intersection-free. Exact predicates; faces sharing a vertex or an edge
    intersect only if they overlap beyond it."""
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int64)
    if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
        raise InputError(f"vertices must be (n, 3) and faces (m, 3), got {v.shape} and {f.shape}")
    if len(f) and (f.min() < 0 or f.max() >= len(v)):
        raise InputError(f"faces refer to vertices outside 0..{len(v) - 1}")
    return _core.self_intersections(v, f)
