"""PVD + VTU series: one VTU per frame, as simulators write and ParaView reads.

Layout of ``NAME.pvd``: a ParaView collection whose ``DataSet`` entries point at
``NAME/frame_0000.vtu``, ... Each VTU holds the tets with **that frame's node sharing** (twins
that have not separated yet are one point) and the point data ``rest_position``. The last frame
is written in the final topology, with point data ``node_origin`` when the animation has it, and
cell data recording the crack faces so a round trip is exact:

- ``crack_pair`` (M, 4) int: for the tet listed first in a ``crack_tets`` row, at the local face
  it separated along, the other tet of the row; -1 elsewhere;
- ``crack_row`` (M, 4) int: that row's index; ``crack_time`` (M, 4) float: its time.

Reading accepts any such series: the final topology is the last frame's, positions of earlier
frames are mapped through the tets (which never change identity), and when the crack cell data is
absent, a face's separation time is the first frame at which its two tets stop sharing its nodes
(or, for faces already split in the first frame, the distance rule of :func:`extract_crack`).
"""

from __future__ import annotations

import json
import os
import xml.etree.ElementTree as ET
from pathlib import Path

import meshio
import numpy as np

from .. import _core
from ..atomic import atomic_dir, atomic_file
from ..errors import InputError, LowresError, not_a_file
from .animation import LowresAnimation
from .crack import extract_crack

__all__ = ["load_pvd", "save_pvd"]


def _twin_pairs(anim: LowresAnimation, face_tets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each crack face, its node pairs across the face: ``(K, 3)`` nodes in tet a and in b.

    The fourth corner of each tet (not on the face) is excluded by matching rest vertices.
    """
    rv = _core.rest_vertices(anim.rest_positions, anim.node_origin)
    na = anim.tets[face_tets[:, 0]]  # (K, 4)
    nb = anim.tets[face_tets[:, 1]]
    match = rv[na][:, :, None] == rv[nb][:, None, :]  # (K, 4, 4)
    on_face = match.any(axis=2)  # corners of a on the shared face
    j = match.argmax(axis=2)
    k = np.arange(len(face_tets))[:, None]
    a_nodes = na[on_face].reshape(-1, 3)
    b_nodes = nb[k, j][on_face].reshape(-1, 3)
    return a_nodes, b_nodes


def _components(n: int, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Label ``n`` nodes by connected component over edges ``(u, v)``: the smallest member."""
    labels = np.arange(n)
    if u.size == 0:
        return labels
    while True:
        m = np.minimum(labels[u], labels[v])
        new = labels.copy()
        np.minimum.at(new, u, m)
        np.minimum.at(new, v, m)
        new = new[new]  # pointer jumping
        if np.array_equal(new, labels):
            return labels
        labels = new


def save_pvd(anim: LowresAnimation, path: str | os.PathLike[str]) -> Path:
    """Write ``anim`` as ``path`` (a ``.pvd``) plus a folder of VTU frames beside it.

    Both appear only when complete. Returns the ``.pvd`` path.
    """
    path = Path(path)
    if path.suffix.lower() != ".pvd":
        raise InputError(f"{path}: a PVD series needs a .pvd file name")
    crack = extract_crack(anim)  # validates, and gives times when the animation has none
    folder = path.with_suffix("")
    n, m = anim.node_count, anim.tet_count
    a_nodes, b_nodes = _twin_pairs(anim, crack.face_tets)
    face_time = np.repeat(crack.face_times, 3)
    a_nodes, b_nodes = a_nodes.ravel(), b_nodes.ravel()
    twins = a_nodes != b_nodes

    pair = np.full((m, 4), -1, dtype=np.int64)
    row = np.full((m, 4), -1, dtype=np.int64)
    ctime = np.full((m, 4), np.nan)
    if len(crack.face_tets):
        rv = _core.rest_vertices(anim.rest_positions, anim.node_origin)
        a = crack.face_tets[:, 0]
        face_rv = crack.vertex_node[crack.faces]  # (K, 3) rest vertices of the face
        corner_rv = rv[anim.tets[a]]  # (K, 4)
        off_face = ~(corner_rv[:, :, None] == face_rv[:, None, :]).any(axis=2)
        local = off_face.argmax(axis=1)  # the corner opposite the face = its local face index
        pair[a, local] = crack.face_tets[:, 1]
        row[a, local] = crack.face_row
        ctime[a, local] = crack.face_times

    names = []
    # The folder commits first (inner block), then the .pvd that points into it.
    with atomic_file(path) as tmp_pvd, atomic_dir(folder) as tmp:
        for k in range(anim.frame_count):
            t = anim.times[k]
            pos = anim.frames[k]
            if k == anim.frame_count - 1:
                labels = np.arange(n)
            else:
                keep = twins & (face_time > t) & np.all(pos[a_nodes] == pos[b_nodes], axis=1)
                labels = _components(n, a_nodes[keep], b_nodes[keep])
            reps, inverse = np.unique(labels, return_inverse=True)
            point_data = {"rest_position": anim.rest_positions[reps]}
            cell_data = {}
            if k == anim.frame_count - 1:
                if anim.node_origin is not None:
                    point_data["node_origin"] = anim.node_origin
                cell_data = {"crack_pair": [pair], "crack_row": [row], "crack_time": [ctime]}
            mesh = meshio.Mesh(
                pos[reps],
                [("tetra", inverse[anim.tets])],
                point_data=point_data,
                cell_data=cell_data,
            )
            name = f"frame_{k:04d}.vtu"
            meshio.write(tmp / name, mesh, binary=True)
            names.append(name)
        root = ET.Element("VTKFile", type="Collection", version="0.1", byte_order="LittleEndian")
        coll = ET.SubElement(root, "Collection", fracref_meta=json.dumps(anim.meta, sort_keys=True))
        for k, name in enumerate(names):
            ET.SubElement(
                coll, "DataSet", timestep=repr(float(anim.times[k])), group="", part="0", file=f"{folder.name}/{name}"
            )
        ET.indent(root)
        ET.ElementTree(root).write(tmp_pvd, xml_declaration=True, encoding="utf-8")
    return path


def _read_frame(file: Path) -> tuple[np.ndarray, np.ndarray, dict, dict]:
    import contextlib
    import io

    try:  # meshio prints its own error and exits on some corrupt files: keep one line of ours
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
            mesh = meshio.read(file)
    except (Exception, SystemExit) as exc:  # meshio raises many types (and exits) for unreadable files
        why = "truncated or corrupt" if isinstance(exc, SystemExit) else exc
        raise InputError(f"{file}: not a readable VTU file ({why})") from None
    blocks = [i for i, c in enumerate(mesh.cells) if c.type == "tetra"]
    if not blocks:
        raise InputError(f"{file}: has no tetra cells; fracref needs a tet mesh per frame")
    tets = np.concatenate([mesh.cells[i].data for i in blocks]).astype(np.int64)
    cell_data = {
        key: np.concatenate([np.asarray(val[i]) for i in blocks]) for key, val in mesh.cell_data.items()
    }
    return np.asarray(mesh.points), tets, dict(mesh.point_data), cell_data


def load_pvd(path: str | os.PathLike[str], *, validate: bool = True) -> LowresAnimation:
    """Read a PVD + VTU series into a :class:`LowresAnimation` (see the module notes)."""
    path = Path(path)
    if not path.is_file():
        raise not_a_file(path)
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise InputError(f"{path}: not a readable PVD (XML) file ({exc})") from None
    coll = root.find("Collection")
    datasets = [] if coll is None else coll.findall("DataSet")
    if not datasets:
        raise InputError(f"{path}: has no <Collection><DataSet> entries; is it a ParaView PVD file?")
    times, files = [], []
    for i, ds in enumerate(datasets):
        try:
            times.append(float(ds.attrib["timestep"]))
            files.append(path.parent / ds.attrib["file"])
        except (KeyError, ValueError):
            raise InputError(f"{path}: DataSet {i} needs a numeric 'timestep' and a 'file'") from None
    meta = {}
    if coll is not None and "fracref_meta" in coll.attrib:
        try:
            meta = json.loads(coll.attrib["fracref_meta"])
        except json.JSONDecodeError:
            meta = {}
    meta.setdefault("source", path.name)

    last_points, final_tets, last_pd, last_cd = _read_frame(files[-1])
    if "rest_position" not in last_pd:
        raise InputError(f"{files[-1]}: has no point data 'rest_position' (the material-space position of each point)")
    n, m = len(last_points), len(final_tets)
    frames = np.empty((len(files), n, 3), dtype=last_points.dtype)
    maps = []
    for k, file in enumerate(files):
        if k == len(files) - 1:
            pts, tets = last_points, final_tets
        else:
            pts, tets, pd, _ = _read_frame(file)
            if "rest_position" not in pd:
                raise InputError(f"{file}: has no point data 'rest_position'")
        if len(tets) != m:
            raise InputError(
                f"{file}: has {len(tets)} tets but the last frame has {m}; tets must keep their identity across frames"
            )
        node_map = np.full(n, -1, dtype=np.int64)
        node_map[final_tets.ravel()] = tets.ravel()
        if (node_map < 0).any() or not np.array_equal(node_map[final_tets], tets):
            raise InputError(
                f"{file}: its node sharing is not a merging of the last frame's; nodes may split over "
                "time but never join"
            )
        if (tets >= len(pts)).any():
            raise InputError(f"{file}: a tet refers to a point beyond the {len(pts)} points")
        frames[k] = pts[node_map]
        maps.append(node_map)

    node_origin = last_pd.get("node_origin")
    kwargs: dict = {}
    if node_origin is not None:
        kwargs["node_origin"] = np.asarray(node_origin).astype(np.int64).reshape(-1)
    if "crack_row" in last_cd and "crack_pair" in last_cd and "crack_time" in last_cd:
        rows = np.asarray(last_cd["crack_row"]).astype(np.int64)
        tet_a, local = np.nonzero(rows >= 0)
        order = np.argsort(rows[tet_a, local], kind="stable")
        tet_a, local = tet_a[order], local[order]
        tet_b = np.asarray(last_cd["crack_pair"]).astype(np.int64)[tet_a, local]
        kwargs["crack_tets"] = np.stack([tet_a, tet_b], axis=1)
        kwargs["crack_times"] = np.asarray(last_cd["crack_time"], dtype=np.float64)[tet_a, local]
    try:
        anim = LowresAnimation.from_arrays(
            np.asarray(last_pd["rest_position"], dtype=np.float64),
            final_tets,
            np.asarray(times),
            frames,
            meta=meta,
            **kwargs,
        )
        if "crack_tets" not in kwargs:
            anim = _with_topology_times(anim, np.stack(maps))
        if validate:
            anim.validate()
    except LowresError as exc:
        raise exc.with_source(str(path)) from None
    return anim


def _with_topology_times(anim: LowresAnimation, maps: np.ndarray) -> LowresAnimation:
    """Crack data for a series without it: a face separates at the first frame where its two
    tets stop sharing its nodes; faces split from the first frame keep the distance rule."""
    crack = extract_crack(anim)
    times = crack.face_times.copy()
    if len(times):
        a_nodes, b_nodes = _twin_pairs(anim, crack.face_tets)  # (K, 3) each
        split = (maps[:, a_nodes] != maps[:, b_nodes]).any(axis=2)  # (F, K)
        first = split.argmax(axis=0)
        late = split.any(axis=0) & (first > 0)
        times[late] = anim.times[first[late]]
    return anim.replace(crack_tets=crack.face_tets, crack_times=times)
