"""Stage ⑦: OBJ / PLY sequences and rest-pose fragments."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
import trimesh

import fracref.export.files as files
from regions import thirds
from fracref import InputError
from fracref.export import write_fragments, write_sequence


def read_obj(path):  # noqa: ANN001, ANN201
    """Vertices, and per group: (material, face) lists with 0-based vertex ids."""
    V, groups, group, mat = [], {}, None, None
    for line in path.read_text().splitlines():
        if line.startswith("v "):
            V.append([float(x) for x in line.split()[1:]])
        elif line.startswith("g "):
            group = line.split()[1]
            groups[group] = []
        elif line.startswith("usemtl "):
            mat = line.split()[1]
        elif line.startswith("f "):
            groups[group].append((mat, [int(c.split("/")[0]) - 1 for c in line.split()[1:]]))
    return np.array(V), groups


def read_ply(path):  # noqa: ANN001, ANN201
    data = path.read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode()
    n = int(re.search(r"element vertex (\d+)", header).group(1))
    m = int(re.search(r"element face (\d+)", header).group(1))
    V = np.frombuffer(data, dtype="<f4", count=3 * n, offset=end).reshape(n, 3)
    face_t = np.dtype([("n", "u1"), ("v", "<i4", (3,)), ("fragment", "<i4"), ("material", "u1")])
    F = np.frombuffer(data, dtype=face_t, count=m, offset=end + 12 * n)
    assert end + 12 * n + face_t.itemsize * m == len(data)
    return header, V, F


def test_obj_sequence_has_one_file_per_frame_with_groups_and_materials(tmp_path, scene):
    anim, frags, rig = scene.anim, scene.fragments, scene.rig
    out = write_sequence(tmp_path / "seq", frags, rig, anim)
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(["fracref.mtl", "frames.json", *[f"frame_{k:04d}.obj" for k in range(anim.frame_count)]])
    meta = json.loads((out / "frames.json").read_text())
    assert [f["time"] for f in meta["frames"]] == pytest.approx(list(anim.times))
    assert "newmtl exterior" in (out / "fracref.mtl").read_text() and "newmtl fracture" in (out / "fracref.mtl").read_text()
    for k in (0, anim.frame_count - 1):
        V, groups = read_obj(out / f"frame_{k:04d}.obj")
        x = rig.evaluate(anim.frames[k], anim.times[k])
        assert np.allclose(V, x, atol=1e-8)
        assert list(groups) == [f"fragment_{i:03d}" for i in range(len(frags))]
        for i, frag in enumerate(frags):
            faces = groups[f"fragment_{i:03d}"]
            base = rig.offsets[i]
            got = {(m, tuple(np.array(f) - base)) for m, f in faces}
            want = {(("exterior", "fracture")[kd], tuple(f)) for kd, f in zip(frag.face_kind, frag.faces)}
            assert got == want


def test_ply_sequence_carries_fragment_and_material_per_face(tmp_path, scene):
    anim, frags, rig = scene.anim, scene.fragments, scene.rig
    out = write_sequence(tmp_path / "seq", frags, rig, anim, format="ply")
    header, V, F = read_ply(out / "frame_0006.ply")
    assert "comment material 1 fracture" in header
    assert np.array_equal(V, rig.evaluate(anim.frames[6], anim.times[6]).astype(np.float32))
    assert np.array_equal(F["fragment"], np.concatenate([np.full(len(f.faces), i) for i, f in enumerate(frags)]))
    assert np.array_equal(F["material"], np.concatenate([f.face_kind for f in frags]))
    assert np.array_equal(F["v"], np.concatenate([f.faces + rig.offsets[i] for i, f in enumerate(frags)]))


@pytest.mark.parametrize("fmt", ["obj", "ply", "stl"])
def test_rest_pose_fragments_are_closed_meshes_with_their_properties(tmp_path, scene, fmt):
    frags = scene.fragments
    out = write_fragments(tmp_path / "rest", frags, format=fmt)
    meta = json.loads((out / "fragments.json").read_text())
    assert meta["exterior_volume"] == pytest.approx(frags.exterior_volume)
    assert sum(e["volume"] for e in meta["fragments"]) == pytest.approx(frags.exterior_volume)
    for frag, entry in zip(frags, meta["fragments"]):
        assert entry["piece"] == frag.piece
        assert entry["volume"] == pytest.approx(frag.volume())
        mesh = trimesh.load(out / entry["file"], force="mesh", process=True)
        mesh.merge_vertices(merge_tex=True, merge_norm=True)
        assert mesh.is_watertight
        assert mesh.volume == pytest.approx(entry["volume"], rel=1e-6)
        assert entry["centroid"] == pytest.approx(list(mesh.center_mass), abs=1e-6)
        assert entry["bbox"]["min"] == pytest.approx(list(frag.vertices.min(0)))
        assert entry["bbox"]["max"] == pytest.approx(list(frag.vertices.max(0)))


def test_an_interrupted_sequence_or_fragment_export_leaves_nothing(tmp_path, scene, monkeypatch):
    def interrupt(done, total):  # noqa: ANN001, ANN202
        if done == 4:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        write_sequence(tmp_path / "seq", scene.fragments, scene.rig, scene.anim, progress=interrupt)
    assert list(tmp_path.iterdir()) == []
    calls = []

    def failing_stl(*args):  # noqa: ANN002, ANN202
        calls.append(1)
        if len(calls) == 2:
            raise OSError("disk full")
        return original(*args)

    original = files._write_stl
    monkeypatch.setattr(files, "_write_stl", failing_stl)
    with pytest.raises(OSError, match="disk full"):
        write_fragments(tmp_path / "rest", scene.fragments, format="stl")
    assert list(tmp_path.iterdir()) == []


def test_bad_paths_and_formats_are_clear_errors(tmp_path, scene):
    with pytest.raises(InputError, match="does not exist"):
        write_sequence(tmp_path / "no" / "seq", scene.fragments, scene.rig, scene.anim)
    with pytest.raises(InputError, match="format"):
        write_sequence(tmp_path / "seq", scene.fragments, scene.rig, scene.anim, format="stl")
    with pytest.raises(InputError, match="format"):
        write_fragments(tmp_path / "rest", scene.fragments, format="fbx")
    (tmp_path / "taken").write_text("a file")
    with pytest.raises(InputError):
        write_fragments(tmp_path / "taken" / "rest", scene.fragments)
    assert [p.name for p in tmp_path.iterdir()] == ["taken"]


def test_native_sequences_match_the_python_reference_writer(tmp_path, scene):
    anim, frags, rig = scene.anim, scene.fragments, scene.rig
    for fmt in ("ply", "obj"):
        fast = write_sequence(tmp_path / f"native_{fmt}", frags, rig, anim, format=fmt)
        slow = write_sequence(tmp_path / f"python_{fmt}", frags, rig, anim, format=fmt, native=False)
        assert sorted(p.name for p in fast.iterdir()) == sorted(p.name for p in slow.iterdir())
        assert (fast / "frames.json").read_text() == (slow / "frames.json").read_text()
        for k in range(anim.frame_count):
            a, b = fast / f"frame_{k:04d}.{fmt}", slow / f"frame_{k:04d}.{fmt}"
            if fmt == "ply":
                assert a.read_bytes() == b.read_bytes()  # float32 positions, same records
                continue
            (va, ga), (vb, gb) = read_obj(a), read_obj(b)
            assert ga == gb
            # The native writer prints the float32 position (what USD holds), exactly.
            x32 = rig.evaluate(anim.frames[k], anim.times[k]).astype(np.float32)
            assert np.array_equal(va.astype(np.float32), x32)
            assert np.allclose(va, vb, rtol=1e-6, atol=1e-7)
            ta = [ln for ln in a.read_text().splitlines() if ln.startswith("vt ")]
            tb = [ln for ln in b.read_text().splitlines() if ln.startswith("vt ")]
            assert np.allclose(np.array([ln.split()[1:] for ln in ta], float), np.array([ln.split()[1:] for ln in tb], float), atol=1e-7)


def test_rest_fragments_come_with_a_gltf_that_loads_back(tmp_path, scene):
    anim, frags, rig = scene.anim, scene.fragments, scene.rig
    out = write_fragments(tmp_path / "rest", frags, rig=rig, anim=anim)
    meta = json.loads((out / "fragments.json").read_text())
    # Region L of the block starts moving at 0.2 (L = 0), 0.4, 0.6: a face between two regions
    # opens at the first frame after the earlier of the two starts. Region 0 is free once its
    # faces open (t0); 1 and 2 share a face that opens at t1.
    t0, t1 = (float(anim.times[anim.times > s][0]) for s in (0.2, 0.4))
    want = {0: (t0, t0), 1: (t0, t1), 2: (t0, t1)}
    region = {f.piece: int(thirds(np.asarray(f.vertices).mean(axis=0)[None])[0]) for f in frags}
    for e in meta["fragments"]:
        assert (e["first_crack_time"], e["separation_time"]) == pytest.approx(want[region[e["piece"]]])
    loaded = trimesh.load(out / "fragments.glb")
    assert isinstance(loaded, trimesh.Scene)
    by_node = {}
    for node in loaded.graph.nodes_geometry:
        transform, geom = loaded.graph[node]
        assert np.allclose(transform, np.eye(4))  # rest pose, no transform
        # trimesh loads each primitive as a child of its glTF node
        by_node.setdefault(loaded.graph.transforms.parents[node], []).append(loaded.geometry[geom])
    assert sorted(by_node) == [f"fragment_{i:03d}" for i in range(len(frags))]
    mats = {g.visual.material.name for gs in by_node.values() for g in gs}
    assert mats == {"exterior", "fracture"}
    mpu = 0.01  # the scene's meta says cm; glTF is metres
    for i, frag in enumerate(frags):
        parts = by_node[f"fragment_{i:03d}"]
        assert sorted(g.visual.material.name for g in parts) == ["exterior", "fracture"]
        mesh = trimesh.util.concatenate(parts)
        mesh.merge_vertices(merge_tex=True, merge_norm=True)
        assert mesh.is_watertight
        assert len(mesh.faces) == len(frag.faces)
        assert mesh.volume == pytest.approx(frag.volume() * mpu**3, rel=1e-5)
        assert np.allclose(np.linalg.norm(np.concatenate([g.vertex_normals for g in parts]), axis=1), 1.0, atol=1e-5)
    import pygltflib

    gl = pygltflib.GLTF2().load(str(out / "fragments.glb"))
    assert [n.name for n in gl.nodes] == [f"fragment_{i:03d}" for i in range(len(frags))]
    assert [len(gl.meshes[n.mesh].primitives) for n in gl.nodes] == [2] * len(frags)
    assert [n.extras["piece"] for n in gl.nodes] == [f.piece for f in frags]
