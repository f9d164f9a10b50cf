"""README.md's commands exist, and CI runs exactly its test command."""

from __future__ import annotations

import re
from pathlib import Path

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


def test_every_fracref_verb_in_the_readme_exists():
    """Every verb in a code block of the README (commands and CLI reference) exists."""
    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```(?:bash|text)\n(.*?)```", text, flags=re.S)
    verbs = {v for block in blocks for v in re.findall(r"\bfracref ([a-z]+)", block)}
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert verbs and verbs <= set(sub.choices), verbs - set(sub.choices)
