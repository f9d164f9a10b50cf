"""The fracref command line: info, convert, errors."""

from __future__ import annotations

import json
import shutil
import subprocess

import numpy as np
import pytest

from fracref import __version__
from fracref.cli import main
from fracref.lowres import extract_crack, save_lowres


def test_version(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["--version"])
    assert exit_info.value.code == 0
    assert capsys.readouterr().out.strip() == f"fracref {__version__}"


def test_console_script_is_installed():
    exe = shutil.which("fracref")
    assert exe is not None, "the fracref console script is not on PATH"
    out = subprocess.run([exe, "--help"], capture_output=True, text=True, check=True)
    assert "info" in out.stdout and "convert" in out.stdout
    bare = subprocess.run([exe], capture_output=True, text=True)
    assert bare.returncode == 2 and "usage" in bare.stdout


def test_info_json_describes_the_animation(tmp_path, capsys, three_pieces):
    path = save_lowres(three_pieces, tmp_path / "a.lowres.npz")
    assert main(["info", str(path), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    crack = extract_crack(three_pieces)
    assert s["nodes"] == three_pieces.node_count and s["tets"] == three_pieces.tet_count
    assert s["frames"] == 11 and s["duration"] == pytest.approx(1.0) and s["fps"] == pytest.approx(10.0)
    assert s["pieces"] == 3 and sorted(s["piece_tet_counts"]) == sorted(crack.piece_tet_counts.tolist())
    assert s["crack_faces"] == len(crack.faces) and s["junction_edges"] == 2
    assert s["first_separation"] == pytest.approx(0.3) and s["last_separation"] == pytest.approx(0.5)
    assert s["valid"] and s["problems"] == []


def test_info_table(tmp_path, capsys, slit):
    path = save_lowres(slit, tmp_path / "s.lowres.npz")
    assert main(["info", str(path)]) == 0
    out = capsys.readouterr().out
    for word in ("nodes", "tets", "frames", "pieces", "crack faces", "4 partial", "2 tip edges", "validation", "ok"):
        assert word in out


def test_info_reports_problems_with_exit_code_2(tmp_path, capsys, two_pieces):
    path = tmp_path / "bad.npz"
    tets = two_pieces.tets.copy()
    tets[0] = tets[0][[1, 0, 2, 3]]
    with open(path, "wb") as fh:
        np.savez(fh, rest_positions=two_pieces.rest_positions, tets=tets, times=two_pieces.times, frames=two_pieces.frames)
    assert main(["info", str(path)]) == 2
    out = capsys.readouterr().out
    assert "inverted" in out and "[0]" in out
    assert main(["info", str(path), "--json"]) == 2
    s = json.loads(capsys.readouterr().out)
    assert not s["valid"] and s["problems"][0]["key"] == "tets"


def test_missing_file_is_one_line_and_exit_2(tmp_path, capsys):
    assert main(["info", str(tmp_path / "nope.npz")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "no such file" in err and "Traceback" not in err


def test_convert_both_ways(tmp_path, capsys, three_pieces):
    npz = save_lowres(three_pieces, tmp_path / "a.lowres.npz")
    assert main(["convert", str(npz), str(tmp_path / "a.pvd")]) == 0
    assert main(["convert", str(tmp_path / "a.pvd"), str(tmp_path / "b.npz")]) == 0
    assert main(["info", str(tmp_path / "b.npz"), "--json"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[0].startswith("wrote")
    assert main(["convert", str(npz), str(tmp_path / "c.obj")]) == 2
    assert main(["convert", str(npz), str(tmp_path / "no" / "dir" / "c.npz")]) == 2
    assert not (tmp_path / "c.obj").exists()
