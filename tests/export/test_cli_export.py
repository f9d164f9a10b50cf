"""``fracref refine`` options for materials and the glTF reach the files."""

from __future__ import annotations

import json

import pytest

from fracref.cli import main
from fracref.lowres import save_lowres, split_block
from regions import thirds

pxr = pytest.importorskip("pxr")
from pxr import Usd, UsdGeom, UsdShade  # noqa: E402


def test_refine_binds_given_materials_colours_and_writes_the_gltf(tmp_path, capsys):
    anim = split_block((4, 4, 2), spacing=0.5, label=thirds, frames=5, separate_at=[0.2, 0.4, 0.6])
    lowres = save_lowres(anim, tmp_path / "three.lowres.npz")
    code = main([
        "refine", str(lowres), "-o", str(tmp_path / "a.usda"), "--fragments", str(tmp_path / "rest"),
        "--vertex-budget", "400", "--refine-iterations", "1",
        "--material-fracture", "/Looks/rough", "--output-exterior-color", "#ff0000",
    ])
    assert code == 0, capsys.readouterr().err
    stage = Usd.Stage.Open(str(tmp_path / "a.usda"))
    meshes = [p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)]
    assert len(meshes) == 3
    shader = UsdShade.Material(stage.GetPrimAtPath("/fracref/materials/exterior")).ComputeSurfaceSource()[0]
    assert tuple(shader.GetInput("diffuseColor").Get()) == pytest.approx((1.0, 0.0, 0.0))
    assert not stage.GetPrimAtPath("/fracref/materials/fracture")
    for prim in meshes:
        rel = UsdShade.MaterialBindingAPI(prim.GetChild("fracture")).GetDirectBindingRel()
        assert [str(t) for t in rel.GetTargets()] == ["/Looks/rough"]
        mat, _ = UsdShade.MaterialBindingAPI(prim.GetChild("exterior")).ComputeBoundMaterial()
        assert mat.GetPath() == "/fracref/materials/exterior"
    meta = json.loads((tmp_path / "rest" / "fragments.json").read_text())
    assert meta["gltf"]["file"] == "fragments.glb" and len(meta["fragments"]) == 3
    assert all(e["separation_time"] is not None for e in meta["fragments"])


@pytest.mark.parametrize(("flag", "value", "words"), [
    ("--material-exterior", "Looks/stone", "absolute path of a material prim"),
    ("--output-fracture-color", "red", "three numbers"),
])
def test_bad_material_options_are_one_line_exit_2(tmp_path, capsys, flag, value, words):
    anim = split_block((4, 4, 2), spacing=0.5, label=thirds, frames=3, separate_at=[0.2, 0.4, 0.6])
    lowres = save_lowres(anim, tmp_path / "three.lowres.npz")
    code = main(["refine", str(lowres), "-o", str(tmp_path / "a.usdc"), flag, value])
    err = capsys.readouterr().err
    assert code == 2 and words in err and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["three.lowres.npz"]
