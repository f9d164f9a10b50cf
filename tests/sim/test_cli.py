"""``fracref simulate`` and ``fracref tetmesh``: outputs, summaries, one-line errors."""

from __future__ import annotations

import meshio
import numpy as np

from fracref.cli import main
from fracref.lowres import load_lowres, load_pvd


def test_simulate_writes_a_valid_animation_and_a_pvd_series(tmp_path, capsys):
    out = tmp_path / "clay.lowres.npz"
    vtu = tmp_path / "series"
    code = main(["simulate", "--mesh", "builtin:clay", "--scenario", "squash", "--tets", "200",
                 "--duration", "0.2", "--substeps", "20", "-o", str(out), "--vtu", str(vtu), "--quiet"])
    assert code == 0
    anim = load_lowres(out)
    assert anim.meta["scenario"] == "squash" and anim.meta["material"] == "clay"
    assert load_pvd(vtu / "clay.pvd").frame_count == anim.frame_count
    summary = capsys.readouterr().out
    for word in ("pieces", "separated faces", "simulated", "wall time"):
        assert word in summary


def test_simulate_rejects_bad_input_in_one_line_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "x.lowres.npz"
    open_mesh = tmp_path / "open.obj"
    open_mesh.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 2 3 4\n")
    cases = [
        ["--mesh", str(open_mesh)],
        ["--mesh", "builtin:rock", "--tets", "3"],
        ["--mesh", "builtin:rock", "--speed", "3"],
        ["--mesh", "builtin:rock", "--scenario", "smash", "--speed", "1e5"],
    ]
    for args in cases:
        assert main(["simulate", *args, "-o", str(out), "--duration", "0.1", "--quiet"]) == 2, args
        err = capsys.readouterr().err.strip()
        assert err.startswith("fracref simulate: error:") and "\n" not in err, err
    assert "edge" in _last_error(tmp_path, open_mesh, capsys)
    assert main(["simulate", "--mesh", "builtin:rock", "-o", str(tmp_path / "no" / "x.lowres.npz")]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == [open_mesh]


def _last_error(tmp_path, mesh, capsys) -> str:
    main(["simulate", "--mesh", str(mesh), "-o", str(tmp_path / "y.lowres.npz"), "--quiet"])
    return capsys.readouterr().err


def test_tetmesh_writes_the_lattice(tmp_path, capsys):
    out = tmp_path / "rock.vtu"
    assert main(["tetmesh", "builtin:rock", "-o", str(out), "--tets", "300"]) == 0
    mesh = meshio.read(out)
    tets = mesh.cells_dict["tetra"]
    frac = mesh.cell_data["inside_fraction"][0]
    assert 150 < len(tets) < 600 and len(frac) == len(tets)
    assert ((frac >= 0) & (frac <= 1)).all() and (frac < 1).any()
    assert "tets" in capsys.readouterr().out
    assert main(["tetmesh", "builtin:rock", "-o", str(tmp_path / "rock.obj")]) == 2
    assert np.all(np.isfinite(mesh.points))
