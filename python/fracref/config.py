"""Shot settings of ``fracref refine``: documented defaults, a TOML file, command-line overrides.

Precedence: command line > ``--config shot.toml`` > defaults: the core's (``_core.defaults()``),
0 / empty for "the library chooses", or ``fracref refine``'s own, said so. Every key has one
name, the same in the TOML file (``[section] key``), in Python (``Settings.section.key``) and on
the command line (``--section-key``, with the short forms listed in :data:`FLAGS`).
"""

from __future__ import annotations

import dataclasses
import os
import tomllib
from dataclasses import dataclass, fields
from dataclasses import field as _field
from pathlib import Path
from typing import Any

from . import _core
from .errors import InputError, not_a_file

__all__ = ["Settings", "load_settings", "dump_settings", "FLAGS"]


@dataclass
class StrengthSettings:
    """The material strength field s(x) (DESIGN.md §3)."""

    preset: str = "rock"
    """A preset (uniform, rock, clay, wood, marble, glass) or a volume file (.npy + .json, .nrrd)."""
    scale: float = 0.0
    """Feature size in scene units (grain size, ring or vein spacing); 0 sizes it to the crack:
    the preset's ``feature_scale`` × the mean low-res crack edge ℓ (fracref.field.DEFAULTS).
    Smaller makes the crack rougher, larger makes it follow broader features."""
    contrast: float = _core.defaults()["preset"]["contrast"]
    """Sharpness of the weak features, in (0, 1]: the weak bands' width ∝ 1/contrast, so lower
    is softer and wider."""
    s_min: float = 0.0
    """The lowest strength, in (0, 1]; 0 takes the preset's own (fracref.field.DEFAULTS; volumes
    0.1). Lower makes the weak material pull harder."""
    seed: int = _core.defaults()["preset"]["seed"]
    """Seed of the procedural texture."""


@dataclass
class FieldSettings:
    """The separation field ψ = s · (1 + (d/w)²)."""

    band_width: float = 0.0
    """Stress band width w in scene units; 0 means 1.5 × the mean low-res crack edge length."""


@dataclass
class RefineSettings:
    """Crack refinement (DESIGN.md §4)."""

    target_edge: float = 0.0
    """Target (minimum) crack edge length in scene units; 0 derives it from the vertex budget."""
    vertex_budget: int = _core.defaults()["refine"]["vertex_budget"]
    """The most crack vertices refinement may create."""
    iterations: int = 0
    """Flow/remesh rounds; 0 chooses from the budget (the library's rounds, plus one per halving
    of the target edge below 1/8 of the low-res edge, so the first rounds flow on the coarse
    crack)."""
    travel_sweeps: int = _core.defaults()["refine"]["travel_sweeps"]
    """Sweeps of per-vertex line searches per round: how far the crack travels toward weak
    material (0: only the explicit flow, which keeps it near the low-res faces). Should assembly
    find the crack touching E without crossing it, refinement runs again with half as many."""
    candidates: int = 0
    """Random candidate points per face per round, inserted where ψ is resolved worst; 0 (this
    command's own choice, not the library's default) refines by edge splits alone, which lets
    the flow travel farther into the weak material."""
    seed: int = _core.defaults()["refine"]["seed"]
    """Seed of the random candidate points (same seed, same result)."""


@dataclass
class OutputSettings:
    """What to write. Empty strings mean "do not write"."""

    usd: str = ""
    """USD file (.usd, .usda, .usdc) with every fragment animated."""
    obj_seq: str = ""
    """Folder for one OBJ per frame."""
    ply_seq: str = ""
    """Folder for one PLY per frame."""
    fragments: str = ""
    """Folder for the rest-pose fragments (one mesh each) and fragments.json."""
    up_axis: str = ""
    """USD up axis, Y or Z; empty takes the animation's (the built-in simulator's is Y), else Z."""
    meters_per_unit: float = 0.0
    """USD scene scale; 0 takes the animation's (meta meters_per_unit or units), else 1."""
    material_exterior: str = ""
    """Path of an existing material prim (e.g. /Looks/stone, from a layer you sublayer) to bind
    to the exterior faces instead of the written /fracref/materials/exterior."""
    material_fracture: str = ""
    """The same for the fracture (crack) faces."""
    exterior_color: str = "0.8 0.8 0.8"
    """Base colour of the exterior material: three numbers 0..1 or #rrggbb."""
    fracture_color: str = "0.8 0.35 0.2"
    """Base colour of the fracture material: three numbers 0..1 or #rrggbb."""


@dataclass
class Settings:
    """Every knob of ``fracref refine``."""

    strength: StrengthSettings = _field(default_factory=StrengthSettings)
    field: FieldSettings = _field(default_factory=FieldSettings)
    refine: RefineSettings = _field(default_factory=RefineSettings)
    output: OutputSettings = _field(default_factory=OutputSettings)

    def sections(self) -> dict[str, Any]:
        """Section name → section object."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def as_dict(self) -> dict[str, dict[str, Any]]:
        """Plain nested dict (for reports)."""
        return dataclasses.asdict(self)


FLAGS: dict[str, tuple[str, str]] = {
    "--strength": ("strength", "preset"),
    "--seed": ("refine", "seed"),
    "--band-width": ("field", "band_width"),
    "--target-edge": ("refine", "target_edge"),
    "--vertex-budget": ("refine", "vertex_budget"),
    "--obj-seq": ("output", "obj_seq"),
    "--ply-seq": ("output", "ply_seq"),
    "--fragments": ("output", "fragments"),
    "--material-exterior": ("output", "material_exterior"),
    "--material-fracture": ("output", "material_fracture"),
}
"""Short command-line forms of the most used keys (every key also has ``--section-key``)."""


def _doc(cls: type, name: str) -> str:
    """The docstring under a dataclass field (its documented meaning)."""
    import ast
    import inspect
    import textwrap

    tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    body = tree.body[0].body  # type: ignore[attr-defined]
    for node, nxt in zip(body, body[1:]):
        if isinstance(node, ast.AnnAssign) and getattr(node.target, "id", None) == name:
            if isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant):
                return " ".join(str(nxt.value.value).split())
    return ""


def key_help(section: str, key: str) -> str:
    """The documented meaning of ``[section] key``."""
    return _doc(type(getattr(Settings(), section)), key)


_KIND = {int: "an integer", float: "a number", str: "a string"}


def _coerce(section: str, key: str, value: Any, default: Any, source: str) -> Any:
    kind = type(default)
    wrong = InputError(f"{source}: [{section}] {key} = {value!r} must be {_KIND[kind]}")
    if isinstance(value, bool) or (kind is str) != isinstance(value, str):
        raise wrong
    try:
        if kind is int:
            if isinstance(value, float) and not value.is_integer():
                raise ValueError
            return int(value)
        if kind is float:
            return float(value)
        return str(value)
    except (TypeError, ValueError):
        raise wrong from None


def apply(settings: Settings, values: dict[str, Any], source: str) -> Settings:
    """Override ``settings`` with ``{section: {key: value}}``; unknown keys are an error."""
    sections = settings.sections()
    for section, table in values.items():
        if section not in sections:
            raise InputError(f"{source}: unknown section [{section}]; sections are {', '.join(sections)}")
        if not isinstance(table, dict):
            raise InputError(f"{source}: [{section}] must be a table of keys")
        obj = sections[section]
        names = [f.name for f in fields(obj)]
        for key, value in table.items():
            if key not in names:
                raise InputError(f"{source}: unknown key [{section}] {key}; keys of [{section}] are {', '.join(names)}")
            setattr(obj, key, _coerce(section, key, value, getattr(obj, key), source))
    return settings


def load_settings(path: str | os.PathLike[str] | None = None, overrides: dict[str, dict[str, Any]] | None = None) -> Settings:
    """Defaults, then the TOML file at ``path`` (if any), then ``overrides``."""
    settings = Settings()
    if path is not None:
        p = Path(path)
        if not p.is_file():
            raise not_a_file(p)
        try:
            values = tomllib.loads(p.read_text())
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
            raise InputError(f"{p}: not valid TOML ({exc})") from None
        apply(settings, values, str(p))
    if overrides:
        apply(settings, overrides, "command line")
    return settings


def _toml_value(v: Any) -> str:
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, float):
        return repr(v)
    return str(v)


def dump_settings(settings: Settings | None = None) -> str:
    """The settings as TOML, each key preceded by its documented meaning."""
    settings = settings or Settings()
    lines = ["# fracref refine settings. Command-line flags override these; see fracref refine --help.", ""]
    for name, obj in settings.sections().items():
        lines.append(f"[{name}]")
        for f in fields(obj):
            lines.append(f"# {_doc(type(obj), f.name)}")
            lines.append(f"{f.name} = {_toml_value(getattr(obj, f.name))}")
        lines.append("")
    return "\n".join(lines)
