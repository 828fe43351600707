"""The compiled loop for a scenario's laws: by default the loop of the scenario's own controller
and observer alone (compile what the scenario uses), or the shared built-in loop (every
registered built-in law, dispatched by code), or a plug-in family (a user's controller and/or
observer compiled into a copy of the same loop).

Which loop a scenario runs (:func:`loop_key`):

``scenario`` (the default)
    one loop per (controller class, observer class) pair: its dispatch calls that controller's
    and that observer's laws whatever the code, so nothing else is typed or optimised; and where
    the plant is the load-pressure model (5) alone (:func:`plain_plant`), without the terms of
    :mod:`ehss.plant.realistic` (:data:`ehss.plant.dynamics.REALISTIC`). A cold first
    ``ehss.simulate`` compiles only what it runs (for the paper's ESMO-OCNCS 9 compiled
    functions instead of 20, about 0.6x the CPU time of a cold first run on the shared loop,
    ``benchmarks/README.md``); each further pair a
    process runs compiles a loop of its own, and several pairs in one call
    (``simulate_batch``, ``ehss compare``) share the built-in loop (:func:`loops_for`).
``shared``
    one loop for every built-in law (:data:`BUILTIN`), so a process that runs many built-in
    pairs (``ehss reproduce``, the paper's sensitivity study, the test suite) compiles each
    mode once. Chosen by ``EHSS_LOOPS=shared`` or, for a block of code, by
    :func:`shared_loops`; a plug-in law still gets a family of its own.

A specialised family's dispatch is generated for its laws (:func:`ehss.simulation.dispatch.build`),
and the kernel's functions that reach the dispatch are compiled again with it
(:func:`ehss.core.jit.rebind_all`), named by the dispatch's tag (a hash of its source and of the
laws' files), so the copy is cached on disk like the built-in loop and an edited plug-in compiles
afresh. Nothing of the loop is written twice: the copy has the kernel's code, and the results
are the shared loop's bit for bit (``tests/test_family.py``). :func:`explain` prints the dispatch
a scenario runs.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import threading
from dataclasses import dataclass
from functools import cache

import numpy as np

from ehss.controllers import BUILTIN as BUILTIN_CONTROLLERS
from ehss.core import layout as L
from ehss.core.jit import rebind_all
from ehss.observers import BUILTIN as BUILTIN_OBSERVERS
from ehss.simulation import kernel as _k
from ehss.simulation import radau as _r
from ehss.simulation.dispatch import FUNCTIONS, Dispatch, build

#: The kernel functions a family provides (those that reach a law).
KERNEL_FUNCTIONS = (
    "closed_loop_rhs", "closed_loop_rhs_call", "control_sample", "init_command_filters",
    "simulate_continuous", "simulate_sampled",
)


@dataclass(frozen=True)
class Family:
    """One compiled loop: ``tag`` names it ('builtin' or a hash), ``fns`` maps the names of
    :data:`KERNEL_FUNCTIONS` to compiled functions, ``overrides`` the dispatch it was built
    with (for the lane kernel and the batch runner, which rebind their own functions) and
    ``dispatch`` the generated dispatch itself (its ``source``)."""

    tag: str
    fns: dict
    overrides: dict
    dispatch: Dispatch
    plugin: bool = False  #: whether a law of the family is a plug-in's (not a built-in)
    plain_plant: bool = False  #: whether it holds the load-pressure model (5) alone

    def __getattr__(self, name):
        try:
            return self.fns[name]
        except KeyError:
            raise AttributeError(name) from None

    def simulate_into(self, t0, X, S, P, I, log, stats, W):
        """:func:`ehss.simulation.kernel.simulate_into` with this family's laws."""
        _k.simulate_into(t0, X, S, P, I, log, stats, W, self)


#: The stiff integrator's functions a family provides (:mod:`ehss.simulation.radau`).
RADAU_FUNCTIONS = ("radau_run", "radau_sampled_run", "loop_rhs")


def _own_laws(module) -> list[str]:
    return [n for n, v in vars(module).items()
            if hasattr(v, "py_func") and v.py_func.__module__ == module.__name__]


BUILTIN = Family("builtin", {n: getattr(_k, n) for n in KERNEL_FUNCTIONS}
                 | {n: getattr(_r, n) for n in RADAU_FUNCTIONS}, {}, _k.DISPATCH)
_BY_TAG: dict[str, Family] = {"builtin": BUILTIN}


def by_tag(tag: str) -> Family:
    """The family compiled under ``tag`` in this process."""
    return _BY_TAG[tag]


def is_builtin_controller(cls) -> bool:
    return cls is None or cls in BUILTIN_CONTROLLERS


def is_builtin_observer(cls) -> bool:
    return cls is None or cls in BUILTIN_OBSERVERS


def family_key(scenario) -> tuple:
    """(controller class or None, observer class or None): None where a built-in runs."""
    c = type(scenario.controller)
    o = type(scenario.observer) if scenario.observer is not None else None
    return (None if is_builtin_controller(c) else c, None if is_builtin_observer(o) else o)


#: The observer part of a loop without an observer (no law to dispatch to).
NO_OBSERVER = (None,)

#: ``EHSS_LOOPS``: 'scenario' (the default) or 'shared' (module docstring).
LOOPS = ("scenario", "shared")

_shared = 0  # blocks inside shared_loops(), all threads together
_shared_lock = threading.Lock()


def loops() -> str:
    """Which loop built-in laws run in now: 'shared' inside :func:`shared_loops` or with
    ``EHSS_LOOPS=shared``, else 'scenario' (module docstring)."""
    if _shared > 0:
        return "shared"
    value = os.environ.get("EHSS_LOOPS", "scenario").strip().lower()
    return "shared" if value == "shared" else "scenario"


@contextlib.contextmanager
def shared_loops():
    """Within this block (in every thread), built-in laws run in the shared built-in loop
    (:data:`BUILTIN`) instead of a loop per (controller, observer) pair: for code that runs
    several built-in pairs, which then compile each mode once."""
    global _shared
    with _shared_lock:
        _shared += 1
    try:
        yield
    finally:
        with _shared_lock:
            _shared -= 1


def loops_for(scenarios):
    """A context in which ``scenarios`` run: :func:`shared_loops` when they run more than one
    built-in (controller, observer) pair (one shared loop then compiles once for them all,
    where a loop per pair would compile as many times), else nothing changes."""
    pairs = {(type(s.controller), type(s.observer) if s.observer is not None else None)
             for s in scenarios if hasattr(s, "controller") and family_key(s) == (None, None)}
    return shared_loops() if len(pairs) > 1 else contextlib.nullcontext()


def plain_plant(scenario) -> bool:
    """Whether ``scenario``'s plant is the load-pressure model (5) alone: none of the terms of
    :mod:`ehss.plant.realistic` (two-chamber model, spool, friction, end stops)."""
    pl = scenario.plant
    return (getattr(pl, "model", None) == "load_pressure" and pl.friction is None
            and pl.spool is None and pl.resolved_end_stops is None)


def loop_key(scenario) -> tuple:
    """The key of the loop ``scenario`` runs (:func:`family`): (controller part, observer
    part, plain plant), the parts each a class (its laws alone), or None (the built-ins,
    dispatched by code), or :data:`NO_OBSERVER`; the third whether the loop holds the
    load-pressure model (5) alone (:func:`plain_plant`). In the 'shared' mode
    (:func:`loops`), :func:`family_key`."""
    if loops() == "shared":
        return family_key(scenario)
    c = type(scenario.controller)
    o = type(scenario.observer) if scenario.observer is not None else NO_OBSERVER
    return (c, o, plain_plant(scenario))


@cache
def family(key: tuple) -> Family:
    """The compiled loop of ``key`` (:func:`loop_key`, :func:`family_key`)."""
    ctrl, obs, *rest = key
    plain = bool(rest and rest[0])
    if ctrl is None and obs is None and not plain:
        return BUILTIN
    d = build(ctrl if ctrl is not None else BUILTIN_CONTROLLERS,
              obs if obs is not None else BUILTIN_OBSERVERS)
    overrides = {n: d.functions[n] for n in FUNCTIONS}
    for part in key:  # a stand-in's globals of the loop (ehss.simulation.law_pointer)
        overrides.update(getattr(part, "loop_globals", {}))
    tag = d.tag
    if plain:  # the plant's realistic terms pruned (ehss.plant.dynamics.REALISTIC)
        overrides["REALISTIC"] = 0
        tag = hashlib.sha256(f"{tag}:load-pressure".encode()).hexdigest()[:12]
    names = [n for n, v in vars(_k).items() if hasattr(v, "py_func")]
    fns = rebind_all(vars(_k), names, overrides, tag)
    # the stiff integrator calls the loop through the kernel's callable closed loop
    rover = {n: fns[n] for n in ("closed_loop_rhs_call", "controller_project", "control_sample")
             if n in fns}
    rfns = rebind_all(vars(_r), _own_laws(_r), rover, tag)
    plugin = not (all(map(is_builtin_controller, _classes(ctrl)))
                  and all(map(is_builtin_observer, _classes(obs))))
    fam = Family(tag, {n: fns.get(n, getattr(_k, n)) for n in KERNEL_FUNCTIONS}
                 | {n: rfns.get(n, getattr(_r, n)) for n in RADAU_FUNCTIONS}, fns, d, plugin,
                 plain)
    _BY_TAG[tag] = fam
    return fam


def _classes(part) -> tuple:
    if part is None:
        return ()
    return (part,) if isinstance(part, type) else tuple(part)


def kernels_for(scenario) -> Family:
    """The compiled loop ``scenario`` runs (:func:`loop_key`)."""
    return family(loop_key(scenario))


def explain(scenario) -> str:
    """The generated dispatch a scenario runs (Python source, :mod:`ehss.simulation.dispatch`),
    headed by which of its functions the scenario's controller and observer take."""
    fam = kernels_for(scenario)
    c = scenario.controller
    o = scenario.observer
    head = [f"# scenario: controller {type(c).type_name} (code {type(c).kind}), observer "
            + (f"{type(o).type_name} (code {type(o).kind})" if o is not None else "none (code 0)")
            + f"; compiled family {fam.tag!r}"
            + ("; plant: the load-pressure model (5) alone" if fam.plain_plant else ""), ""]
    return "\n".join(head) + fam.dispatch.source


def closed_loop_function(scenario):
    """(f, x0, n): the scenario's compiled closed loop as a Python function f(t, x) of its n
    integrated states (``loop_rhs`` of its compiled family, the function
    :func:`ehss.simulation.radau.radau_run` integrates), for a reference solver such as
    ``scipy.integrate.solve_ivp``; x0 the initial state (command filters started as the loop
    starts them)."""
    from ehss.controllers.base import DERIV

    fam = kernels_for(scenario)
    P, I, S, X = scenario.pack()
    W = _k.workspace()
    if I[_k.CI.derivative] == DERIV.filter:
        fam.fns["init_command_filters"](scenario.sim.t0, X, S, P, I, W)
    W[:_k.WS.ctl] = 0.0
    n = int(I[L.I_NXA])
    rhs = fam.fns["loop_rhs"]
    lp = _r.RadauLoop(S, P, I, W)
    full = X.copy()
    dX = np.zeros(L.NX)

    def f(t, x):
        full[:n] = x
        rhs(t, full, lp, dX)
        return dX[:n].copy()

    return f, X[:n].copy(), n
