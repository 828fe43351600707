"""The dispatch from the loop to the laws is generated Python a reader can print
(ehss.simulation.dispatch, ehss.simulation.explain, ``ehss explain``): it covers every
registered family, names the laws it calls, and is the very source that is compiled."""

from __future__ import annotations

import importlib
import re
import sys
from pathlib import Path

import ehss
from ehss.cli.main import main
from ehss.controllers import BUILTIN as CONTROLLERS
from ehss.controllers import registered as registered_controllers
from ehss.observers import BUILTIN as OBSERVERS
from ehss.observers import registered as registered_observers
from ehss.simulation import dispatch, explain, family, kernel

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "examples"), str(Path(__file__).parent / "plugins")]
import custom_controller  # noqa: E402
import pid_plugin  # noqa: E402

PLACEHOLDER = re.compile(r"\b[cpods][1-6]\b|\bHAS_STEP\b|\bOWN_DERIV\b|\bMAX_SLOTS\b")


def _name(fn) -> str:
    return fn.py_func.__name__


def test_the_builtin_dispatch_names_every_builtin_law_by_its_code():
    src = kernel.DISPATCH.source
    for cls in CONTROLLERS[1:]:
        assert f"if kind == {cls.kind}:  # {cls.type_name}\n        return {_name(cls.law)}(c)" \
            in src
        if cls.project is not None:
            assert f"kind == {cls.kind}:  # {cls.type_name}\n        {_name(cls.project)}(" in src
    for cls in OBSERVERS[1:]:
        assert f"kind == {cls.kind}:  # {cls.type_name}\n        {_name(cls.injections)}(" in src
        if cls.discrete_step is not None:
            assert f"{_name(cls.discrete_step)}(o, Q_L, T)" in src
    assert "return no_controller(c)" in src and "no_injections(" in src


def test_every_registered_family_is_covered():
    """Built-ins by code in the built-in dispatch; every plug-in (the example's and the tests')
    as the only law of its own family's dispatch."""
    plugins = [c for c in registered_controllers()[1:] if c not in CONTROLLERS]
    assert custom_controller.SlidingMode in plugins and pid_plugin.PIDPlugin in plugins
    for cls in plugins:
        src = family.family((cls, None)).dispatch.source
        assert f"return {_name(cls.law)}(c)  # {cls.type_name}: this family's only" in src
        assert f"from {cls.__module__} import {_name(cls.law)}" in src
        assert "kind == " not in src.split("def controller_project")[0]
    for cls in registered_observers()[1:]:
        assert cls in OBSERVERS or _name(cls.injections) in family.family(
            (None, cls)).dispatch.source


def test_explain_names_the_scenarios_law_and_code():
    sc = ehss.paper_setup("ESMO-OCNCS")
    text = explain(sc)
    assert text.startswith("# scenario: controller OCNCS (code 2), observer ESMO (code 1)")
    assert "return ocncs_law(c)" in text and "esmo_injections(o)" in text
    plug = ehss.Scenario(controller=custom_controller.SlidingMode())
    text = explain(plug)
    assert "return sliding_mode(c)" in text
    assert "from custom_controller import sliding_mode" in text
    assert f"compiled family {family.kernels_for(plug).tag!r}" in text


def test_the_printed_source_is_what_is_compiled():
    d = kernel.DISPATCH
    namespace: dict = {}
    exec(compile(d.source, "<explain>", "exec"), namespace)  # noqa: S102
    for name in dispatch.FUNCTIONS:
        assert namespace[name].__code__.co_code == d.functions[name].py_func.__code__.co_code
        assert d.functions[name].py_func.__qualname__ == f"{name}__{d.tag}"


def test_no_placeholder_globals_remain():
    for module in (dispatch, kernel, family):
        left = [n for n in vars(module) if PLACEHOLDER.fullmatch(n)]
        assert not left, (module.__name__, left)
    assert not PLACEHOLDER.search(Path(dispatch.__file__).read_text())
    assert not PLACEHOLDER.search(kernel.DISPATCH.source)


PLUGIN = '''
from dataclasses import dataclass
from typing import ClassVar

import ehss.plugins as pl


@pl.law
def edited_law(c):
    return {value}


@dataclass(frozen=True)
class Edited(pl.Controller):
    type_name: ClassVar[str] = "EditedDispatchTest"
    law: ClassVar = edited_law
'''


def test_an_edited_plugin_gets_a_fresh_tag(tmp_path, monkeypatch):
    """(Not registered: the registry stays as the other tests see it.)"""
    path = tmp_path / "edited_dispatch_plugin.py"
    path.write_text(PLUGIN.format(value="0.0"))
    monkeypatch.syspath_prepend(str(tmp_path))
    mod = importlib.import_module("edited_dispatch_plugin")
    try:
        first = dispatch.build(mod.Edited, OBSERVERS)
        assert "from edited_dispatch_plugin import edited_law" in first.source
        assert dispatch.build(mod.Edited, OBSERVERS) is first  # one build per process
        path.write_text(PLUGIN.format(value="1.0"))
        mod = importlib.reload(mod)
        second = dispatch.build(mod.Edited, OBSERVERS)
        assert second.source == first.source and second.tag != first.tag
    finally:
        sys.modules.pop("edited_dispatch_plugin", None)


def test_a_law_not_importable_by_name_is_bound_and_said_so():
    from dataclasses import dataclass
    from typing import ClassVar

    import ehss.plugins as pl

    @pl.law
    def local_law(c):
        return 0.0

    @dataclass(frozen=True)
    class Local(pl.Controller):
        type_name: ClassVar[str] = "LocalDispatchTest"
        law: ClassVar = local_law

    d = dispatch.build(Local, OBSERVERS)
    assert "# local_law: test_dispatch." in d.source and "return local_law(c)" in d.source
    assert d.functions["control_law"].py_func.__globals__["local_law"] is local_law


def test_the_explain_command(capsys):
    assert main(["explain", str(ROOT / "examples" / "custom_controller.toml")]) == 0
    out = capsys.readouterr().out
    assert out.startswith("# --- custom_controller\n# scenario: controller SlidingMode")
    assert "return sliding_mode(c)" in out
    assert main(["explain", str(ROOT / "examples" / "paper_comparison.toml")]) == 0
    out = capsys.readouterr().out
    assert out.count("# scenario: controller") > 1 and "return bc_law(c)" in out


def test_radau_does_not_import_the_family():
    """family -> radau only (the family compiles radau's loop for a plug-in); the reference
    right-hand side that needed both lives in the family (closed_loop_function)."""
    import ast

    from ehss.simulation import radau

    tree = ast.parse(Path(radau.__file__).read_text())
    imported = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    imported |= {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    assert "ehss.simulation.family" not in imported
    assert callable(family.closed_loop_function)
