"""The examples in the public API's docstrings run and print what they show (the names the
API reference documents, docs/reference/generate.py: every public module's docstring and the
docstrings of the objects it exports, methods included)."""

from __future__ import annotations

import doctest
import importlib
import inspect
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "docs" / "reference"))
import generate  # noqa: E402


def _tests() -> list[doctest.DocTest]:
    finder = doctest.DocTestFinder(exclude_empty=True)
    seen: set[str] = set()
    out = []
    for modname in generate.API_MODULES:
        mod = importlib.import_module(modname)
        targets = [(modname, mod)]
        for name in generate.public_names(modname):
            obj = generate._value(modname, name)
            if inspect.isclass(obj) or inspect.isroutine(obj):
                targets.append((f"{modname}.{name}", obj))
        for name, obj in targets:
            # module=False: also the objects a package re-exports from its submodules
            home = obj if inspect.ismodule(obj) else sys.modules[obj.__module__]
            for t in finder.find(obj, name, module=False, globs=dict(vars(home))):
                key = f"{t.filename}:{t.lineno}"
                if t.examples and t.name not in seen and key not in seen:
                    seen.update({t.name, key})
                    out.append(t)
    return out


TESTS = _tests()


def test_there_are_docstring_examples():
    assert len(TESTS) >= 3, [t.name for t in TESTS]


@pytest.mark.parametrize("test", TESTS, ids=[t.name for t in TESTS])
def test_docstring_example(test):
    pytest.importorskip("control") if "interop.control" in test.name else None
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    out: list[str] = []
    runner.run(test, out=out.append)
    assert runner.failures == 0, "".join(out)
