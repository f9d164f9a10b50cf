"""The typed stub `_core.pyi` and the native module stay in step; its errors are fracref's."""

from __future__ import annotations

import ast
import inspect
from pathlib import Path

import numpy as np
import pytest

import fracref
from fracref import _core
from fracref.errors import InputError


def params(fn: ast.FunctionDef) -> list[str]:
    a = fn.args
    return [x.arg for x in a.posonlyargs + a.args + a.kwonlyargs]


def stub() -> tuple[dict[str, list[str]], dict[str, dict[str, list[str]]]]:
    tree = ast.parse((Path(fracref.__file__).parent / "_core.pyi").read_text())
    functions, classes = {}, {}
    for node in tree.body:
        if isinstance(node, ast.FunctionDef):
            functions[node.name] = params(node)
        elif isinstance(node, ast.ClassDef):
            classes[node.name] = {n.name: params(n) for n in node.body if isinstance(n, ast.FunctionDef)}
    return functions, classes


def test_every_native_function_is_in_the_stub_with_its_parameters():
    functions, _ = stub()
    native = {n for n, o in vars(_core).items() if inspect.isbuiltin(o) and not n.startswith("_")}
    assert native == set(functions)
    for name in native:
        assert list(inspect.signature(getattr(_core, name)).parameters) == functions[name], name


def test_every_native_class_and_method_is_in_the_stub():
    _, classes = stub()
    native = {n: o for n, o in vars(_core).items() if inspect.isclass(o)}
    assert set(native) == set(classes)
    for name, cls in native.items():
        methods = {m for m in vars(cls) if not m.startswith("_")}
        assert methods == {m for m in classes[name] if not m.startswith("_")}, name
        for m in methods:
            sig = list(inspect.signature(getattr(cls, m)).parameters)
            assert [p for p in sig if p != "self"] == [p for p in classes[name][m] if p != "self"], f"{name}.{m}"


@pytest.mark.parametrize(
    "call",
    [
        lambda: _core.interior_faces(np.full((1, 4), 5, dtype=np.int64), 2),
        lambda: _core.surface_problems(np.zeros((3, 2)), np.zeros((1, 3), dtype=np.int64)),
        lambda: _core.self_intersections(np.zeros((3, 3)), np.array([[0, 1, -1]])),
        lambda: _core.Field.combine([_core.Field.uniform(1.0)], "xor"),
        lambda: _core.Field.uniform(1.0).with_stress(np.eye(3), np.array([[0, 1, 2]]), surface_vertices=np.eye(3)),
    ],
    ids=["node range", "shape", "index", "option", "surface pair"],
)
def test_argument_errors_found_by_the_bindings_are_input_errors(call):
    """One line from the command line (FracrefError), and a ValueError for other code."""
    with pytest.raises(InputError):
        call()
