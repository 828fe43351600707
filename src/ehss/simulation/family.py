"""The compiled loop for a scenario's laws: the built-in family (every registered built-in law,
dispatched by code) or a plug-in family (a user's controller and/or observer compiled into a
copy of the same loop).

A plug-in family's dispatch is generated for its laws (:func:`ehss.simulation.dispatch.build`:
the plug-in's law called whatever the code, the built-ins for the other role), and the kernel's
functions that reach the dispatch are compiled again with it (:func:`ehss.core.jit.rebind_all`),
named by the dispatch's tag (a hash of its source and of the laws' files), so the copy is cached
on disk like the built-in loop and an edited plug-in compiles afresh. Nothing of the loop is
written twice: the copy has the kernel's code. :func:`explain` prints the dispatch a scenario
runs.
"""

from __future__ import annotations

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

    def __getattr__(self, name):
        try:
            return self.fns[name]
        except KeyError:
            raise AttributeError(name) from None

    def simulate_into(self, t0, X, S, P, I, log, stats, W):
        """:func:`ehss.simulation.kernel.simulate_into` with this family's laws."""
        _k.simulate_into(t0, X, S, P, I, log, stats, W, self)


#: The stiff integrator's functions a family provides (:mod:`ehss.simulation.radau`).
RADAU_FUNCTIONS = ("radau_run", "loop_rhs")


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


@cache
def family(key: tuple) -> Family:
    """The compiled loop of :func:`family_key` ``key``."""
    ctrl, obs = key
    if ctrl is None and obs is None:
        return BUILTIN
    d = build(ctrl if ctrl is not None else BUILTIN_CONTROLLERS,
              obs if obs is not None else BUILTIN_OBSERVERS)
    overrides = {n: d.functions[n] for n in FUNCTIONS}
    for part in key:  # a stand-in's globals of the loop (ehss.simulation.law_pointer)
        overrides.update(getattr(part, "loop_globals", {}))
    tag = d.tag
    names = [n for n, v in vars(_k).items() if hasattr(v, "py_func")]
    fns = rebind_all(vars(_k), names, overrides, tag)
    # the stiff integrator calls the loop through the kernel's callable closed loop
    rover = {n: fns[n] for n in ("closed_loop_rhs_call", "controller_project") if n in fns}
    rfns = rebind_all(vars(_r), _own_laws(_r), rover, tag)
    fam = Family(tag, {n: fns.get(n, getattr(_k, n)) for n in KERNEL_FUNCTIONS}
                 | {n: rfns.get(n, getattr(_r, n)) for n in RADAU_FUNCTIONS}, fns, d)
    _BY_TAG[tag] = fam
    return fam


def kernels_for(scenario) -> Family:
    return family(family_key(scenario))


def explain(scenario) -> str:
    """The generated dispatch a scenario runs (Python source, :mod:`ehss.simulation.dispatch`),
    headed by which of its functions the scenario's controller and observer take."""
    fam = kernels_for(scenario)
    c = scenario.controller
    o = scenario.observer
    head = [f"# scenario: controller {type(c).type_name} (code {type(c).kind}), observer "
            + (f"{type(o).type_name} (code {type(o).kind})" if o is not None else "none (code 0)")
            + f"; compiled family {fam.tag!r}", ""]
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
