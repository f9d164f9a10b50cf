"""Stage ⑦, glTF 2.0: the rest-pose fragments as one ``.glb`` for game engines (Unity, Unreal,
Godot) and anything else that imports glTF.

One node per fragment (``fragment_000`` …, in the scene's root), each with one mesh of one
primitive per material: ``exterior``, ``fracture`` and, when E has several material groups,
one per group. Vertices carry ``POSITION``, ``NORMAL`` (the same normals as the USD's rest
frame) and ``TEXCOORD_0`` (the USD ``st``, with v flipped to glTF's top-left origin). Node
``extras`` hold the fragment's piece and separation time. glTF is metres and +Y up: positions
are scaled by the scene's metres per unit and, for a Z-up scene, turned to Y up.

Written with pygltflib (a maintained glTF library), not by hand.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..assemble import Fragments
from ..errors import InputError
from .normals import CornerNormals
from .usd import MaterialOptions, _face_subset, _identifier, parse_color
from .uv import corner_st

__all__ = ["write_glb"]


def _to_gltf(p: np.ndarray, up_axis: str, mpu: float) -> np.ndarray:
    q = np.asarray(p, dtype=np.float64) * mpu
    if up_axis == "Z":
        q = np.stack([q[:, 0], q[:, 2], -q[:, 1]], axis=1)
    return q


def write_glb(
    path: Path,
    fragments: Fragments,
    *,
    materials: MaterialOptions | None = None,
    extras: list[dict] | None = None,
    up_axis: str = "Y",
    meters_per_unit: float = 1.0,
) -> Path:
    """Write ``fragments`` at rest to ``path`` (a ``.glb``; the caller makes it atomic).
    ``extras[i]`` goes into fragment ``i``'s node."""
    try:
        import pygltflib as g
    except ImportError as exc:  # pragma: no cover - a dependency
        raise InputError("glTF export needs pygltflib: pip install pygltflib") from exc
    mo = materials or MaterialOptions()
    offsets = np.concatenate([[0], np.cumsum([len(f.vertices) for f in fragments])]).astype(np.int64)
    normals = CornerNormals.build(fragments, offsets)
    values = normals.rest
    if up_axis == "Z":
        values = np.stack([values[:, 0], values[:, 2], -values[:, 1]], axis=1)
    st = corner_st(fragments)
    taken = {"exterior", "fracture"}
    labels = ["exterior", "fracture", *(_identifier(n, taken) for n in mo.groups)]
    ext_rgb, frac_rgb = parse_color(mo.exterior_color), parse_color(mo.fracture_color)
    colors = [ext_rgb, frac_rgb] + [ext_rgb] * (len(labels) - 2)
    gl = g.GLTF2(asset=g.Asset(generator="fracref", version="2.0"))
    gl.materials = [
        g.Material(
            name=label,
            doubleSided=False,
            pbrMetallicRoughness=g.PbrMetallicRoughness(baseColorFactor=[*colors[c], 1.0], metallicFactor=0.0, roughnessFactor=0.6 if c != 1 else 0.85),
        )
        for c, label in enumerate(labels)
    ]
    blob = bytearray()

    def view(data: np.ndarray, target: int) -> int:
        while len(blob) % 4:
            blob.append(0)
        gl.bufferViews.append(g.BufferView(buffer=0, byteOffset=len(blob), byteLength=data.nbytes, target=target))
        blob.extend(data.tobytes())
        return len(gl.bufferViews) - 1

    def accessor(data: np.ndarray, kind: str, target: int, bounds: bool = False) -> int:
        comp = g.UNSIGNED_INT if data.dtype == np.uint32 else g.FLOAT
        acc = g.Accessor(bufferView=view(np.ascontiguousarray(data), target), componentType=comp, count=len(data), type=kind)
        if bounds and len(data):
            acc.min = [float(x) for x in data.min(axis=0)]
            acc.max = [float(x) for x in data.max(axis=0)]
        gl.accessors.append(acc)
        return len(gl.accessors) - 1

    for i, frag in enumerate(fragments):
        code = _face_subset(frag, mo)
        fan = normals.fan[3 * _face_start(fragments, i) : 3 * _face_start(fragments, i + 1)].reshape(-1, 3)
        uv = st[i]
        prims = []
        for c in range(len(labels)):
            rows = np.flatnonzero(code == c)
            if not len(rows):
                continue
            # One glTF vertex per distinct (normal, uv) at a corner; a normal fan names its vertex.
            cfan = fan[rows].reshape(-1)
            cuv = np.ascontiguousarray(uv[rows].reshape(-1, 2), dtype=np.float32)
            first, idx = _distinct(cfan, cuv.view(np.uint64).reshape(-1))
            corner_vertex = np.asarray(frag.faces)[rows].reshape(-1)[first]
            pos = _to_gltf(np.asarray(frag.vertices)[corner_vertex], up_axis, meters_per_unit).astype(np.float32)
            nrm = values[cfan[first]].astype(np.float32)
            tex = np.column_stack([cuv[first, 0], 1.0 - cuv[first, 1]]).astype(np.float32)
            attrs = g.Attributes(
                POSITION=accessor(pos, g.VEC3, g.ARRAY_BUFFER, bounds=True),
                NORMAL=accessor(nrm, g.VEC3, g.ARRAY_BUFFER),
                TEXCOORD_0=accessor(tex, g.VEC2, g.ARRAY_BUFFER),
            )
            prims.append(g.Primitive(attributes=attrs, indices=accessor(idx, g.SCALAR, g.ELEMENT_ARRAY_BUFFER), material=c))
        name = f"fragment_{i:03d}"
        gl.meshes.append(g.Mesh(name=name, primitives=prims))
        gl.nodes.append(g.Node(name=name, mesh=len(gl.meshes) - 1, extras=(extras[i] if extras else {})))
    gl.scenes = [g.Scene(name="fracref", nodes=list(range(len(gl.nodes))))]
    gl.scene = 0
    gl.buffers = [g.Buffer(byteLength=len(blob))]
    gl.set_binary_blob(bytes(blob))
    gl.save_binary(str(path))
    return path


def _distinct(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distinct pairs (a[i], b[i]): the first row of each, in sorted order, and each row's
    index among them (uint32)."""
    order = np.lexsort((b, a))
    sa, sb = a[order], b[order]
    new = np.r_[True, (sa[1:] != sa[:-1]) | (sb[1:] != sb[:-1])]
    group = np.cumsum(new) - 1
    inverse = np.empty(len(a), dtype=np.uint32)
    inverse[order] = group
    return order[new], inverse


def _face_start(fragments: Fragments, i: int) -> int:
    return sum(len(f.faces) for f in fragments.fragments[:i])
