"""E's own materials and normals survive export: OBJ usemtl groups become subsets and
materials of their own (USD and glTF); normals given by E are kept and move with the rig."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fracref.assemble import Fragments
from fracref.export import MaterialOptions, usd_problems, write_fragments, write_usd
from fracref.surface import load_surface

pxr = pytest.importorskip("pxr")
from pxr import Usd, UsdGeom, UsdShade  # noqa: E402

CUBE = """mtllib cube.mtl
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
v 0 0 1
v 1 0 1
v 1 1 1
v 0 1 1
usemtl red
f 1 4 3
f 1 3 2
f 5 6 7
f 5 7 8
usemtl blue
f 1 2 6
f 1 6 5
f 2 3 7
f 2 7 6
usemtl red
f 3 4 8
f 3 8 7
usemtl green-ish
f 4 1 5
f 4 5 8
"""


def test_obj_usemtl_groups_are_read_per_face(tmp_path):
    (tmp_path / "cube.obj").write_text(CUBE)
    (tmp_path / "cube.mtl").write_text("newmtl red\nKd 1 0 0\nnewmtl blue\nKd 0 0 1\nnewmtl green-ish\nKd 0 1 0\n")
    s = load_surface(tmp_path / "cube.obj")
    assert sorted(s.material_names) == ["blue", "green-ish", "red"]
    names = [s.material_names[g] for g in s.face_material]
    assert sorted(names) == sorted(["red"] * 6 + ["blue"] * 4 + ["green-ish"] * 2)
    # Each group is what the file says: the two z = 0 triangles are red.
    bottom = np.flatnonzero(np.all(s.vertices[s.faces][:, :, 2] == 0, axis=1))
    assert {names[f] for f in bottom} == {"red"}
    assert s.volume() == pytest.approx(1.0)
    single = tmp_path / "one.obj"
    single.write_text("\n".join(ln for ln in CUBE.splitlines() if not ln.startswith(("usemtl", "mtllib"))) + "\n")
    assert load_surface(single).face_material is None


def _grouped(scene):  # noqa: ANN001, ANN202
    top = max(int(np.asarray(f.face_source)[np.asarray(f.face_kind) == 0].max()) for f in scene.fragments)
    return MaterialOptions(groups=("red", "blue-ish"), face_group=np.arange(top + 1) % 3 - 1)  # -1, 0, 1, ...


def test_exterior_material_groups_become_bound_subsets(tmp_path, scene):
    mo = _grouped(scene)
    path = write_usd(tmp_path / "g.usda", scene.fragments, scene.rig, scene.anim, materials=mo)
    assert usd_problems(path) == []
    stage = Usd.Stage.Open(str(path))
    for i, frag in enumerate(scene.fragments):
        prim = stage.GetPrimAtPath(f"/fracref/object/fragment_{i:03d}")
        mesh = UsdGeom.Mesh(prim)
        ok, why = UsdGeom.Subset.ValidateFamily(mesh, UsdGeom.Tokens.face, "materialBind")
        assert ok, why
        subsets = {s.GetPrim().GetName(): np.asarray(s.GetIndicesAttr().Get()) for s in UsdGeom.Subset.GetGeomSubsets(mesh)}
        ext = np.asarray(frag.face_kind) == 0
        g = mo.face_group[np.asarray(frag.face_source)]
        assert np.array_equal(subsets["fracture"], np.flatnonzero(~ext))
        assert np.array_equal(subsets["exterior"], np.flatnonzero(ext & (g == -1)))
        assert np.array_equal(subsets["red"], np.flatnonzero(ext & (g == 0)))
        assert np.array_equal(subsets["blue_ish"], np.flatnonzero(ext & (g == 1)))
        for name in ("exterior", "fracture", "red", "blue_ish"):
            mat, _ = UsdShade.MaterialBindingAPI(prim.GetChild(name)).ComputeBoundMaterial()
            assert mat.GetPath() == f"/fracref/materials/{name}"
    out = write_fragments(tmp_path / "rest", scene.fragments, rig=scene.rig, anim=scene.anim, materials=mo)
    import pygltflib

    gl = pygltflib.GLTF2().load(str(out / "fragments.glb"))
    assert [m.name for m in gl.materials] == ["exterior", "fracture", "red", "blue_ish"]
    for node in gl.nodes:
        assert {gl.materials[p.material].name for p in gl.meshes[node.mesh].primitives} == {"exterior", "fracture", "red", "blue_ish"}


def test_normals_given_by_e_are_kept_and_move_with_the_rig(tmp_path, scene):
    # Give every exterior corner a normal tilted from its face's (as a smooth E would).
    frags = []
    tilt = np.array([0.3, -0.2, 0.1])
    for f in scene.fragments:
        p = f.vertices[f.faces]
        n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
        n = n / np.linalg.norm(n, axis=1, keepdims=True) + tilt
        cn = np.repeat((n / np.linalg.norm(n, axis=1, keepdims=True))[:, None, :], 3, axis=1)
        cn[np.asarray(f.face_kind) == 1] = np.nan
        frags.append(dataclasses.replace(f, corner_normals=cn))
    frags = Fragments(fragments=frags, exterior_volume=scene.fragments.exterior_volume)
    anim, rig = scene.anim, scene.rig
    stage = Usd.Stage.Open(str(write_usd(tmp_path / "e.usdc", frags, rig, anim)))
    last = anim.frame_count - 1
    for i, f in enumerate(frags):
        nv = UsdGeom.PrimvarsAPI(stage.GetPrimAtPath(f"/fracref/object/fragment_{i:03d}")).GetPrimvar("normals")
        ext = np.asarray(f.face_kind) == 0
        n0 = np.asarray(nv.ComputeFlattened(0.0)).reshape(-1, 3, 3)
        assert np.allclose(n0[ext], f.corner_normals[ext], atol=1e-5)
        # The block's pieces translate (no rotation, no strain) at the last frame: unchanged.
        n1 = np.asarray(nv.ComputeFlattened(float(last))).reshape(-1, 3, 3)
        assert np.allclose(n1[ext], f.corner_normals[ext], atol=1e-4)


def test_normals_turn_with_the_low_res_motion(scene):
    from fracref.export.normals import CornerNormals, NormalMotion

    anim, rig = scene.anim, scene.rig
    cn = CornerNormals.build(scene.fragments, rig.offsets)
    motion = NormalMotion(cn, rig, anim)
    c, s = np.cos(0.7), np.sin(0.7)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    for k in (0, anim.frame_count - 1):
        x = np.asarray(anim.frames[k], dtype=np.float64)
        t = float(anim.times[k])
        a, b = motion.values(x, t), motion.values(x @ R.T + [1.0, 2.0, 3.0], t)
        assert np.allclose(b, a @ R.T, atol=1e-5)
    # At rest the moved normals are the rest normals; a mirror keeps them outward.
    x0 = np.asarray(anim.rest_positions, dtype=np.float64)
    assert np.allclose(motion.values(x0, float(anim.times[0])), cn.rest, atol=1e-5)
    M = np.diag([-1.0, 1.0, 1.0])
    assert np.allclose(motion.values(x0 @ M, float(anim.times[0])), cn.rest @ M, atol=1e-5)
    # The native transform agrees with the NumPy reference, before and after the switches.
    for k in range(anim.frame_count):
        x, t = np.asarray(anim.frames[k], dtype=np.float64) @ R.T, float(anim.times[k])
        assert np.allclose(motion.values(x, t), motion.values_numpy(x, t), atol=1e-6)
