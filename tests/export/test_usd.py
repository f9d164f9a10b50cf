"""Stage ⑦: USD export read back with usd-core."""

from __future__ import annotations

import numpy as np
import pytest

from fracref import InputError
from fracref.export import NEVER, usd_problems, write_usd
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
