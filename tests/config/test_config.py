"""Shot settings: defaults, TOML, precedence, errors."""

from __future__ import annotations

import tomllib

import pytest

from fracref import InputError
from fracref.config import Settings, dump_settings, key_help, load_settings


def test_dump_round_trips_and_documents_every_key():
    text = dump_settings()
    values = tomllib.loads(text)
    assert load_settings(overrides=values) == Settings()
    for section, table in values.items():
        for key in table:
            assert key_help(section, key), f"[{section}] {key} has no documentation"
            assert f"# {key_help(section, key)}\n{key} =" in text


def test_precedence_command_line_over_file_over_defaults(tmp_path):
    path = tmp_path / "shot.toml"
    path.write_text('[strength]\npreset = "wood"\nscale = 0.5\n[refine]\nvertex_budget = 5000\n')
    s = load_settings(path, overrides={"refine": {"vertex_budget": 7000}})
    assert s.strength.preset == "wood" and s.strength.scale == 0.5
    assert s.refine.vertex_budget == 7000
    assert s.refine.seed == Settings().refine.seed


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("[strenght]\npreset = 'rock'\n", "unknown section [strenght]"),
        ("[refine]\nbudget = 3\n", "unknown key [refine] budget; keys of [refine] are target_edge"),
        ("[refine]\nvertex_budget = 'many'\n", "must be an integer"),
        ("[refine]\nvertex_budget = 2.5\n", "must be an integer"),
        ("[refine\n", "not valid TOML"),
    ],
)
def test_bad_files(tmp_path, text, fragment):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(InputError) as info:
        load_settings(path)
    assert fragment in str(info.value) and str(path) in str(info.value)


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        load_settings(tmp_path / "none.toml")
