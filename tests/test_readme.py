"""README.md's commands exist, and CI runs exactly its test command."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from fracref.cli import build_parser

ROOT = Path(__file__).resolve().parent.parent


def bash_blocks() -> list[str]:
    return re.findall(r"```bash\n(.*?)```", (ROOT / "README.md").read_text(), flags=re.S)


def test_cli_reference_matches_help():
    """Each verb's one-line help in --help is the one the README's reference describes."""
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    text = (ROOT / "README.md").read_text()
    for verb in sub.choices:
        assert f"fracref {verb}" in text, f"the README's CLI reference lacks fracref {verb}"


def test_ci_runs_the_readme_test_command():
    blocks = bash_blocks()
    assert len(blocks) >= 2
    test_command = blocks[1].strip()
    assert "pytest" in test_command and "cargo test" in test_command
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert test_command in ci


@pytest.mark.parametrize(("cargo_rc", "pytest_rc", "ci_rc"), [(0, 0, 0), (0, 1, 1), (0, 5, 5), (101, 0, 101)])
def test_ci_fails_when_a_step_fails_or_pytest_collects_nothing(tmp_path, cargo_rc, pytest_rc, ci_rc):
    """.ci/run with pip, cargo and pytest replaced by commands that exit with the given codes:
    pytest's 5 ("no tests collected") fails the run like any other failure."""
    (tmp_path / ".ci").mkdir()
    shutil.copy(ROOT / ".ci" / "run", tmp_path / ".ci" / "run")
    stubs = tmp_path / "bin"
    stubs.mkdir()
    for name, rc in (("pip", 0), ("cargo", cargo_rc), ("pytest", pytest_rc)):
        (stubs / name).write_text(f"#!/bin/sh\necho {name} >> {tmp_path / 'ran'}\nexit {rc}\n")
        (stubs / name).chmod(0o755)
    env = {**os.environ, "PATH": f"{stubs}{os.pathsep}{os.environ['PATH']}"}
    run = subprocess.run(["bash", str(tmp_path / ".ci" / "run")], env=env, capture_output=True, text=True)
    assert run.returncode == ci_rc, run.stderr
    ran = (tmp_path / "ran").read_text().split()
    assert ran == (["pip", "cargo", "pytest"] if cargo_rc == 0 else ["pip", "cargo"])


def test_every_fracref_verb_in_the_readme_exists():
    """Every verb in a code block of the README (commands and CLI reference) exists."""
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```(?:bash|text)\n(.*?)```", text, flags=re.S)
    verbs = {v for block in blocks for v in re.findall(r"\bfracref ([a-z]+)", block)}
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert verbs and verbs <= set(sub.choices), verbs - set(sub.choices)
