"""The compiled loop for a scenario's laws: the built-in family (every registered built-in law,
dispatched by code) or a plug-in family (a user's controller and/or observer compiled into a
copy of the same loop).

A copy is :func:`ehss._jit.rebind_all` of the kernel's functions with the dispatch replaced by
the plug-in's law, named by a hash of the plug-in's source (:func:`source_tag`), so it is cached
on disk like the built-in loop and an edited plug-in compiles afresh. Nothing of the loop is
written twice: the copy has the kernel's code.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

from ehss._jit import rebind_all
from ehss.controllers import BUILTIN as BUILTIN_CONTROLLERS
from ehss.observers import BUILTIN as BUILTIN_OBSERVERS
from ehss.simulation import kernel as _k
from ehss.simulation import radau as _r
from ehss.simulation.dispatch import single_controller, single_observer, source_tag

#: The kernel functions a family provides (those that reach a law).
KERNEL_FUNCTIONS = (
    "closed_loop_rhs", "closed_loop_rhs_call", "control_sample", "init_command_filters",
    "simulate_continuous", "simulate_sampled",
)


@dataclass(frozen=True)
class Family:
    """One compiled loop: ``tag`` names it ('builtin' or a hash), ``fns`` maps the names of
    :data:`KERNEL_FUNCTIONS` to compiled functions, ``overrides`` the dispatch it was built
    with (for the lane kernel and the batch runner, which rebind their own functions)."""

    tag: str
    fns: dict
    overrides: dict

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
                 | {n: getattr(_r, n) for n in RADAU_FUNCTIONS}, {})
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
    overrides = {}
    parts = []
    if ctrl is not None:
        law, proj = single_controller(ctrl)
        overrides |= {"control_law": law, "controller_project": proj}
        parts += [ctrl.law, ctrl.project]
    if obs is not None:
        inj, der, step = single_observer(obs)
        overrides |= {"observer_injections": inj, "observer_derivative": der,
                      "observer_discrete_step": step}
        parts += [obs.injections, obs.deriv, obs.discrete_step]
    tag = source_tag(*parts)
    names = [n for n, v in vars(_k).items() if hasattr(v, "py_func")]
    fns = rebind_all(vars(_k), names, overrides, tag)
    # the stiff integrator calls the loop through the kernel's callable closed loop
    rover = {n: fns[n] for n in ("closed_loop_rhs_call", "controller_project") if n in fns}
    rfns = rebind_all(vars(_r), _own_laws(_r), rover, tag)
    fam = Family(tag, {n: fns.get(n, getattr(_k, n)) for n in KERNEL_FUNCTIONS}
                 | {n: rfns.get(n, getattr(_r, n)) for n in RADAU_FUNCTIONS}, fns)
    _BY_TAG[tag] = fam
    return fam


def kernels_for(scenario) -> Family:
    return family(family_key(scenario))
