"""No compiled function in ehss takes more than 8 arguments (issue 22): the laws, the loop and
their helpers read their inputs from a few named records (``Context``, ``ObserverContext``,
``Loop``, ...). Found by reading the sources (ast), so a function is counted whether or not any
test compiles it."""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "ehss"
MAX_ARGS = 8

#: decorators (and wrapping calls ``name = law(fn)``) that compile a function
COMPILERS = {"law", "inline_law", "njit", "jit", "intrinsic", "generated_jit", "vectorize",
             "cfunc", "overload", "register_jitable"}

def _name(node) -> str | None:
    """The compiler a decorator or call names: ``law``, ``pl.law``, ``njit(...)``, ..."""
    if isinstance(node, ast.Call):
        return _name(node.func)
    if isinstance(node, ast.Attribute):
        return node.attr
    if isinstance(node, ast.Name):
        return node.id
    return None


def _count(fn: ast.FunctionDef, intrinsic: bool) -> int:
    a = fn.args
    n = len(a.posonlyargs) + len(a.args) + len(a.kwonlyargs)
    n += (a.vararg is not None) + (a.kwarg is not None)
    return n - 1 if intrinsic else n  # an intrinsic's first argument is numba's typing context


def _visit(node, prefix, rel, out, defs, wrapped) -> None:
    """Collect the compiled functions below ``node`` into ``out``, every def into ``defs`` (name
    -> (node, qualified name)) and the names wrapped by a compiling call into ``wrapped``."""
    for child in ast.iter_child_nodes(node):
        if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef):
            qual = prefix + child.name
            defs[child.name] = (child, qual)
            kinds = {_name(d) for d in child.decorator_list}
            if kinds & COMPILERS:
                out[f"{rel}::{qual}"] = _count(child, "intrinsic" in kinds)
            _visit(child, qual + ".", rel, out, defs, wrapped)
        elif isinstance(child, ast.ClassDef):
            _visit(child, prefix + child.name + ".", rel, out, defs, wrapped)
        else:
            if isinstance(child, ast.Call) and _name(child) in COMPILERS:
                for arg in child.args:  # law(fn) or law(fn.py_func)
                    target = arg.value if isinstance(arg, ast.Attribute) else arg
                    if isinstance(target, ast.Name):
                        wrapped.add(target.id)
            _visit(child, prefix, rel, out, defs, wrapped)


def compiled_functions() -> dict[str, int]:
    """'path::qualname' -> number of arguments, for every compiled function in src/ehss."""
    out: dict[str, int] = {}
    for path in sorted(SRC.rglob("*.py")):
        rel = path.relative_to(SRC).as_posix()
        defs: dict = {}
        wrapped: set[str] = set()
        _visit(ast.parse(path.read_text(), str(path)), "", rel, out, defs, wrapped)
        for name in wrapped:
            if name in defs and f"{rel}::{defs[name][1]}" not in out:
                fn, qual = defs[name]
                out[f"{rel}::{qual}"] = _count(fn, False)
    return out


def test_the_scan_finds_the_compiled_functions():
    """(A scan that found nothing would pass the next test vacuously.)"""
    found = compiled_functions()
    for key in ("controllers/ocncs.py::ocncs_law", "controllers/backstepping.py::backstep",
                "simulation/kernel.py::_closed_loop_rhs", "simulation/kernel.py::control_sample",
                "observers/esmo.py::esmo_discrete_step", "simulation/dispatch.py::no_controller",
                "plant/dynamics.py::plant_deriv", "core/jit.py::_as_tuple_intrinsic.as_tuple"):
        assert key in found, key
    assert found["controllers/ocncs.py::ocncs_law"] == 1
    # (arr, n): the typing context is not counted
    assert found["core/jit.py::_as_tuple_intrinsic.as_tuple"] == 2


def test_no_compiled_function_takes_more_than_8_arguments():
    found = compiled_functions()
    over = {k: n for k, n in found.items() if n > MAX_ARGS}
    assert not over, f"compiled functions over {MAX_ARGS} arguments: {over}"
