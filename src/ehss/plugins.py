"""Your own controller or observer, compiled into the same loop as the built-in laws.

A plug-in is one file of your code, no edit to ehss. It declares its slots by name (a
parameter's slot with its default and check), writes its law as a compiled function with the
documented signature, and registers a frozen dataclass whose parameter fields are made from
those slots (``GAINS.field("k")``: the default and the check are written once)::

    from dataclasses import dataclass
    from typing import ClassVar

    import ehss.plugins as pl

    GAINS = pl.controller_params("MyLaw", [pl.Slot("k", "m^2/s", "gain", default=0.02,
                                                   check="positive")])
    G = GAINS.at

    @pl.law
    def my_law(c):
        return c.P[G.k] * (c.ref[pl.REF.yd] - c.x.x1)

    @pl.register_controller
    @dataclass(frozen=True)
    class MyLaw(pl.Controller):
        k: float = GAINS.field("k")
        type_name: ClassVar[str] = "MyLaw"
        params: ClassVar = GAINS
        law: ClassVar = my_law

Then ``simulate(Scenario(controller=MyLaw()))``, ``simulate_batch`` (lane groups and
one per thread), :class:`ehss.realtime.SampledController` and a TOML file
(``[controller] law = "my_module:MyLaw"``) run it through a copy of the kernel's loop compiled
with your law inlined (:mod:`ehss.simulation.family`), cached on disk like the built-ins;
``ehss.simulation.explain(scenario)`` (``ehss explain CONFIG``) prints the dispatch that calls
it. While you edit the law, the development mode (``simulate(..., link="pointer")``,
``with ehss.dev_laws():``, ``EHSS_DEV_LAWS=1``, ``ehss simulate --dev``) calls it through its
compiled address from a loop compiled once, so an edit recompiles the law alone (a fraction of
a second) at a cost per step; the results are the same bits
(:mod:`ehss.simulation.law_pointer`).

The contract (what the built-in laws get):

controller ``law(c) -> Q_L [m^3/s]``, ``c`` a :class:`Context` (a numba named tuple)
    ``c.x``: the signals the ``feed`` option selects, ``c.x.x1`` [m], ``c.x.x2`` [m/s],
    ``c.x.x3`` [Pa] (``x1, x2, x3 = c.x`` unpacks them); ``c.est``: the observer's
    Delta_hat_1 ``c.est.d1`` [m/s^2], Delta_hat_2 ``c.est.d2`` [Pa/s] and Delta_hat_1-dot
    ``c.est.rate1`` [m/s^3] (zero unless ``use_estimates``); ``c.ref[REF.yd]`` ...
    ``c.ref[REF.dddyd]``: the reference and its derivatives; ``c.X``/``c.dX``: the joint
    state and its derivative (write the derivative of each of your states, ``c.dX[S.name]``);
    ``c.P``/``c.I``: parameters and switches (``c.P[G.name]``, ``c.P[DESIGN.m_th1]`` ... the
    nominal theta of (5); :func:`design_model` evaluates (5) with them); ``c.mem``, ``c.h``,
    ``c.valid``: the last control instant (for numeric derivatives); ``c.aux``: terms (write
    ``c.aux[TERMS.z1]`` ... where they mean something, and your own ``c.aux[T.name]``).
optional ``project(X, P, I)``
    run after every integration step (e.g. to clamp adaptive estimates).
observer ``injections(o)``, ``o`` an :class:`ObserverContext`
    writes v1, v2, v3, r1, r2 (``o.inj[INJ.inj1]`` ...) from the readings ``o.y.y1`` [m],
    ``o.y.y2`` [m/s], ``o.y.y3`` [Pa] and the estimates ``o.X[EST.x_hat1]`` ... (parameters
    ``o.P``, switches ``o.I``); the estimates integrate the design model plus these unless the
    observer brings ``deriv(o, Q_L, dX)``; a sampled-mode ``discrete_step(o, Q_L, T)`` is
    optional (forward Euler otherwise); after it, the law's Delta_hat_1 rate is the one the
    step applied, (Delta_hat_1 after - before)/T.

Limits: a controller has at most 32 parameters, 12 states, 12 terms and 4 switches of its own,
an observer 16 parameters, 4 extra states, 8 extra injections and 4 switches
(:data:`ehss.core.slots.REGIONS`; a declaration past them raises, naming the region and its
capacity); a run logs at most :data:`ehss.core.layout.NLC` (32) terms, injections and logged
states, 12 of them those every run logs (``TERMS``, ``INJ``). The
offsets follow from these fixed capacities alone, so a plug-in's are the same in every process
(what lets its compiled code be cached), whatever else is imported.
The compiled copy is keyed on the file that defines the law: a helper it calls from another
file of yours is not tracked (edit the law's file, or clear the cache, when you change it).
"""

from __future__ import annotations

from ehss.controllers.base import TERMS as _TERMS
from ehss.controllers.base import Context, Controller, Estimates, Fed
from ehss.controllers.base import register as _register_controller
from ehss.core import layout as L
from ehss.core.config import load_class
from ehss.core.jit import inline_law
from ehss.core.slots import Slot, codes, declare
from ehss.observers.base import EST as _EST
from ehss.observers.base import INJ as _INJ
from ehss.observers.base import Observer, ObserverContext, Readings
from ehss.observers.base import register as _register_observer
from ehss.plant.model import accel, pressure_rate

#: Offsets in the signal vector ``sv``: the reference y_d [m] and its first three derivatives.
REF = codes("reference", ("delta1", "delta2", "load_force", "mu", "yd", "dyd", "ddyd",
                          "dddyd"))
assert tuple(REF) == (L.SV_DELTA1, L.SV_DELTA2, L.SV_FL, L.SV_MU, L.SV_YD, L.SV_DYD,
                      L.SV_DDYD, L.SV_DDDYD)
#: Offsets of the nominal design model's theta_1..theta_5 of (5) in P (``m_th1`` ...).
DESIGN = L.DESIGN_P.at
#: Offsets of the terms every controller may write (``z1``, ``z2``, ..., ``Q_cmd``).
TERMS = _TERMS.at
#: Offsets of the observer estimates in X (``x_hat1`` ... ``Delta_hat2``).
EST = _EST.at
#: Offsets of the observer injections (``inj1``, ``inj2``, ``inj3``, ``inj_rate1``,
#: ``inj_rate2``).
INJ = _INJ.at
#: Offsets of the plant states in X (``x1``, ``x2``, ``x3``).
PLANT = L.PLANT_X.at

#: The decorator that compiles a law (``@law def my_law(c): ...``): numba's ``njit``, cached
#: and inlined into the loop that calls it (:mod:`ehss.core.jit`).
law = inline_law
"""Decorator for a plug-in's compiled function (inlined into the loop, like the built-ins)."""


@inline_law
def design_model(c):
    """The design model (5) at the fed signals ``c.x`` with the nominal theta and the
    observer's estimates (:class:`Context` ``c``): (x_2-dot, x_3-dot less theta_5 Q_L) =
    (theta_1 x3 - theta_2 x2 + Delta_hat_1, -theta_3 x2 - theta_4 x3 + Delta_hat_2)."""
    P = c.P
    x2 = c.x.x2
    x3 = c.x.x3
    return (accel(P[DESIGN.m_th1], P[DESIGN.m_th2], x2, x3) + c.est.d1,
            pressure_rate(P[DESIGN.m_th3], P[DESIGN.m_th4], x2, x3) + c.est.d2)


def controller_params(owner: str, slots):
    """Declare a controller's own parameters (a Block; ``.at`` has their offsets in P)."""
    return declare("P", "controller", owner, slots)


def controller_states(owner: str, slots):
    """Declare a controller's own states (offsets in X; ``logged=True`` makes a signal)."""
    return declare("X", "controller", owner, slots)


def controller_terms(owner: str, slots):
    """Declare a controller's own terms (offsets in ``aux``; each is logged as a signal)."""
    return declare("A", "controller", owner, slots)


def observer_params(owner: str, slots):
    """Declare an observer's own parameters (a Block; ``.at`` has their offsets in P)."""
    return declare("P", "observer", owner, slots)


def observer_states(owner: str, slots):
    """Declare an observer's states beyond the five estimates."""
    return declare("X", "observer", owner, slots)


#: The contract's functions of each role: attribute -> (required, its parameters).
CONTRACT = {
    "controller": {"law": (True, ("c",)), "project": (False, ("X", "P", "I"))},
    "observer": {"injections": (True, ("o",)), "deriv": (False, ("o", "Q_L", "dX")),
                 "discrete_step": (False, ("o", "Q_L", "T"))},
}


def check_laws(cls, role: str) -> None:
    """Refuse, with what to fix, a plug-in class whose laws the loop could not compile: a law
    missing, not compiled (no ``@pl.law``), with another number of parameters than the
    contract's (:data:`CONTRACT`), or calling a plain Python function of its module (which
    numba cannot call from compiled code). Run by :func:`register_controller` and
    :func:`register_observer`, before anything compiles."""
    import inspect
    import types

    from ehss.errors import ParameterError

    name = getattr(cls, "type_name", cls.__name__)
    for attr, (required, params) in CONTRACT[role].items():
        fn = getattr(cls, attr, None)
        where = f"{name}.{attr}"
        if fn is None:
            if required:
                raise ParameterError(
                    f"{where}: missing; a plug-in {role} names its compiled "
                    f"{attr}({', '.join(params)}) function: {attr}: ClassVar = my_{attr} "
                    "(see ehss.plugins)", field=attr)
            continue
        py = getattr(fn, "py_func", None)
        if py is None or not hasattr(fn, "targetoptions"):
            what = (f"{fn.__name__}, a plain Python function" if isinstance(
                fn, types.FunctionType) else f"{fn!r}, not a compiled function")
            raise ParameterError(
                f"{where} = {what}: decorate it with @pl.law (import ehss.plugins as pl) so "
                "that it compiles into the loop", field=attr, value=fn)
        try:
            got = [p.name for p in inspect.signature(py).parameters.values()]
        except (TypeError, ValueError):  # pragma: no cover - a builtin
            got = None
        if got is not None and len(got) != len(params):
            raise ParameterError(
                f"{where} = {py.__name__}({', '.join(got)}): the contract's signature is "
                f"{attr}({', '.join(params)}) ({len(params)} parameter"
                f"{'s' * (len(params) > 1)}; see ehss.plugins)", field=attr, value=fn)
        for ref in py.__code__.co_names:
            target = py.__globals__.get(ref)
            if (isinstance(target, types.FunctionType) and target.__module__ == py.__module__
                    and ref not in py.__code__.co_varnames):
                raise ParameterError(
                    f"{where} = {py.__name__} calls {ref}, a plain Python function: decorate "
                    f"{ref} with @pl.law too (compiled code calls compiled code only)",
                    field=attr, value=fn)


def register_controller(cls):
    """Register a plug-in controller class (a class decorator; see the module docstring).
    Its laws are checked first (:func:`check_laws`)."""
    check_laws(cls, "controller")
    cls.import_path = f"{cls.__module__}:{cls.__qualname__}"
    return _register_controller(cls)


def register_observer(cls):
    """Register a plug-in observer class (its laws checked first, :func:`check_laws`)."""
    check_laws(cls, "observer")
    cls.import_path = f"{cls.__module__}:{cls.__qualname__}"
    return _register_observer(cls)


def load(path: str):
    """The class a ``"module:Class"`` import path names (imported, hence registered)."""
    cls = load_class(path)
    if not (isinstance(cls, type) and issubclass(cls, Controller | Observer)):
        from ehss.errors import ConfigError

        raise ConfigError(f"law = {path!r} is not a Controller or Observer class", path="law")
    return cls


__all__ = ["CONTRACT", "DESIGN", "EST", "INJ", "PLANT", "REF", "TERMS", "Context", "Controller",
           "Estimates", "Fed", "Observer", "ObserverContext", "Readings", "Slot", "check_laws",
           "controller_params", "controller_states", "controller_terms", "design_model", "law",
           "load", "observer_params", "observer_states", "register_controller",
           "register_observer"]
