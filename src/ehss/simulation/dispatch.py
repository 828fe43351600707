"""Dispatch from a scenario's controller and observer codes to their compiled laws, derived
from the registries (:func:`ehss.controllers.registered`, :func:`ehss.observers.registered`).

The templates below call slots ``c1`` ... ``c6`` (controllers), ``o1`` ... ``o6`` (observers);
:func:`controller_dispatch` and :func:`observer_dispatch` bind them to the registered laws by
compiling a copy of the template whose globals name those laws (:func:`ehss._jit.rebind`), so
the dispatch is ordinary compiled code, cached on disk like every other law. A scenario's code
is its class's registration order; an unused slot is the no-op law.
"""

from __future__ import annotations

import hashlib
import inspect

from ehss import _layout as L
from ehss._jit import inline_law, rebind
from ehss.controllers.base import TERMS
from ehss.observers.base import observer_deriv

TA = TERMS.at

MAX_SLOTS = 6


@inline_law
def no_controller(c):
    """No controller: Q_L = 0, terms zero but z_1."""
    for i in range(L.NA):
        c.aux[i] = 0.0
    c.aux[TA.z1] = c.x.x1 - c.ref[L.SV_YD]
    return 0.0


@inline_law
def no_project(X, P, I):
    return


@inline_law
def no_injections(X, y1, y2, y3, P, I, inj):
    for i in range(L.NO):
        inj[i] = 0.0


@inline_law
def no_deriv(X, Q_L, P, I, inj, dX):
    return


@inline_law
def no_discrete_step(X, y1, y3, Q_L, T, P, inj):
    """Marks an observer without a discrete step of its own (forward Euler is used)."""
    return


@inline_law
def unused_controller(c):
    """A slot no registered controller fills (never reached: no scenario has its code)."""
    return 0.0


@inline_law
def unused_injections(X, y1, y2, y3, P, I, inj):
    return


c1 = c2 = c3 = c4 = c5 = c6 = unused_controller
p1 = p2 = p3 = p4 = p5 = p6 = no_project
o1 = o2 = o3 = o4 = o5 = o6 = unused_injections
d1 = d2 = d3 = d4 = d5 = d6 = no_deriv
s1 = s2 = s3 = s4 = s5 = s6 = no_discrete_step
HAS_STEP = (0, 0, 0, 0, 0, 0, 0)
OWN_DERIV = (0, 0, 0, 0, 0, 0, 0)


@inline_law
def control_law(kind, c):
    """Q_L [m^3/s] of the controller with code ``kind``."""
    if kind == 1:
        return c1(c)
    if kind == 2:
        return c2(c)
    if kind == 3:
        return c3(c)
    if kind == 4:
        return c4(c)
    if kind == 5:
        return c5(c)
    if kind == 6:
        return c6(c)
    return no_controller(c)


@inline_law
def controller_project(kind, X, P, I):
    """The controller's post-step projection (e.g. the RABC's bounds on theta_hat)."""
    if kind == 1:
        p1(X, P, I)
    elif kind == 2:
        p2(X, P, I)
    elif kind == 3:
        p3(X, P, I)
    elif kind == 4:
        p4(X, P, I)
    elif kind == 5:
        p5(X, P, I)
    elif kind == 6:
        p6(X, P, I)


@inline_law
def observer_injections(kind, X, y1, y2, y3, P, I, inj):
    """Output injections of the observer with code ``kind`` (none: zeros)."""
    if kind == 1:
        o1(X, y1, y2, y3, P, I, inj)
    elif kind == 2:
        o2(X, y1, y2, y3, P, I, inj)
    elif kind == 3:
        o3(X, y1, y2, y3, P, I, inj)
    elif kind == 4:
        o4(X, y1, y2, y3, P, I, inj)
    elif kind == 5:
        o5(X, y1, y2, y3, P, I, inj)
    elif kind == 6:
        o6(X, y1, y2, y3, P, I, inj)
    else:
        no_injections(X, y1, y2, y3, P, I, inj)


@inline_law
def observer_derivative(kind, X, Q_L, P, I, inj, dX):
    """Derivative of the observer's states (an observer without a ``deriv`` of its own
    integrates the design model of :func:`ehss.observers.base.observer_deriv`, inlined once
    for all of them)."""
    if OWN_DERIV[kind] == 0:
        observer_deriv(X, Q_L, P, I, inj, dX)
    elif kind == 1:
        d1(X, Q_L, P, I, inj, dX)
    elif kind == 2:
        d2(X, Q_L, P, I, inj, dX)
    elif kind == 3:
        d3(X, Q_L, P, I, inj, dX)
    elif kind == 4:
        d4(X, Q_L, P, I, inj, dX)
    elif kind == 5:
        d5(X, Q_L, P, I, inj, dX)
    elif kind == 6:
        d6(X, Q_L, P, I, inj, dX)


@inline_law
def observer_discrete_step(kind, X, y1, y3, Q_L, T, P, inj):
    """The observer's own sampled-mode step; False when it has none (then forward Euler)."""
    if HAS_STEP[kind] == 0:
        return False
    if kind == 1:
        s1(X, y1, y3, Q_L, T, P, inj)
    elif kind == 2:
        s2(X, y1, y3, Q_L, T, P, inj)
    elif kind == 3:
        s3(X, y1, y3, Q_L, T, P, inj)
    elif kind == 4:
        s4(X, y1, y3, Q_L, T, P, inj)
    elif kind == 5:
        s5(X, y1, y3, Q_L, T, P, inj)
    elif kind == 6:
        s6(X, y1, y3, Q_L, T, P, inj)
    return True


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


def _slots_of(classes, attr, default, unused=None):
    """Slot k -> the function of class k (``default`` where the class has none, ``unused``
    where no class has code k)."""
    out = {}
    for k in range(1, MAX_SLOTS + 1):
        cls = classes[k] if k < len(classes) else None
        fn = getattr(cls, attr, None) if cls is not None else None
        out[k] = fn if fn is not None else (default if cls is not None or unused is None
                                            else unused)
    return out


def controller_dispatch(classes):
    """(control_law, controller_project) over controller classes by code (index 0 unused)."""
    if len(classes) > MAX_SLOTS + 1:
        raise ValueError(f"at most {MAX_SLOTS} controllers per compiled family")
    laws = _slots_of(classes, "law", no_controller, unused_controller)
    projs = _slots_of(classes, "project", no_project)
    tag = source_tag(*laws.values(), *projs.values())
    g = {f"c{k}": v for k, v in laws.items()} | {f"p{k}": v for k, v in projs.items()}
    return (rebind(control_law, g, tag), rebind(controller_project, g, tag))


def observer_dispatch(classes):
    """(injections, derivative, discrete step) over observer classes by code."""
    if len(classes) > MAX_SLOTS + 1:
        raise ValueError(f"at most {MAX_SLOTS} observers per compiled family")
    inj = _slots_of(classes, "injections", no_injections, unused_injections)
    der = _slots_of(classes, "deriv", no_deriv)
    steps = _slots_of(classes, "discrete_step", no_discrete_step)
    has = tuple([0] + [int(steps[k] is not no_discrete_step) for k in range(1, MAX_SLOTS + 1)])
    own = tuple([0] + [int(der[k] is not no_deriv) for k in range(1, MAX_SLOTS + 1)])
    tag = source_tag(*inj.values(), *der.values(), *steps.values())
    g = ({f"o{k}": v for k, v in inj.items()} | {f"d{k}": v for k, v in der.items()}
         | {f"s{k}": v for k, v in steps.items()} | {"HAS_STEP": has, "OWN_DERIV": own})
    return (rebind(observer_injections, g, tag), rebind(observer_derivative, g, tag),
            rebind(observer_discrete_step, g, tag))



@inline_law
def control_law_of_one(kind, c):
    """A family with one controller (a plug-in): its law, whatever the code."""
    return c1(c)


@inline_law
def controller_project_of_one(kind, X, P, I):
    p1(X, P, I)


@inline_law
def observer_injections_of_one(kind, X, y1, y2, y3, P, I, inj):
    o1(X, y1, y2, y3, P, I, inj)


@inline_law
def observer_derivative_of_one(kind, X, Q_L, P, I, inj, dX):
    if OWN_DERIV[1] == 0:
        observer_deriv(X, Q_L, P, I, inj, dX)
    else:
        d1(X, Q_L, P, I, inj, dX)


@inline_law
def observer_discrete_step_of_one(kind, X, y1, y3, Q_L, T, P, inj):
    if HAS_STEP[1] == 0:
        return False
    s1(X, y1, y3, Q_L, T, P, inj)
    return True


def single_controller(cls):
    """(control_law, controller_project) of a family whose only controller is ``cls``."""
    law = cls.law
    proj = cls.project if cls.project is not None else no_project
    tag = source_tag(law, proj)
    g = {"c1": law, "p1": proj}
    return (rebind(control_law_of_one, g, tag), rebind(controller_project_of_one, g, tag))


def single_observer(cls):
    """(injections, derivative, discrete step) of a family whose only observer is ``cls``."""
    inj = cls.injections
    der = cls.deriv if cls.deriv is not None else no_deriv
    step = cls.discrete_step if cls.discrete_step is not None else no_discrete_step
    tag = source_tag(inj, der, step)
    g = {"o1": inj, "d1": der, "s1": step,
         "HAS_STEP": (0, int(cls.discrete_step is not None)),
         "OWN_DERIV": (0, int(cls.deriv is not None))}
    return (rebind(observer_injections_of_one, g, tag), rebind(observer_derivative_of_one, g, tag),
            rebind(observer_discrete_step_of_one, g, tag))
