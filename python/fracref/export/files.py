"""Stage ⑦, mesh files: per-frame OBJ / PLY sequences and rest-pose fragments (OBJ / PLY / STL).

Sequences: ``frame_0000.obj`` … (one per frame, ``frames.json`` lists their times). In OBJ each
fragment is a group ``g fragment_000`` whose faces use the materials ``exterior`` and
``fracture`` (``fracref.mtl``), with ``vt`` texture coordinates as in the USD ``st`` primvar.
PLY (binary) has no groups or materials, so every face carries two properties instead:
``fragment`` (int) and ``material`` (uchar: 0 exterior, 1 fracture; named in header comments).

Rest-pose fragments: ``fragment_000.obj`` … (one closed mesh each, in material space) plus
``fragments.json``: per fragment its file, piece, separation time, volume, centroid and
bounding box; and ``fragments.glb`` (glTF 2.0, one node per fragment, see :mod:`.gltf`).
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path
from typing import IO

import numpy as np

from .. import _core
from ..assemble import Fragments
from ..atomic import atomic_dir
from ..errors import InputError
from ..lowres import LowresAnimation
from ..rig import Rig
from .gltf import write_glb
from .usd import MaterialOptions, check_scene, stage_settings
from .uv import corner_st

__all__ = ["REST_FORMATS", "SEQUENCE_FORMATS", "write_fragments", "write_sequence"]

SEQUENCE_FORMATS = ("obj", "ply")
REST_FORMATS = ("obj", "ply", "stl")
MATERIALS = ("exterior", "fracture")

_MTL = "".join(
    f"newmtl {name}\nKd {c}\n\n" for name, c in (("exterior", "0.8 0.8 0.8"), ("fracture", "0.8 0.35 0.2"))
)


def _format(fmt: str, allowed: tuple[str, ...]) -> str:
    f = fmt.lower().lstrip(".")
    if f not in allowed:
        raise InputError(f"format = {fmt!r}: use one of {', '.join(allowed)}")
    return f


def _lines(row: str, values: np.ndarray) -> str:
    """``row`` formatted once per row of ``values``: one C-level ``%`` over the whole array
    (numpy.savetxt formats row by row in Python, ~20x slower on big meshes)."""
    return (row * len(values)) % tuple(values.ravel().tolist()) if len(values) else ""


def _obj_static(parts: list[tuple[str, int, np.ndarray, np.ndarray, np.ndarray]]) -> list[str]:
    """The per-fragment OBJ text that does not change between frames: texture coordinates,
    the group, materials and faces. ``parts``: (group name, vertex count, F (m, 3), face kind
    (m,), corner UVs (m, 3, 2))."""
    blocks = []
    v_off = t_off = 1
    for name, n, F, kind, uv in parts:
        text = [_lines("vt %.9g %.9g\n", uv.reshape(-1, 2)), f"g {name}\n"]
        corner = t_off + np.arange(3 * len(F)).reshape(-1, 3)
        for code, mat in enumerate(MATERIALS):
            rows = np.flatnonzero(kind == code)
            if not len(rows):
                continue
            both = np.empty((len(rows), 6), dtype=np.int64)
            both[:, 0::2] = F[rows] + v_off
            both[:, 1::2] = corner[rows]
            text += [f"usemtl {mat}\n", _lines("f %d/%d %d/%d %d/%d\n", both)]
        blocks.append("".join(text))
        v_off += n
        t_off += 3 * len(F)
    return blocks


def _write_obj(fh: IO[str], positions: list[np.ndarray], static: list[str], header: str) -> None:
    """One OBJ: per fragment its ``v`` lines (``positions``), then its static block."""
    fh.write(f"# {header}\nmtllib fracref.mtl\n")
    for V, block in zip(positions, static):
        fh.write(_lines("v %.9g %.9g %.9g\n", np.asarray(V, dtype=np.float64)))
        fh.write(block)


def _write_ply(fh: IO[bytes], parts: list[tuple[int, np.ndarray, np.ndarray, np.ndarray]], header: str) -> None:
    """``parts``: (fragment index, V (n, 3), F (m, 3), face kind (m,)); binary little-endian."""
    n = sum(len(p[1]) for p in parts)
    m = sum(len(p[2]) for p in parts)
    head = (
        "ply\nformat binary_little_endian 1.0\n"
        f"comment {header}\ncomment material 0 exterior\ncomment material 1 fracture\n"
        f"element vertex {n}\nproperty float x\nproperty float y\nproperty float z\n"
        f"element face {m}\nproperty list uchar int vertex_indices\nproperty int fragment\n"
        "property uchar material\nend_header\n"
    )
    fh.write(head.encode("ascii"))
    for _, V, _, _ in parts:
        fh.write(np.ascontiguousarray(V, dtype="<f4").tobytes())
    face_t = np.dtype([("n", "u1"), ("v", "<i4", (3,)), ("fragment", "<i4"), ("material", "u1")])
    off = 0
    for i, V, F, kind in parts:
        rec = np.empty(len(F), dtype=face_t)
        rec["n"] = 3
        rec["v"] = F + off
        rec["fragment"] = i
        rec["material"] = kind
        fh.write(rec.tobytes())
        off += len(V)


def _write_stl(fh: IO[bytes], V: np.ndarray, F: np.ndarray, header: str) -> None:
    c = V[F]
    n = np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    rec = np.zeros(len(F), dtype=np.dtype([("n", "<f4", (3,)), ("v", "<f4", (3, 3)), ("attr", "<u2")]))
    rec["n"] = n
    rec["v"] = c
    fh.write(header.encode("ascii")[:80].ljust(80, b" "))
    fh.write(np.uint32(len(F)).tobytes())
    fh.write(rec.tobytes())


def write_sequence(
    folder: str | os.PathLike[str],
    fragments: Fragments,
    rig: Rig,
    anim: LowresAnimation,
    *,
    format: str = "obj",  # noqa: A002
    progress: Callable[[int, int], None] | None = None,
    native: bool = True,
) -> Path:
    """Write one ``format`` file per frame into ``folder`` (created, or replaced whole once the
    new one is complete). A failure or an interruption leaves ``folder`` as it was.

    The native core formats and writes the frames in parallel (a batch of frames per call,
    ``progress`` after each batch); ``native=False`` is the reference writer in Python, one
    frame at a time (kept for comparison: the same files, positions to float32 precision).
    """
    fmt = _format(format, SEQUENCE_FORMATS)
    check_scene(fragments, rig, anim)
    st = corner_st(fragments)
    names = [f"fragment_{i:03d}" for i in range(len(fragments))]
    files = [{"file": f"frame_{k:04d}.{fmt}", "frame": k, "time": float(t)} for k, t in enumerate(anim.times)]
    with atomic_dir(folder) as tmp:
        if fmt == "obj":
            (tmp / "fracref.mtl").write_text(_MTL)
        if native:
            _native_frames(tmp, fmt, fragments, rig, anim, st, names, files, progress)
        else:
            _python_frames(tmp, fmt, fragments, rig, anim, st, names, files, progress)
        meta = {"format": fmt, "fps": anim.fps, "fragments": names, "frames": files}
        (tmp / "frames.json").write_text(json.dumps(meta, indent=1))
    return Path(folder)


def _header(entry: dict) -> str:
    return f"fracref frame {entry['frame']} time {entry['time']:.9g}"


def _native_frames(tmp: Path, fmt: str, fragments: Fragments, rig: Rig, anim: LowresAnimation, st: list[np.ndarray], names: list[str], files: list[dict], progress: Callable[[int, int], None] | None) -> None:
    """The frames, formatted and written by the native core, parallel over each batch."""
    offsets = np.ascontiguousarray(rig.offsets, dtype=np.int64)
    face_offsets = np.concatenate([[0], np.cumsum([len(f.faces) for f in fragments])]).astype(np.int64)
    faces = np.ascontiguousarray(np.concatenate([np.asarray(f.faces, dtype=np.int64).reshape(-1, 3) for f in fragments]))
    kind = np.ascontiguousarray(np.concatenate([np.asarray(f.face_kind, dtype=np.uint8) for f in fragments]))
    if fmt == "obj":
        uv = np.ascontiguousarray(np.concatenate([u.reshape(-1, 3, 2) for u in st]), dtype=np.float64)
        writer = _core.SequenceWriter(fmt, offsets, face_offsets, faces, kind, uv, names)
    else:
        writer = _core.SequenceWriter(fmt, offsets, face_offsets, faces, kind)
    batch = 2 * (os.cpu_count() or 1)
    for start in range(0, anim.frame_count, batch):
        chunk = files[start : start + batch]
        stop = start + len(chunk)
        frames = np.ascontiguousarray(anim.frames[start:stop], dtype=np.float64)
        times = np.ascontiguousarray(anim.times[start:stop], dtype=np.float64)
        writer.write(rig._native, frames, times, tmp, [e["file"] for e in chunk], [_header(e) for e in chunk])  # type: ignore[attr-defined]
        if progress is not None:
            for k in range(start, stop):
                progress(k + 1, anim.frame_count)


def _python_frames(tmp: Path, fmt: str, fragments: Fragments, rig: Rig, anim: LowresAnimation, st: list[np.ndarray], names: list[str], files: list[dict], progress: Callable[[int, int], None] | None) -> None:
    """The reference writer: each frame formatted in Python."""
    if fmt == "obj":
        static = _obj_static([(names[i], len(f.vertices), f.faces, np.asarray(f.face_kind), st[i]) for i, f in enumerate(fragments)])
    for k, _t, x in rig.frames(anim):
        entry = files[k]
        pos = rig.split(x)
        if fmt == "obj":
            with open(tmp / entry["file"], "w") as fh:
                _write_obj(fh, pos, static, _header(entry))
        else:
            with open(tmp / entry["file"], "wb") as fh:
                _write_ply(fh, [(i, pos[i], f.faces, f.face_kind) for i, f in enumerate(fragments)], _header(entry))
        if progress is not None:
            progress(k + 1, anim.frame_count)


def fragment_properties(V: np.ndarray, F: np.ndarray) -> dict:
    """Volume, centroid (of the solid) and bounding box of a closed, outward-oriented mesh."""
    c = V[F]
    vol6 = np.einsum("ij,ij->i", c[:, 0], np.cross(c[:, 1], c[:, 2]))
    vol = float(vol6.sum() / 6.0)
    centroid = (vol6[:, None] * c.sum(axis=1)).sum(axis=0) / (4.0 * vol6.sum()) if vol != 0 else V.mean(axis=0)
    return {
        "volume": vol,
        "centroid": [float(x) for x in centroid],
        "bbox": {"min": [float(x) for x in V.min(axis=0)], "max": [float(x) for x in V.max(axis=0)]},
    }


def separation_times(fragments: Fragments, rig: Rig, start: float = float("-inf")) -> list[dict]:
    """Per fragment, when its cracks open: over its crack vertices, the time each separates
    from its copy in the neighbouring fragment (the first finite switch time of the copies at
    that material position), its last (``separation_time``: the fragment is free) and its
    first (``first_crack_time``); None when no crack of it opens during the animation. A
    vertex that follows its piece from the start counts at ``start``."""
    rows, keys = [], []
    for i, f in enumerate(fragments):
        on = np.flatnonzero(np.asarray(f.vertex_crack_face) >= 0)
        rows.append(on + rig.fragment_slice(i).start)
        keys.append(np.asarray(f.vertices)[on])
    rows_all = np.concatenate(rows) if rows else np.zeros(0, dtype=np.int64)
    out = [{"separation_time": None, "first_crack_time": None} for _ in fragments]
    if not len(rows_all):
        return out
    _, group = np.unique(np.concatenate(keys), axis=0, return_inverse=True)
    group = group.reshape(-1)
    t = np.asarray(rig.switch_time, dtype=np.float64)[rows_all]
    t = np.where(np.isneginf(t), start, t)
    t = np.where(np.isfinite(t), t, np.inf)
    first = np.full(group.max() + 1, np.inf)
    np.minimum.at(first, group, t)
    at = first[group]
    pos = 0
    for i, r in enumerate(rows):
        mine = at[pos : pos + len(r)]
        pos += len(r)
        mine = mine[np.isfinite(mine)]
        if len(mine):
            out[i] = {"separation_time": float(mine.max()), "first_crack_time": float(mine.min())}
    return out


def write_fragments(
    folder: str | os.PathLike[str],
    fragments: Fragments,
    *,
    format: str = "obj",  # noqa: A002
    rig: Rig | None = None,
    anim: LowresAnimation | None = None,
    gltf: bool = True,
    materials: MaterialOptions | None = None,
    up_axis: str | None = None,
    meters_per_unit: float | None = None,
) -> Path:
    """Write the rest-pose fragments, one closed mesh each, plus ``fragments.json`` and (with
    ``gltf``) ``fragments.glb`` into ``folder`` (created, or replaced whole once the new one is
    complete). With ``rig``, ``fragments.json`` gives each fragment's separation time and
    first crack time (:func:`separation_times`); with ``anim``, the
    glTF takes its up axis and units (else Y up, 1 unit = 1 m, or the given ones)."""
    fmt = _format(format, REST_FORMATS)
    st = corner_st(fragments)
    if anim is not None:
        axis, mpu, _ = stage_settings(anim, up_axis, meters_per_unit)
    else:
        axis, mpu = (up_axis or "Y").upper(), float(meters_per_unit or 1.0)
    if axis not in ("Y", "Z"):
        raise InputError(f"up_axis = {axis!r}: use 'Y' or 'Z'")
    if rig is not None and rig.fragment_count != len(fragments):
        raise InputError(f"the rig has {rig.fragment_count} fragments but {len(fragments)} were given; bind these fragments")
    sep = separation_times(fragments, rig, float(anim.times[0]) if anim is not None else float("-inf")) if rig is not None else None
    entries = []
    with atomic_dir(folder) as tmp:
        if fmt == "obj":
            (tmp / "fracref.mtl").write_text(_MTL)
        for i, f in enumerate(fragments):
            name = f"fragment_{i:03d}"
            file = f"{name}.{fmt}"
            V = np.asarray(f.vertices, dtype=np.float64)
            F = np.asarray(f.faces, dtype=np.int64)
            header = f"fracref {name} piece {f.piece}"
            if fmt == "obj":
                # The native sequence writer, for one frame: the rest pose.
                writer = _core.SequenceWriter(
                    "obj", np.array([0, len(V)]), np.array([0, len(F)]), F, np.ascontiguousarray(f.face_kind, dtype=np.uint8),
                    np.ascontiguousarray(st[i], dtype=np.float64), [name],
                )
                writer.write_positions(V, tmp, file, header)
            elif fmt == "ply":
                with open(tmp / file, "wb") as fh:
                    _write_ply(fh, [(i, V, F, np.asarray(f.face_kind))], header)
            else:
                with open(tmp / file, "wb") as fh:
                    _write_stl(fh, V, F, header)
            times = sep[i] if sep else {}
            entries.append({"name": name, "file": file, "piece": int(f.piece), **times, "vertices": len(V), "faces": len(F), **fragment_properties(V, F)})
        meta = {"format": fmt, "exterior_volume": float(fragments.exterior_volume), "fragments": entries}
        if gltf:
            extras = [{k: e[k] for k in ("piece", "separation_time", "first_crack_time") if k in e} for e in entries]
            write_glb(tmp / "fragments.glb", fragments, materials=materials, extras=extras, up_axis=axis, meters_per_unit=mpu)
            meta["gltf"] = {"file": "fragments.glb", "up_axis": "Y", "meters_per_unit": 1.0, "from_up_axis": axis, "scale": mpu}
        (tmp / "fragments.json").write_text(json.dumps(meta, indent=1))
    return Path(folder)
