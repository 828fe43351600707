"""The call from the loop to a scenario's laws, generated as Python source from the registries
(:func:`ehss.controllers.registered`, :func:`ehss.observers.registered`) and compiled from it.

The kernel (:mod:`ehss.simulation.kernel`) calls five functions: ``control_law(kind, c)``
(``c`` the controller's record, :class:`ehss.controllers.base.Context`),
``controller_project(kind, X, P, I)``, ``observer_injections(kind, o)``,
``observer_derivative(kind, o, Q_L, dX)`` and ``observer_discrete_step(kind, o, Q_L, T)``
(``o`` the observer's record, :class:`ehss.observers.base.ObserverContext`). :func:`generate`
writes them as plain Python, one ``if kind == <code>:`` branch per registered law calling it
by its real name, with the imports that bring those names in; :func:`build` executes that
source into a namespace of its own and compiles each function with
:data:`ehss.core.jit.inline_law` (numba inlines it, and the laws it calls, into the loop).
``ehss.simulation.explain(scenario)`` and ``ehss explain CONFIG`` print the source a scenario
runs.

Two kinds of dispatch: the shared built-in loop's (every built-in law, chosen by its code, the
registration order; 0 is none), and a specialised one's (:mod:`ehss.simulation.family`: by
default a scenario's own controller and observer, built-in or plug-in), where each law is the
only one of its role and is called whatever the code, so no other law is compiled.

Caching: numba keys its disk cache on a function's file, qualified name and argument types, not
on its globals. The generated functions are therefore compiled under this file's name with the
qualified name ``<name>__<tag>``, ``tag`` a hash of the generated source and of the files that
define the laws it calls (:func:`source_tag`): an edited plug-in gets a fresh entry, an
unchanged one reuses its compiled code.
"""

from __future__ import annotations

import hashlib
import inspect
import sys
from dataclasses import dataclass
from functools import cache

from ehss.controllers.base import TERMS
from ehss.core import layout as L
from ehss.core.jit import inline_law

TA = TERMS.at

#: The five functions of a dispatch, in the order :func:`generate` writes them.
FUNCTIONS = ("control_law", "controller_project", "observer_injections", "observer_derivative",
             "observer_discrete_step")


@inline_law
def no_controller(c):
    """No controller: Q_L = 0, terms zero but z_1."""
    for i in range(L.NA):
        c.aux[i] = 0.0
    c.aux[TA.z1] = c.x.x1 - c.ref[L.SV_YD]
    return 0.0


@inline_law
def no_injections(o):
    """No observer: injections zero."""
    for i in range(L.NO):
        o.inj[i] = 0.0


def source_tag(*objs) -> str:
    """A short hash of what a compiled copy is specialised on: each law's module, name and
    source file, so that an edited plug-in gets a fresh cache entry."""
    h = hashlib.sha256()
    for o in objs:
        if o is None:
            h.update(b"-")
            continue
        fn = getattr(o, "py_func", o)
        h.update(f"{fn.__module__}.{fn.__qualname__}".encode())
        try:
            with open(inspect.getsourcefile(fn), "rb") as fh:
                h.update(fh.read())
        except (TypeError, OSError):  # pragma: no cover - no source file
            h.update(b"?")
    return h.hexdigest()[:12]


# ----------------------------------------------------------------------------- generation
_SIGNATURES = {
    "control_law": "kind, c",
    "controller_project": "kind, X, P, I",
    "observer_injections": "kind, o",
    "observer_derivative": "kind, o, Q_L, dX",
    "observer_discrete_step": "kind, o, Q_L, T",
}
_DOCS = {
    "control_law": "Q_L [m^3/s] of the controller with code ``kind`` (loop record ``c``).",
    "controller_project": "The controller's post-step projection (the RABC's bounds).",
    "observer_injections": "Output injections of the observer with code ``kind``.",
    "observer_derivative": "Derivative of the observer's states.",
    "observer_discrete_step": "The observer's own sampled-mode step; False: forward Euler.",
}


class _Names:
    """The names the generated source calls: an import line for each law reachable by its
    module and name, else a binding in the namespace (a law defined inside a function)."""

    def __init__(self):
        self.alias: dict[int, str] = {}
        self.bound: dict[str, object] = {}
        self.imports: dict[str, list[str]] = {}
        self.comments: list[str] = []

    def __call__(self, fn) -> str:
        if id(fn) in self.alias:
            return self.alias[id(fn)]
        py = getattr(fn, "py_func", fn)
        mod, name = py.__module__, py.__name__
        alias = name
        n = 2
        while alias in self.bound:
            alias = f"{name}_{n}"
            n += 1
        self.bound[alias] = fn
        self.alias[id(fn)] = alias
        if getattr(sys.modules.get(mod), name, None) is fn:
            self.imports.setdefault(mod, []).append(name if alias == name
                                                    else f"{name} as {alias}")
        else:
            self.comments.append(f"# {alias}: {mod}.{py.__qualname__} (not importable by name: "
                                 "bound in the namespace)")
        return alias


def _label(cls) -> str:
    return f"{cls.type_name} ({cls.__module__}.{cls.__qualname__})"


def _by_code(classes) -> list[tuple[int, type]]:
    return [(k, c) for k, c in enumerate(classes) if k > 0 and c is not None]


def _controller_part(controllers, name) -> dict[str, list[str]]:
    """Bodies of control_law and controller_project (lists of lines)."""
    if isinstance(controllers, type):  # a family of one: its law whatever the code
        cls = controllers
        law = [f"return {name(cls.law)}(c)  # {cls.type_name}: this family's only controller"]
        proj = ([f"{name(cls.project)}(X, P, I)  # {cls.type_name}"] if cls.project is not None
                else ["return  # (no projection)"])
        return {"control_law": law, "controller_project": proj}
    law, proj = [], []
    for k, cls in _by_code(controllers):
        law += [f"if kind == {k}:  # {cls.type_name}", f"    return {name(cls.law)}(c)"]
        if cls.project is not None:
            proj += [f"{'if' if not proj else 'elif'} kind == {k}:  # {cls.type_name}",
                     f"    {name(cls.project)}(X, P, I)"]
    law.append(f"return {name(no_controller)}(c)  # kind 0: no controller")
    return {"control_law": law, "controller_project": proj or ["return  # (no projection)"]}


def _observer_part(observers, name) -> dict[str, list[str]]:
    """Bodies of the three observer functions."""
    from ehss.observers.base import observer_deriv

    def design():  # the design model (5), imported only where a branch calls it
        return name(observer_deriv)

    inj_args = "o"
    der_args = "o, Q_L, dX"
    step_args = "o, Q_L, T"
    if isinstance(observers, type):  # a family of one: its laws whatever the code
        cls = observers
        inj = [f"{name(cls.injections)}({inj_args})  # {cls.type_name}: this family's only "
               "observer"]
        der = ([f"{name(cls.deriv)}({der_args})  # {cls.type_name}'s own"]
               if cls.deriv is not None
               else [f"{design()}({der_args})  # {cls.type_name}: the design model (5)"])
        step = ([f"{name(cls.discrete_step)}({step_args})  # {cls.type_name}", "return True"]
                if cls.discrete_step is not None else ["return False  # (forward Euler)"])
        return {"observer_injections": inj, "observer_derivative": der,
                "observer_discrete_step": step}
    inj, der, step, plain = [], [], [], []
    for k, cls in _by_code(observers):
        inj += [f"{'if' if not inj else 'elif'} kind == {k}:  # {cls.type_name}",
                f"    {name(cls.injections)}({inj_args})"]
        if cls.deriv is not None:
            der += [f"{'if' if not der else 'elif'} kind == {k}:  # {cls.type_name}",
                    f"    {name(cls.deriv)}({der_args})"]
        else:
            plain.append(f"{cls.type_name} ({k})")
        if cls.discrete_step is not None:
            step += [f"if kind == {k}:  # {cls.type_name}",
                     f"    {name(cls.discrete_step)}({step_args})", "    return True"]
    inj += (["else:", f"    {name(no_injections)}({inj_args})  # kind 0: no observer"] if inj
            else [f"{name(no_injections)}({inj_args})  # no observer"])
    if not _by_code(observers):  # a loop without an observer: nothing to integrate
        der = ["return  # (no observer)"]
    elif der:
        design_line = f"{design()}({der_args})"
        der += ["else:  # " + ", ".join(plain) + ": the design model (5)", "    " + design_line]
    else:
        der = [f"{design()}({der_args})" + "  # " + ", ".join(plain or ["every observer"])
               + ": the design model (5)"]
    step.append("return False  # (forward Euler)")
    return {"observer_injections": inj, "observer_derivative": der,
            "observer_discrete_step": step}


def generate(controllers, observers) -> str:
    """The dispatch's Python source: ``controllers`` (``observers``) is either the classes by
    code (index 0 unused: the built-ins; ``(None,)``: none) or one class (a loop specialised
    to that law: a scenario's own, :func:`ehss.simulation.family.loop_key`, or a plug-in's)."""
    name = _Names()
    bodies = _controller_part(controllers, name) | _observer_part(observers, name)

    def what(x, role):
        if isinstance(x, type):
            return f"the {role} {_label(x)} alone"
        if not _by_code(x):
            return f"no {role}"
        return f"the {role}s " + ", ".join(f"{c.type_name} ({k})" for k, c in _by_code(x))

    out = [
        "# The dispatch of ehss's compiled loop, generated by ehss.simulation.dispatch from the",
        f"# registries: {what(controllers, 'controller')};",
        f"# {what(observers, 'observer')} (code in parentheses; 0: none).",
        "# Each function is compiled with ehss.core.jit.inline_law: numba inlines it, and the laws",
        "# it calls, into the loop (ehss.simulation.kernel._closed_loop_rhs, control_sample).",
        "",
    ]
    for mod in sorted(name.imports):
        out.append(f"from {mod} import {', '.join(name.imports[mod])}")
    out += name.comments
    for fn in FUNCTIONS:
        out += ["", "", f"def {fn}({_SIGNATURES[fn]}):", f'    """{_DOCS[fn]}"""']
        out += ["    " + line for line in bodies[fn]]
    return "\n".join(out) + "\n"


# ----------------------------------------------------------------------------- compilation
@dataclass(frozen=True)
class Dispatch:
    """A compiled dispatch: its ``source`` (what :func:`generate` wrote), its ``tag`` and the
    compiled ``functions`` by name (:data:`FUNCTIONS`)."""

    source: str
    tag: str
    functions: dict

    def __getattr__(self, name):
        try:
            return self.functions[name]
        except KeyError:
            raise AttributeError(name) from None


def _laws(part, attrs) -> list:
    classes = [part] if isinstance(part, type) else [c for _, c in _by_code(part)]
    return [getattr(c, a) for c in classes for a in attrs]


@cache
def build(controllers, observers) -> Dispatch:
    """Generate (:func:`generate`), execute and compile the dispatch of ``controllers`` and
    ``observers`` (each a tuple of classes by code, or one class)."""
    source = generate(controllers, observers)
    laws = (_laws(controllers, ("law", "project"))
            + _laws(observers, ("injections", "deriv", "discrete_step")))
    tag = hashlib.sha256((source + source_tag(*laws)).encode()).hexdigest()[:12]
    name = _Names()  # the bindings of laws not importable by name (as generate made them)
    _controller_part(controllers, name)
    _observer_part(observers, name)
    namespace = {"__name__": __name__, **name.bound}
    # compiled under this file's name: numba's disk cache needs a real file (its index is
    # stamped with the file's mtime and size); the tag in the qualified name keys the entry
    exec(compile(source, __file__, "exec"), namespace)  # noqa: S102 - ehss's generated source
    fns = {}
    for fn_name in FUNCTIONS:
        fn = namespace[fn_name]
        fn.__qualname__ = f"{fn_name}__{tag}"
        fns[fn_name] = inline_law(fn)
    return Dispatch(source, tag, fns)


__all__ = ["FUNCTIONS", "Dispatch", "build", "generate", "no_controller", "no_injections",
           "source_tag"]
