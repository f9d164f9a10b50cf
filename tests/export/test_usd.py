"""Stage ⑦: USD export read back with usd-core."""

from __future__ import annotations

import numpy as np
import pytest

from fracref import InputError
from fracref.export import NEVER, MaterialOptions, usd_problems, write_usd
from fracref.export.uv import corner_st

pxr = pytest.importorskip("pxr")
from pxr import Usd, UsdGeom  # noqa: E402


@pytest.mark.parametrize("ext", [".usda", ".usdc", ".usd"])
def test_usd_round_trip(tmp_path, scene, ext):
    anim, frags, rig = scene.anim, scene.fragments, scene.rig
    path = write_usd(tmp_path / f"scene{ext}", frags, rig, anim, name="block", up_axis="Y")
    assert [p.name for p in tmp_path.iterdir()] == [path.name]
    assert usd_problems(path) == []
    stage = Usd.Stage.Open(str(path))
    fps = anim.fps
    assert stage.GetTimeCodesPerSecond() == fps
    assert stage.GetStartTimeCode() == 0 and stage.GetEndTimeCode() == anim.frame_count - 1
    assert UsdGeom.GetStageUpAxis(stage) == "Y"
    assert UsdGeom.GetStageMetersPerUnit(stage) == pytest.approx(0.01)  # meta units = cm
    root = stage.GetDefaultPrim()
    assert root.GetPath() == "/fracref" and root.IsA(UsdGeom.Xform)
    assert stage.GetPrimAtPath("/fracref/block").IsA(UsdGeom.Xform)
    st_all = corner_st(frags)
    frames = [rig.evaluate(anim.frames[k], t).astype(np.float32) for k, t in enumerate(anim.times)]
    for i, frag in enumerate(frags):
        mesh = UsdGeom.Mesh(stage.GetPrimAtPath(f"/fracref/block/fragment_{i:03d}"))
        assert mesh
        assert mesh.GetSubdivisionSchemeAttr().Get() == "none"
        assert np.array_equal(np.asarray(mesh.GetFaceVertexIndicesAttr().Get()).reshape(-1, 3), frag.faces)
        assert set(np.asarray(mesh.GetFaceVertexCountsAttr().Get())) == {3}
        subsets = {s.GetPrim().GetName(): s for s in UsdGeom.Subset.GetGeomSubsets(mesh, UsdGeom.Tokens.face, "materialBind")}
        assert set(subsets) == {"exterior", "fracture"}
        assert UsdGeom.Subset.GetFamilyType(mesh, "materialBind") == UsdGeom.Tokens.partition
        for code, label in enumerate(("exterior", "fracture")):
            got = np.asarray(subsets[label].GetIndicesAttr().Get())
            assert np.array_equal(got, np.flatnonzero(frag.face_kind == code))
        pv = UsdGeom.PrimvarsAPI(mesh)
        rest = pv.GetPrimvar("rest")
        assert rest.GetInterpolation() == "vertex"
        assert np.array_equal(np.asarray(rest.Get()), frag.vertices.astype(np.float32))
        ft = pv.GetPrimvar("fracture_time")
        assert ft.GetInterpolation() == "vertex"
        s = rig.switch_time[rig.fragment_slice(i)]
        want = np.where(np.isposinf(s), NEVER, s).astype(np.float32)
        assert np.array_equal(np.asarray(ft.Get()), want)
        st = pv.GetPrimvar("st")
        assert st.GetInterpolation() == "faceVarying"
        got_st = np.asarray(st.Get()).reshape(-1, 3, 2)
        assert np.array_equal(got_st, st_all[i].astype(np.float32))
        ext = frag.face_kind == 0
        assert np.allclose(got_st[ext], frag.corner_uv[ext])  # E's UVs on exterior faces
        assert pv.GetPrimvar("piece").Get() == frag.piece
        pts = mesh.GetPointsAttr()
        assert list(pts.GetTimeSamples()) == [float(k) for k in range(anim.frame_count)]
        assert list(mesh.GetExtentAttr().GetTimeSamples()) == list(pts.GetTimeSamples())
        for k in range(anim.frame_count):
            got = np.asarray(pts.Get(float(k)))
            assert np.array_equal(got, frames[k][rig.fragment_slice(i)])
            e = np.asarray(mesh.GetExtentAttr().Get(float(k)))
            assert np.array_equal(e, np.stack([got.min(0), got.max(0)]))
        ok, why = UsdGeom.Mesh.ValidateTopology(mesh.GetFaceVertexIndicesAttr().Get(), mesh.GetFaceVertexCountsAttr().Get(), len(frag.vertices))
        assert ok, why
        ok, why = UsdGeom.Subset.ValidateFamily(mesh, UsdGeom.Tokens.face, "materialBind")
        assert ok, why


def test_saving_as_it_goes_writes_the_same_samples(tmp_path, scene, monkeypatch):
    """The crate file is saved every few frames (memory holds a few frames, not the clip):
    saved after every frame, every time sample reads back as from one save at the end."""
    import fracref.export.usd as usd

    anim, frags, rig = scene.anim, scene.fragments, scene.rig
    once = Usd.Stage.Open(str(write_usd(tmp_path / "once.usdc", frags, rig, anim, velocities=True)))
    monkeypatch.setattr(usd, "SAVE_BYTES", 1)
    each = Usd.Stage.Open(str(write_usd(tmp_path / "each.usdc", frags, rig, anim, velocities=True)))
    compared = 0
    for prim in once.Traverse():
        other = each.GetPrimAtPath(prim.GetPath())
        assert other, prim.GetPath()
        for attr in prim.GetAttributes():
            times = attr.GetTimeSamples()
            assert other.GetAttribute(attr.GetName()).GetTimeSamples() == times
            for t in times or [Usd.TimeCode.Default()]:
                a, b = attr.Get(t), other.GetAttribute(attr.GetName()).Get(t)
                if hasattr(a, "__len__") and not isinstance(a, str):
                    assert np.array_equal(np.asarray(a), np.asarray(b)), (attr.GetPath(), t)
                else:
                    assert a == b, (attr.GetPath(), t)
                compared += len(times) > 0
    assert compared >= 4 * len(frags) * anim.frame_count  # points, extent, velocities, normals


def test_velocities_are_central_differences(tmp_path, scene):
    anim, frags, rig = scene.anim, scene.fragments, scene.rig
    path = write_usd(tmp_path / "v.usdc", frags, rig, anim, velocities=True)
    assert usd_problems(path) == []
    stage = Usd.Stage.Open(str(path))
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/fracref/object/fragment_001"))
    sl = rig.fragment_slice(1)
    x = [rig.evaluate(anim.frames[k], t)[sl] for k, t in enumerate(anim.times)]
    k = 4
    want = (x[k + 1] - x[k - 1]) / (anim.times[k + 1] - anim.times[k - 1])
    got = np.asarray(mesh.GetVelocitiesAttr().Get(float(k)))
    assert np.allclose(got, want, atol=1e-5)
    assert np.abs(want).max() > 0.05  # the piece is moving at that frame


def test_an_interrupted_export_leaves_nothing(tmp_path, scene):
    def interrupt(done, total):  # noqa: ANN001, ANN202
        if done == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        write_usd(tmp_path / "scene.usdc", scene.fragments, scene.rig, scene.anim, progress=interrupt)
    assert list(tmp_path.iterdir()) == []
    # An existing file survives an interrupted overwrite untouched.
    first = write_usd(tmp_path / "scene.usda", scene.fragments, scene.rig, scene.anim)
    before = first.read_bytes()
    with pytest.raises(KeyboardInterrupt):
        write_usd(first, scene.fragments, scene.rig, scene.anim, up_axis="Y", progress=interrupt)
    assert first.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["scene.usda"]


def test_bad_paths_and_options_are_clear_errors(tmp_path, scene):
    args = (scene.fragments, scene.rig, scene.anim)
    with pytest.raises(InputError, match="does not exist"):
        write_usd(tmp_path / "missing" / "a.usdc", *args)
    with pytest.raises(InputError, match="must end in"):
        write_usd(tmp_path / "a.abc", *args)
    (tmp_path / "dir.usda").mkdir()
    with pytest.raises(InputError, match="is a folder"):
        write_usd(tmp_path / "dir.usda", *args)
    with pytest.raises(InputError, match="up_axis"):
        write_usd(tmp_path / "a.usda", *args, up_axis="X")
    with pytest.raises(InputError, match="prim name"):
        write_usd(tmp_path / "a.usda", *args, name="9 lives")
    with pytest.raises(InputError, match="fragments"):
        write_usd(tmp_path / "a.usda", type(scene.fragments)(fragments=list(scene.fragments)[:1]), scene.rig, scene.anim)
    assert [p.name for p in tmp_path.iterdir()] == ["dir.usda"]


def test_usd_problems_catches_a_stale_extent(tmp_path, scene):
    path = write_usd(tmp_path / "a.usda", scene.fragments, scene.rig, scene.anim)
    stage = Usd.Stage.Open(str(path))
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/fracref/object/fragment_000"))
    mesh.GetExtentAttr().Set([(0, 0, 0), (0.1, 0.1, 0.1)], 5.0)
    stage.GetRootLayer().Save()
    problems = usd_problems(path)
    assert len(problems) == 1 and "extent does not bound points at time 5" in problems[0]


def test_usd_problems_catches_an_unbound_subset(tmp_path, scene):
    from pxr import UsdShade

    path = write_usd(tmp_path / "a.usda", scene.fragments, scene.rig, scene.anim)
    stage = Usd.Stage.Open(str(path))
    subset = stage.GetPrimAtPath("/fracref/object/fragment_001/fracture")
    UsdShade.MaterialBindingAPI(subset).UnbindDirectBinding()
    stage.GetRootLayer().Save()
    assert usd_problems(path) == ["/fracref/object/fragment_001/fracture: binds no material"]


def _bound(prim):  # noqa: ANN001, ANN202
    from pxr import UsdShade

    mat, _rel = UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial()
    return mat


def test_subsets_are_bound_to_two_preview_surface_materials(tmp_path, scene):
    from pxr import UsdShade

    path = write_usd(tmp_path / "m.usda", scene.fragments, scene.rig, scene.anim, materials=MaterialOptions(fracture_color=(0.1, 0.2, 0.3)))
    assert usd_problems(path) == []
    stage = Usd.Stage.Open(str(path))
    assert stage.GetPrimAtPath("/fracref/materials").IsA(UsdGeom.Scope)
    colors = {}
    for label in ("exterior", "fracture"):
        mat = UsdShade.Material(stage.GetPrimAtPath(f"/fracref/materials/{label}"))
        shader = mat.ComputeSurfaceSource()[0]
        assert shader.GetIdAttr().Get() == "UsdPreviewSurface"
        colors[label] = tuple(shader.GetInput("diffuseColor").Get())
    assert colors["fracture"] == pytest.approx((0.1, 0.2, 0.3))
    meshes = [p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)]
    assert len(meshes) == len(scene.fragments)
    for prim, frag in zip(meshes, scene.fragments):
        mesh = UsdGeom.Mesh(prim)
        for label in ("exterior", "fracture"):
            subset = stage.GetPrimAtPath(prim.GetPath().AppendChild(label))
            assert _bound(subset).GetPath() == f"/fracref/materials/{label}"
        ok, why = UsdGeom.Mesh.ValidateTopology(mesh.GetFaceVertexIndicesAttr().Get(), mesh.GetFaceVertexCountsAttr().Get(), len(frag.vertices))
        assert ok, why
        dc = UsdGeom.PrimvarsAPI(mesh).GetPrimvar("displayColor")
        assert dc.GetInterpolation() == "uniform"
        per_face = np.asarray(dc.ComputeFlattened())
        assert len(per_face) == len(frag.faces)
        assert np.allclose(per_face[frag.face_kind == 1], (0.1, 0.2, 0.3))
        assert np.allclose(per_face[frag.face_kind == 0], colors["exterior"])


def test_existing_material_prims_are_bound_instead(tmp_path, scene):
    from pxr import Sdf, UsdShade

    path = write_usd(tmp_path / "m.usdc", scene.fragments, scene.rig, scene.anim, materials=MaterialOptions(exterior="/Looks/stone", fracture="/Looks/rough"))
    stage = Usd.Stage.Open(str(path))
    assert not stage.GetPrimAtPath("/fracref/materials/exterior")  # not written when bound elsewhere
    looks = Usd.Stage.CreateNew(str(tmp_path / "looks.usda"))
    for name in ("stone", "rough"):
        UsdShade.Material.Define(looks, f"/Looks/{name}")
    looks.GetRootLayer().Save()
    shot = Usd.Stage.CreateNew(str(tmp_path / "shot.usda"))
    shot.GetRootLayer().subLayerPaths = [str(path), str(tmp_path / "looks.usda")]
    mesh = next(p for p in shot.Traverse() if p.IsA(UsdGeom.Mesh))
    assert _bound(mesh.GetChild("exterior")).GetPath() == Sdf.Path("/Looks/stone")
    assert _bound(mesh.GetChild("fracture")).GetPath() == Sdf.Path("/Looks/rough")
    with pytest.raises(InputError, match="material exterior"):
        write_usd(tmp_path / "bad.usdc", scene.fragments, scene.rig, scene.anim, materials=MaterialOptions(exterior="Looks stone"))
    with pytest.raises(InputError, match="colour"):
        write_usd(tmp_path / "bad.usdc", scene.fragments, scene.rig, scene.anim, materials=MaterialOptions(exterior_color=(2, 0, 0)))


def test_normals_are_face_varying_sharp_at_cracks_and_follow_the_motion(tmp_path, scene):
    anim, frags, rig = scene.anim, scene.fragments, scene.rig
    path = write_usd(tmp_path / "n.usdc", frags, rig, anim)
    stage = Usd.Stage.Open(str(path))
    last = float(anim.frame_count - 1)
    for i, frag in enumerate(frags):
        mesh = UsdGeom.Mesh(stage.GetPrimAtPath(f"/fracref/object/fragment_{i:03d}"))
        nv = UsdGeom.PrimvarsAPI(mesh).GetPrimvar("normals")
        assert nv.GetInterpolation() == "faceVarying"
        assert list(nv.GetAttr().GetTimeSamples()) == [float(k) for k in range(anim.frame_count)]
        for t in (0.0, last):
            n = np.asarray(nv.ComputeFlattened(t)).reshape(-1, 3, 3)
            assert n.shape == (len(frag.faces), 3, 3)
            assert np.allclose(np.linalg.norm(n, axis=2), 1.0, atol=1e-5)
            p = np.asarray(mesh.GetPointsAttr().Get(t), dtype=np.float64)[frag.faces]
            fn = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
            fn /= np.linalg.norm(fn, axis=1, keepdims=True)
            # Every corner normal leans the face's way (blocks: flat faces, so they agree).
            assert np.all(np.einsum("fj,fcj->fc", fn, n) > 0.5)
    # Even with no crease angle (everything smooth), a vertex on a crack edge keeps one normal
    # for its exterior faces and another for its fracture faces; a flat exterior side is smooth.
    stage = Usd.Stage.Open(str(write_usd(tmp_path / "s.usdc", frags, rig, anim, crease_degrees=180.0)))
    checked = 0
    for i, frag in enumerate(frags):
        nv = UsdGeom.PrimvarsAPI(stage.GetPrimAtPath(f"/fracref/object/fragment_{i:03d}")).GetPrimvar("normals")
        n0 = np.asarray(nv.ComputeFlattened(0.0)).reshape(-1, 3, 3)
        kind = np.asarray(frag.face_kind)
        for v in np.unique(frag.faces[kind == 1]):
            rows, cols = np.nonzero(frag.faces == v)
            ext = kind[rows] == 0
            if ext.any() and (~ext).any():
                a, b = n0[rows[ext], cols[ext]], n0[rows[~ext], cols[~ext]]
                assert np.ptp(a, axis=0).max() < 1e-6 and np.ptp(b, axis=0).max() < 1e-6
                assert np.abs(a[0] @ b[0]) < 0.99
                checked += 1
    assert checked > 0


def test_usd_core_validators_find_nothing(tmp_path, scene):
    """Every validator usd-core ships (UsdGeom subsets and extents, UsdShade bindings and
    shader ids, stage metadata, …) passes on a written file."""
    UsdValidation = pytest.importorskip("pxr.UsdValidation")
    path = write_usd(tmp_path / "v.usda", scene.fragments, scene.rig, scene.anim)
    validators = UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
    assert len(validators) > 10
    errors = UsdValidation.ValidationContext(validators).Validate(Usd.Stage.Open(str(path)))
    assert [(e.GetName(), e.GetMessage()) for e in errors] == []
