"""The typed stub `_core.pyi` and the native module stay in step."""

from __future__ import annotations

import ast
import inspect
from pathlib import Path

import fracref
from fracref import _core


def stub_functions() -> dict[str, list[str]]:
    tree = ast.parse((Path(fracref.__file__).parent / "_core.pyi").read_text())
    out = {}
    for node in tree.body:
        if isinstance(node, ast.FunctionDef):
            a = node.args
            out[node.name] = [x.arg for x in a.posonlyargs + a.args + a.kwonlyargs]
    return out


def test_every_native_function_is_in_the_stub_with_its_parameters():
    stub = stub_functions()
    native = {name for name, obj in vars(_core).items() if callable(obj) and not name.startswith("_")}
    assert native == set(stub)
    for name in native:
        params = list(inspect.signature(getattr(_core, name)).parameters)
        assert params == stub[name], name
