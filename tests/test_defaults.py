"""Every default is the core's (`_core.defaults()`, built from the Rust `Default`s and preset
table): the stub, the Python wrappers and the command line restate none of their own."""

from __future__ import annotations

import ast
import inspect
import re
import tomllib
from pathlib import Path

import pytest

import fracref
from fracref import _core
from fracref.cli import build_parser, main
from fracref.config import Settings
from fracref.field import DEFAULTS, preset
from fracref.lowres import extract_crack
from fracref.refine import refine_crack
from fracref.sim import simulate

CORE = _core.defaults()

# `fracref refine`'s own choices, documented in config.py: 0 means "sized by the pipeline".
REFINE_POLICY = {"target_edge": 0.0, "iterations": 0, "candidates": 0}


def defaults_of(fn) -> dict[str, object]:  # noqa: ANN001
    return {n: p.default for n, p in inspect.signature(fn).parameters.items() if p.default is not p.empty}


def stub_defaults() -> dict[str, dict[str, object]]:
    """`name` or `Class.name` → {parameter: literal default} of `_core.pyi`."""
    out = {}
    tree = ast.parse((Path(fracref.__file__).parent / "_core.pyi").read_text())
    for fn, prefix in [(n, "") for n in tree.body] + [
        (m, f"{c.name}.") for c in tree.body if isinstance(c, ast.ClassDef) for m in c.body
    ]:
        if isinstance(fn, ast.FunctionDef):
            a = fn.args
            positional = (a.posonlyargs + a.args)[len(a.posonlyargs + a.args) - len(a.defaults) :]
            pairs = list(zip(positional, a.defaults)) + [(x, d) for x, d in zip(a.kwonlyargs, a.kw_defaults) if d]
            out[prefix + fn.name] = {x.arg: ast.literal_eval(d) for x, d in pairs}
    return out


def test_the_stub_states_the_native_defaults():
    """A `None` in the stub is the binding's fall back to the core's `Default`."""
    for name, stated in stub_defaults().items():
        owner, _, attr = name.rpartition(".")
        fn = getattr(_core, owner) if attr == "__init__" else getattr(getattr(_core, owner) if owner else _core, attr)
        native = defaults_of(fn)
        assert stated == native, name
    assert set(stub_defaults()["refine_crack"]) >= set(CORE["refine"])


def test_the_bindings_fall_back_to_the_core():
    assert all(defaults_of(_core.refine_crack)[k] is None for k in CORE["refine"])
    assert all(defaults_of(_core.simulate)[k] is None for k in CORE["sim"])
    assert defaults_of(_core.Field.preset)["contrast"] is None and defaults_of(_core.Field.preset)["seed"] is None
    assert "s_min=0.9" in repr(_core.Field.preset("glass")) and f"scale={DEFAULTS['glass']['scale']}" in repr(_core.Field.preset("glass"))


def test_the_python_wrappers_use_the_core_defaults():
    assert {k: defaults_of(refine_crack)[k] for k in CORE["refine"]} == CORE["refine"]
    assert {k: defaults_of(preset)[k] for k in CORE["preset"]} == CORE["preset"]
    sim = defaults_of(simulate)
    assert {k: sim[k] for k in ("duration", "fps", "seed", "iterations", "min_piece")} == {
        k: CORE["sim"][k] for k in ("duration", "fps", "seed", "iterations", "min_piece")
    }
    assert sim["heal_slits"] is None  # the binding's fall back


def test_the_command_line_defaults_are_the_core_s(capsys):
    assert main(["refine", "--dump-config"]) == 0
    dumped = tomllib.loads(capsys.readouterr().out)
    assert dumped["refine"] == {**{k: CORE["refine"][k] for k in dumped["refine"]}, **REFINE_POLICY}
    assert {k: dumped["strength"][k] for k in CORE["preset"]} == CORE["preset"]
    assert dumped == Settings().as_dict()
    sub = next(a for a in build_parser()._actions if a.dest == "command").choices["simulate"]
    cli = {a.dest: a.default for a in sub._actions}
    assert {k: cli[k] for k in ("duration", "fps", "seed")} == {k: CORE["sim"][k] for k in ("duration", "fps", "seed")}


@pytest.mark.parametrize("name", sorted(DEFAULTS))
def test_refine_s_strength_is_the_core_preset(name, three_pieces):
    """`fracref refine --strength NAME` samples NAME's own s_min and feature scale."""
    from fracref.field.separation import mean_edge_length
    from fracref.pipeline import _strength_field

    settings = Settings()
    settings.strength.preset = name
    crack = extract_crack(three_pieces)
    label = repr(_strength_field(settings, crack))
    s_min, scale = (float(re.search(rf"{k}=([^,)]+)", label).group(1)) for k in ("s_min", "scale"))
    assert s_min == DEFAULTS[name]["s_min"]
    assert scale == pytest.approx(DEFAULTS[name]["feature_scale"] * mean_edge_length(crack))


def test_the_readme_states_the_core_s_materials():
    """The README's material table (strength, crack_stretch, max_stretch) is the core's."""
    from fracref.sim import MATERIALS

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text(encoding="utf-8")
    rows = {m.group(1): m.group(2, 3, 4) for m in re.finditer(r"^\s*\| (brittle|wood|jello|clay) \| ([0-9.e]+)[^|]*\| ([0-9.]+) \| ([^|]+) \|$", readme, re.M)}
    assert set(rows) == set(CORE["materials"]) == set(MATERIALS)
    for name, (strength, crack_stretch, max_stretch) in rows.items():
        core = CORE["materials"][name]
        assert float(strength) == core["strength"], name
        assert float(crack_stretch) == core["crack_stretch"], name
        stated = float(max_stretch.split()[0]) if max_stretch.strip()[0].isdigit() else float("inf")
        assert stated == core["max_stretch"], name
