"""The Python engine: the compiled loop run as plain Python, to debug a law.

``simulate(scenario, engine="python")`` (or ``EHSS_DEBUG_LAWS=1`` in the environment, which
makes it the default) runs the very loop the compiled engine runs, the same generated dispatch
(:mod:`ehss.simulation.dispatch`) and the same laws, but as the Python functions they are
written as (numba's ``py_func``): nothing is compiled, so ``breakpoint()``, ``print`` and a
debugger's breakpoints work inside a law, a plug-in's or a built-in one, and an exception
inside a law comes with its Python traceback. It is slow (about 0.4 ms per RK4 step of the
ESMO-OCNCS loop on an AMD EPYC core, hundreds of times the compiled loop: keep such runs to a
few ms of simulated time, or enlarge dt) and gives the compiled engine's result
(``tests/test_pyengine.py`` asks 1e-12 on every built-in law and the example plug-in; they
agree bit for bit, as the same IEEE operations run in the same order).

How: :func:`as_python` copies a compiled function's Python function with every compiled
function it reaches (through its globals or its closure) replaced by its own Python copy,
recursively; ``as_tuple`` (an intrinsic that hands the parameters to the laws as a tuple)
becomes its documented fallback, the array itself. The modules' functions are not changed:
the copies have globals of their own.
"""

from __future__ import annotations

import types

__all__ = ["as_python", "python_family_functions"]


def _compiled(obj) -> bool:
    return hasattr(obj, "py_func") and hasattr(obj, "targetoptions")


def _names(code) -> set[str]:
    """The global names ``code`` and the code objects nested in it refer to."""
    out = set(code.co_names)
    for const in code.co_consts:
        if isinstance(const, types.CodeType):
            out |= _names(const)
    return out


class _Module:
    """An ehss module seen from a Python copy: its compiled functions as their Python copies
    (``rk4.step(...)``), everything else as it is."""

    def __init__(self, module, memo: dict):
        self.__module = module
        self.__memo = memo

    def __getattr__(self, name):
        value = _substitute(getattr(self.__module, name), self.__memo)
        setattr(self, name, value)  # looked up once
        return value


def _substitute(value, memo: dict):
    from ehss.core.jit import _as_array, as_tuple

    if value is as_tuple:
        return _as_array.py_func
    if _compiled(value):
        return as_python(value, memo)
    if (isinstance(value, types.ModuleType) and value.__name__.startswith("ehss.")
            and getattr(value, "__file__", None)):  # a source module (not a slots table)
        key = ("module", value.__name__)
        if key not in memo:
            memo[key] = _Module(value, memo)
        return memo[key]
    return value


def as_python(fn, memo: dict | None = None):
    """The plain-Python copy of compiled function ``fn`` (a numba dispatcher): its
    ``py_func`` with each compiled function it calls, directly or not, replaced by that
    function's Python copy. ``memo`` (id of a dispatcher -> its copy) shares the copies."""
    memo = {} if memo is None else memo
    if id(fn) in memo:
        return memo[id(fn)]
    py = fn.py_func
    g = dict(py.__globals__)
    closure = py.__closure__
    if closure is not None:
        closure = tuple(types.CellType(_substitute(c.cell_contents, memo))
                        if _compiled(c.cell_contents) else c for c in closure)
    copy = types.FunctionType(py.__code__, g, py.__name__, py.__defaults__, closure)
    copy.__qualname__ = py.__qualname__
    copy.__module__ = py.__module__
    copy.__doc__ = py.__doc__
    copy.__kwdefaults__ = py.__kwdefaults__
    memo[id(fn)] = copy  # before the globals: a function reached twice is copied once
    for name in _names(py.__code__):
        if name in g:
            g[name] = _substitute(g[name], memo)
    return copy


def python_family_functions(family) -> dict:
    """The Python copies of a compiled family's loop functions
    (:data:`ehss.simulation.family.KERNEL_FUNCTIONS`), sharing their copies of the laws."""
    from ehss.simulation.family import KERNEL_FUNCTIONS

    memo: dict = {}
    return {n: as_python(family.fns[n], memo) for n in KERNEL_FUNCTIONS}
