"""The closed loop of a scenario as python-control systems (re-exported by
:mod:`ehss.interop.control`, which documents them): the observer and the controller as
``control.NonlinearIOSystem`` s over the package's compiled laws, the interconnection, its
linearisation, the loop transfer at the plant input, margins and the observer's error dynamics.

Each system's update and output functions call one small compiled wrapper
(:func:`_controller_template`, :func:`_observer_template`) with the scenario's packed
parameters: the wrapper builds the law's record (:class:`ehss.plugins.Context`,
:class:`ehss.plugins.ObserverContext`) from the signals and calls the law the simulator
inlines into its loop (a copy of the wrapper compiled with that law bound,
:func:`ehss.core.jit.rebind`, cached on disk like the loop's family). There is no second copy of
the maths.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from functools import cache
from typing import NamedTuple

import control as ct  # (ehss.interop.control, which imports this module, says what to install)
import numpy as np

from ehss.controllers.backstepping import FILTER_X
from ehss.controllers.base import COMMON_P, TERMS, Context, Estimates, Fed
from ehss.core import layout as L
from ehss.core.jit import law, rebind
from ehss.errors import ParameterError
from ehss.observers.base import EST, INJ, ObserverContext, Readings, observer_deriv
from ehss.plant.dynamics import plant_deriv_call
from ehss.plant.model import PLANT_X
from ehss.plant.realistic import PLANT_EXTRA_X
from ehss.plant.valve import flow_from_voltage, voltage_from_flow
from ehss.signals import eval_signals
from ehss.simulation.dispatch import source_tag

#: The exogenous signals of a loop (the signal vector of the kernel, ``ehss.plugins.REF``):
#: the lumped uncertainties, the load force, the friction-free acceleration disturbance, the
#: reference and its first three derivatives, with their units.
EXOGENOUS = ("delta1", "delta2", "load_force", "mu", "yd", "dyd", "ddyd", "dddyd")
EXOGENOUS_UNITS = {"delta1": "m/s^2", "delta2": "Pa/s", "load_force": "N", "mu": "m/s^2",
                   "yd": "m", "dyd": "m/s", "ddyd": "m/s^2", "dddyd": "m/s^3"}
REFERENCE = ("yd", "dyd", "ddyd", "dddyd")
DISTURBANCES = ("delta1", "delta2", "load_force", "mu")
ESTIMATE_INPUTS = ("Delta_hat1", "Delta_hat2", "Delta_hat1_rate")
#: The controller terms every controller writes (TERMS less Q_cmd, which is the output Q_L).
COMMON_TERMS = tuple(n for n in TERMS.names if n != "Q_cmd")
#: Typical magnitude of each unit: scales of the finite-difference steps of
#: :func:`linearize_loop` (those of ``ehss.simulation.radau.UNIT_SCALE``, and more units).
UNIT_SCALE = {"m": 1e-2, "m/s": 1e-1, "Pa": 1e6, "m/s^2": 1.0, "Pa/s": 1e9, "m/s^3": 1e2,
              "N": 1e3, "V": 1.0, "V/s": 1e3, "m^3": 1e-6, "m^3/s": 1e-4, "1/s": 1.0,
              "Pa/m": 1e10, "Pa/s^2": 1e12}

LAW = None  # bound by rebind() in each compiled copy of the templates
INJECTIONS = None
DERIV = None


@law
def _controller_template(u, sv, X, dX, P, I, mem, aux):
    """Q_L [m^3/s] of the bound law ``LAW`` for u = (x1, x2, x3, d1, d2, r1), the fed signals
    and the estimates, the signal vector ``sv`` and the joint state ``X`` (the law writes its
    states' derivatives into ``dX`` and its terms into ``aux``); no control instant (h = 0, not
    valid): a continuous-time loop has none."""
    c = Context(Fed(u[0], u[1], u[2]), Estimates(u[3], u[4], u[5]), sv, X, dX, P, I, mem, 0.0,
                False, aux)
    return LAW(c)


@law
def _observer_template(y, Q_L, X, dX, P, I, inj):
    """The bound observer's injections (into ``inj``) and state derivative (into ``dX``) for
    the readings y = (y1, y2, y3) and the load flow Q_L it believes was applied."""
    o = ObserverContext(X, Readings(y[0], y[1], y[2]), P, I, inj)
    INJECTIONS(o)
    DERIV(o, Q_L, dX)


@cache
def controller_function(cls):
    """The compiled wrapper of controller class ``cls``'s law (one per law, cached)."""
    return rebind(_controller_template, {"LAW": cls.law}, "io" + source_tag(cls.law))


@cache
def observer_function(cls):
    """The compiled wrapper of observer class ``cls``'s injections and derivative."""
    deriv = cls.deriv if cls.deriv is not None else observer_deriv
    tag = "io" + source_tag(cls.injections, deriv)
    return rebind(_observer_template, {"INJECTIONS": cls.injections, "DERIV": deriv}, tag)


# ------------------------------------------------------------------------------ checks
def _refusal(scenario) -> str | None:
    c = scenario.controller
    if scenario.sim.mode != "continuous":
        return ("the python-control loop is the continuous-time closed loop (sim.mode "
                "'continuous'); a sampled-data loop holds its command between samples")
    if scenario.bench is not None:
        return "a bench signal chain is sampled; build the loop of the scenario without it"
    if c.derivative in ("numeric", "simulink"):
        return (f"derivative={c.derivative!r} differences against the last control instant of "
                "a fixed-step solver, so the loop is not an ODE: use derivative='analytic' or "
                "'filter'")
    if c.feed == "measured":
        return ("feed='measured' differentiates the measured position over a fixed step: use "
                "feed='true' or 'observer'")
    return None


def _check(scenario):
    from ehss.simulation.scenario import Scenario

    if not isinstance(scenario, Scenario):
        raise ParameterError("expected an ehss Scenario", value=scenario)
    why = _refusal(scenario)
    if why is not None:
        raise ParameterError(why, field="scenario")


def _names(block, rows) -> list[str]:
    by_row = dict(zip(block.offsets, block.names, strict=True)) if block is not None else {}
    return [by_row[r] for r in rows]


def controller_rows(controller) -> tuple[int, ...]:
    """Rows of X the controller integrates in a continuous-time loop (its own states; the
    command filter's only in mode 'filter')."""
    rows = set(controller.state_rows())
    if controller.derivative != "filter":
        rows -= set(FILTER_X.offsets)
    return tuple(sorted(rows))


def _controller_state_names(controller, rows) -> list[str]:
    names = {}
    for b in (FILTER_X, controller.states):
        if b is not None:
            names.update(zip(b.offsets, b.names, strict=True))
    return [names[r] for r in rows]


def observer_rows(observer) -> tuple[int, ...]:
    return tuple(observer.state_rows()) if observer is not None else ()


def _observer_state_names(observer, rows) -> list[str]:
    names = dict(zip(EST.offsets, EST.names, strict=True))
    if observer.states is not None:
        names.update(zip(observer.states.offsets, observer.states.names, strict=True))
    return [names[r] for r in rows]


def plant_rows(scenario) -> tuple[int, ...]:
    extra = scenario.plant.model == "two_chamber" or scenario.plant.spool is not None
    return tuple(PLANT_X.offsets) + (tuple(PLANT_EXTRA_X.offsets) if extra else ())


#: The dataclass field of a common controller slot whose name differs (the counting bound is
#: the option ``kb``).
COMMON_FIELDS = {"count_bound": "kb"}


def _params_of(component) -> dict:
    """The named parameters of a controller or observer: its gains (and a controller's
    common options with a value, k_b ...)."""
    out = dict(component.gains())
    if hasattr(component, "kb"):
        for n in COMMON_P.names:
            field = COMMON_FIELDS.get(n, n)
            out[field] = float(getattr(component, field))
    return out


class _Packed:
    """P and I of a component's scenario, repacked when a python-control ``params`` dict
    changes the component's parameters (validated: a replaced dataclass)."""

    def __init__(self, scenario, component):
        self.scenario = scenario
        self.component = component
        self.P, self.I, _, _ = scenario.pack()
        self.defaults = _params_of(component)
        self._seen = None
        self._changed = {}

    def update(self, params):
        if params is self._seen:
            return
        self._seen = params
        changed = {k: v for k, v in (params or {}).items()
                   if k in self.defaults and v != self.defaults[k]}
        if changed == self._changed:
            return
        self._changed = changed
        if not changed:
            self.P, self.I, _, _ = self.scenario.pack()
            return
        comp = dataclasses.replace(self.component, **changed)
        P, I, _, _ = self.scenario.pack()
        comp.pack(P, I)
        self.P, self.I = P, I


# ------------------------------------------------------------------------------ subsystems
def _memo(fn):
    """Cache the last evaluation by (t, x, u): python-control asks the update and the output
    functions separately, often several times at one point; one law call serves them all."""
    last = [None, None]

    def wrapped(t, x, u, params):
        key = (float(t), np.asarray(x, dtype=float).tobytes(),
               np.asarray(u, dtype=float).tobytes(), id(params))
        if key != last[0]:
            last[1] = fn(t, np.asarray(x, dtype=float), np.asarray(u, dtype=float), params)
            last[0] = key
        return last[1]

    return wrapped


def _scenario_of(obj, plant):
    """A Scenario around a bare controller or observer (the design model of ``plant``, a
    Plant or HydraulicParameters, default Table 1)."""
    from ehss.controllers import OCNCS, Controller
    from ehss.observers import ESMO, Observer
    from ehss.plant import Plant
    from ehss.plant.parameters import HydraulicParameters
    from ehss.simulation.scenario import Scenario

    if isinstance(obj, Scenario):
        return obj
    if isinstance(plant, HydraulicParameters):
        plant = Plant(params=plant)
    plant = plant if plant is not None else Plant()
    if isinstance(obj, Controller):
        needs = obj.use_estimates or obj.feed == "observer"
        return Scenario(controller=obj, observer=ESMO() if needs else None, plant=plant)
    if isinstance(obj, Observer):
        return Scenario(controller=OCNCS(), observer=obj, plant=plant)
    raise ParameterError("expected a Scenario, a Controller or an Observer", value=obj)


def controller_iosystem(scenario, *, plant=None, name: str = "controller"
                        ) -> ct.NonlinearIOSystem:
    """A controller (built-in or plug-in) as a ``control.NonlinearIOSystem``: that of a
    Scenario, or a Controller itself (its design model from ``plant``, a Plant or
    HydraulicParameters, default Table 1).

    Inputs: the fed signals ``x1`` [m], ``x2`` [m/s], ``x3`` [Pa] (the true states, or the
    observer's estimates with ``feed='observer'``), with ``use_estimates`` the observer's
    ``Delta_hat1`` [m/s^2], ``Delta_hat2`` [Pa/s] and ``Delta_hat1_rate`` [m/s^3] (r_1 of
    (29)), then the reference ``yd`` [m] and its derivatives ``dyd``, ``ddyd``, ``dddyd``.
    States: the law's own (the RABC's theta_hat_2..4 of (58); the command filter's in mode
    'filter'; a plug-in's). Outputs: ``Q_L`` [m^3/s], the common terms ``z1`` ... ``barrier``
    (the barrier term z_1/(k_b^2 - z_1^2) of (31)) and the law's own terms. Params: the gains
    and the common options (``kb``, ...), by name; a ``params`` dict given to
    python-control repacks a validated copy of the controller.

    Both functions call the law once per (t, x, u) (cached), through its compiled wrapper
    (:func:`controller_function`). A law that reads rows of ``c.X`` other than its own states
    sees the scenario's initial state there; a continuous-time loop has no control instant
    (``c.valid`` is False), so the numeric derivative modes are refused. The RABC's post-step
    projection (``project``) is not applied: its rate projection, in the law, is.
    """
    scenario = _scenario_of(scenario, plant)
    _check(scenario)
    ctrl = scenario.controller
    fn = controller_function(type(ctrl))
    rows = list(controller_rows(ctrl))
    states = _controller_state_names(ctrl, rows)
    estimates = ctrl.use_estimates
    inputs = ["x1", "x2", "x3"] + (list(ESTIMATE_INPUTS) if estimates else []) + list(REFERENCE)
    own = list(ctrl.terms.names) if ctrl.terms is not None else []
    outputs = ["Q_L", *COMMON_TERMS, *own]
    term_rows = ([TERMS[n] for n in COMMON_TERMS]
                 + ([ctrl.terms[n] for n in own] if own else []))
    packed = _Packed(scenario, ctrl)
    X = scenario.initial_state()
    X0 = X.copy()
    dX = np.zeros(L.NX)
    sv = np.zeros(L.NSV)
    mem = np.zeros(L.NM)
    aux = np.zeros(L.NA)
    nref = 3 + (3 if estimates else 0)
    uin = np.zeros(6)  # (x1, x2, x3, d1, d2, r1) for the compiled wrapper

    @_memo
    def evaluate(t, x, u, params):
        packed.update(params)
        X[:] = X0
        X[rows] = x
        dX[rows] = 0.0
        sv[L.SV_YD:L.SV_DDDYD + 1] = u[nref:nref + 4]
        d = (u[3], u[4], u[5]) if estimates else (0.0, 0.0, 0.0)
        if estimates and not ctrl.estimate_rate:
            d = (d[0], d[1], 0.0)
        uin[:3] = u[:3]
        uin[3:] = d
        Q = fn(uin, sv, X, dX, packed.P, packed.I, mem, aux)
        return dX[rows].copy(), np.concatenate(([Q], aux[term_rows]))

    def update(t, x, u, params):
        return evaluate(t, x, u, params)[0]

    def output(t, x, u, params):
        return evaluate(t, x, u, params)[1]

    return ct.NonlinearIOSystem(update, output, states=states, inputs=inputs, outputs=outputs,
                                params=_params_of(ctrl), name=name)


def observer_iosystem(scenario, *, plant=None, name: str = "observer") -> ct.NonlinearIOSystem:
    """An observer (built-in or plug-in: the ESMO (29), the ESMO with sign functions (8), the
    ESO) as a ``control.NonlinearIOSystem``: that of a Scenario, or an Observer itself (design
    model from ``plant``, default Table 1).

    Inputs: the readings ``y1`` [m], ``y2`` [m/s] (the velocity signal; the loop connects the
    true x_2 when the controller is fed the true states, else nothing: a continuous-time loop
    has no differentiated position), ``y3`` [Pa] and the load flow ``Q_L`` [m^3/s] the observer
    believes was applied. States: ``x_hat1, x_hat2, x_hat3, Delta_hat1, Delta_hat2`` (and a
    plug-in's own). Outputs: the five estimates and the injections ``inj1, inj2, inj3,
    inj_rate1, inj_rate2`` (v_1, v_2, v_3, r_1, r_2). Params: its gains by name.
    """
    scenario = _scenario_of(scenario, plant)
    _check(scenario)
    obs = scenario.observer
    if obs is None:
        raise ParameterError("the scenario has no observer", field="observer")
    fn = observer_function(type(obs))
    rows = list(observer_rows(obs))
    states = _observer_state_names(obs, rows)
    inj_names = list(INJ.names)
    packed = _Packed(scenario, obs)
    X = scenario.initial_state()
    dX = np.zeros(L.NX)
    inj = np.zeros(L.NO)
    n_est = len(EST)

    @_memo
    def evaluate(t, x, u, params):
        packed.update(params)
        X[rows] = x
        fn(u[:3], u[3], X, dX, packed.P, packed.I, inj)
        return dX[rows].copy(), np.concatenate((x[:n_est], inj[:len(inj_names)]))

    def update(t, x, u, params):
        return evaluate(t, x, u, params)[0]

    def output(t, x, u, params):
        return evaluate(t, x, u, params)[1]

    return ct.NonlinearIOSystem(update, output, states=states, inputs=["y1", "y2", "y3", "Q_L"],
                                outputs=list(EST.names) + inj_names, params=_params_of(obs),
                                name=name)


def scenario_plant_iosystem(scenario, *, name: str = "plant") -> ct.NonlinearIOSystem:
    """The scenario's plant (its model, mismatch, friction, end stops, valve, spool) as the
    simulator integrates it (:func:`ehss.plant.dynamics.plant_deriv`): states ``x1, x2, x3``
    (and ``p1, p2, sp, dsp, vc1, vc2`` for the two-chamber model or a spool), inputs ``Q_L``
    [m^3/s] (input 'flow') or ``u`` [V] (input 'valve') and the disturbances ``delta1, delta2,
    load_force, mu``, outputs ``x1, x2, x3, Q_applied`` [m^3/s]."""
    _check(scenario)
    P, I, _, X0 = scenario.pack()
    rows = list(plant_rows(scenario))
    states = [*PLANT_X.names, *(PLANT_EXTRA_X.names if len(rows) > 3 else ())]
    valve = scenario.plant.input == "valve"
    X = X0.copy()
    dX = np.zeros(L.NX)
    sv = np.zeros(L.NSV)

    @_memo
    def evaluate(t, x, u, params):
        X[rows] = x
        sv[L.SV_DELTA1:L.SV_MU + 1] = u[1:5]
        Q, v = (0.0, u[0]) if valve else (u[0], 0.0)
        Qa = plant_deriv_call(X, Q, v, sv, P, I, dX)
        return dX[rows].copy(), np.array([x[0], x[1], x[2], Qa])

    def update(t, x, u, params):
        return evaluate(t, x, u, params)[0]

    def output(t, x, u, params):
        return evaluate(t, x, u, params)[1]

    return ct.NonlinearIOSystem(update, output, states=states,
                                inputs=["u" if valve else "Q_L", *DISTURBANCES],
                                outputs=["x1", "x2", "x3", "Q_applied"], name=name)


def valve_command_iosystem(scenario, *, name: str = "valve") -> ct.NonlinearIOSystem:
    """The loop's valve command (4) on the measured p_L: inputs ``Q_L`` [m^3/s], ``y3`` [Pa];
    outputs ``u`` = (4)(Q_L, y3) [V] and ``Q_observer`` = (3)(u, y3) [m^3/s], the flow the
    observer believes (as in :func:`ehss.simulation.kernel._closed_loop_rhs`)."""
    P = scenario.pack()[0]
    ps, qr, umax, dpr = P[L.P_PS], P[L.P_QR], P[L.P_UMAX], P[L.P_DPR]

    def output(t, x, u, params):
        v = voltage_from_flow(float(u[0]), float(u[1]), ps, qr, umax, dpr)
        return np.array([v, flow_from_voltage(v, float(u[1]), ps, qr, umax, dpr)])

    return ct.NonlinearIOSystem(None, output, inputs=["Q_L", "y3"], outputs=["u", "Q_observer"],
                                name=name)


# ------------------------------------------------------------------------------ the loop
def closed_loop(scenario, *, open_at: str | None = None, outputs: Sequence[str] | None = None,
                name: str | None = None) -> ct.InterconnectedSystem:
    """The scenario's closed loop by ``control.interconnect``: plant, observer (if any),
    valve command (input 'valve') and controller, the exogenous signals :data:`EXOGENOUS` as
    inputs (reference ``yd, dyd, ddyd, dddyd`` and disturbances ``delta1, delta2, load_force,
    mu``; :func:`exogenous_inputs` evaluates the scenario's). ``open_at='plant_input'`` breaks
    the loop at the plant's command (``Q_L``, or ``u`` with the valve): the plant is driven by
    an extra input ``Q_L_in`` (``u_in``) while the controller's command stays an output."""
    _check(scenario)
    if open_at not in (None, "plant_input"):
        raise ParameterError("open_at must be None or 'plant_input'", field="open_at",
                             value=open_at)
    ctrl = scenario.controller
    obs = scenario.observer
    valve = scenario.plant.input == "valve"
    cmd = "u" if valve else "Q_L"
    systems = [scenario_plant_iosystem(scenario)]
    conn = []
    if obs is not None:
        systems.append(observer_iosystem(scenario))
        y2 = ["observer.y2", "plant.x2"] if ctrl.feed == "true" else None
        conn += [["observer.y1", "plant.x1"], ["observer.y3", "plant.x3"]]
        if y2 is not None:
            conn.append(y2)
        conn.append(["observer.Q_L", "valve.Q_observer" if valve else "controller.Q_L"])
    if valve:
        systems.append(valve_command_iosystem(scenario))
        conn += [["valve.Q_L", "controller.Q_L"], ["valve.y3", "plant.x3"]]
    systems.append(controller_iosystem(scenario))
    src = "observer.x_hat" if ctrl.feed == "observer" else "plant.x"
    conn += [[f"controller.x{i}", f"{src}{i}"] for i in (1, 2, 3)]
    if ctrl.use_estimates:
        conn += [["controller.Delta_hat1", "observer.Delta_hat1"],
                 ["controller.Delta_hat2", "observer.Delta_hat2"],
                 ["controller.Delta_hat1_rate", "observer.inj_rate1"]]
    inplist = [[f"controller.{n}"] for n in REFERENCE] + [[f"plant.{n}"] for n in DISTURBANCES]
    inputs = [*REFERENCE, *DISTURBANCES]
    if open_at is None:
        conn.append([f"plant.{cmd}", f"{'valve' if valve else 'controller'}.{cmd}"])
    else:
        inplist.append([f"plant.{cmd}"])
        inputs.append(f"{cmd}_in")
    avail = {"x1": "plant.x1", "x2": "plant.x2", "x3": "plant.x3",
             "Q_applied": "plant.Q_applied", "Q_L": "controller.Q_L"}
    if valve:
        avail["u"] = "valve.u"
    if obs is not None:
        avail.update({n: f"observer.{n}" for n in (*EST.names, *INJ.names)})
    avail.update({n: f"controller.{n}" for n in systems[-1].output_labels if n != "Q_L"})
    outs = list(outputs) if outputs is not None else list(avail)
    for o in outs:
        if o not in avail:
            raise ParameterError(f"unknown output {o!r}; the loop has {', '.join(avail)}",
                                 field="outputs", value=o)
    sys_ = ct.interconnect(systems, connections=conn, inplist=inplist, inputs=inputs,
                           outlist=[avail[o] for o in outs], outputs=outs,
                           name=name or f"ehss_loop_{ctrl.type_name}", check_unused=False)
    return sys_


def exogenous_inputs(scenario, T, loop=None) -> np.ndarray:
    """The scenario's exogenous signals at times ``T`` [s], as the rows of ``loop``'s inputs
    (default: :func:`closed_loop`'s order, reference then disturbances): the U of
    ``control.input_output_response``. A broken loop's command input is left at zero."""
    T = np.atleast_1d(np.asarray(T, dtype=float))
    S = scenario.pack()[2]
    sv = np.zeros(L.NSV)
    tmp = np.zeros(L.NSV)
    vals = np.empty((L.NSV, T.size))
    for k, t in enumerate(T):
        eval_signals(S, float(t), sv, tmp)
        vals[:, k] = sv
    labels = loop.input_labels if loop is not None else [*REFERENCE, *DISTURBANCES]
    U = np.zeros((len(labels), T.size))
    for i, n in enumerate(labels):
        if n in EXOGENOUS:
            U[i] = vals[EXOGENOUS.index(n)]
    return U


def loop_state(scenario, X=None) -> np.ndarray:
    """The state vector of :func:`closed_loop` (plant, observer, controller) from a kernel
    state ``X`` (default: the scenario's initial state)."""
    X = scenario.initial_state() if X is None else np.asarray(X, dtype=float)
    rows = list(plant_rows(scenario)) + list(observer_rows(scenario.observer)) + list(
        controller_rows(scenario.controller))
    return X[rows].copy()


def kernel_state(scenario, x) -> np.ndarray:
    """The inverse of :func:`loop_state`: a kernel X with the loop's states in their rows
    (the other rows as in the scenario's initial state)."""
    X = scenario.initial_state()
    rows = list(plant_rows(scenario)) + list(observer_rows(scenario.observer)) + list(
        controller_rows(scenario.controller))
    X[rows] = x
    return X


# ------------------------------------------------------------------------------ linearisation
def _widths(scenario) -> dict[str, float]:
    """The narrowest linear range of the loop in position [m] and pressure [Pa]: the ESMO's
    saturation layers of (29) (|y1 - x_hat1| << delta_1 delta_2/L_1, |p_L - x_hat3| <<
    delta_3), inf without them."""
    obs = scenario.observer
    w = {"m": math.inf, "Pa": math.inf}
    if obs is not None and all(hasattr(obs, a) for a in ("L1", "delta1", "delta2", "delta3")):
        w["m"] = obs.delta1 * obs.delta2 / obs.L1
        w["Pa"] = obs.delta3
    return w


def _units(scenario) -> list[str]:
    from ehss.simulation.radau import state_units

    units = state_units(scenario)
    rows = list(plant_rows(scenario)) + list(observer_rows(scenario.observer)) + list(
        controller_rows(scenario.controller))
    return [units[r] for r in rows]


def _steps(values, units, widths, rel=1e-6):
    h = np.empty(len(values))
    for i, (v, u) in enumerate(zip(values, units, strict=True)):
        s = rel * UNIT_SCALE.get(u, 1.0)
        if u in widths:
            s = min(s, 1e-3 * widths[u])
        h[i] = max(s, 64.0 * np.spacing(abs(v)) if v else s)
    return h


def _jacobian(f, z0, h):
    """df/dz at z0 by central differences D(h) with steps h, extrapolated by Richardson over
    h, h/2, h/4: E = 2 D(h/2) - D(h) removes the first-order term that the saturations of
    (29) leave at their kink (zero error, where e/(|e| + delta) has a one-sided curvature),
    (4 E(h/2) - E(h))/3 the second-order term of smooth functions and of the kink; the error
    is O((h/delta)^3) there, O(h^4) elsewhere."""
    f0 = np.asarray(f(z0))
    J = np.empty((f0.size, z0.size))
    for j in range(z0.size):
        def d(step, j=j):
            zp = z0.copy()
            zm = z0.copy()
            zp[j] += step
            zm[j] -= step
            return (np.asarray(f(zp)) - np.asarray(f(zm))) / ((zp[j] - z0[j]) - (zm[j] - z0[j]))
        d1, d2, d4 = d(h[j]), d(0.5 * h[j]), d(0.25 * h[j])
        e1 = 2.0 * d2 - d1
        e2 = 2.0 * d4 - d2
        J[:, j] = (4.0 * e2 - e1) / 3.0
    return J


class LoopPoint(NamedTuple):
    """The point a loop is linearised about: time ``t`` [s], loop state ``x``, inputs ``u``
    (the loop's inputs in order), and whether it is an equilibrium (``residual``: the largest
    |x-dot| scaled by each state's unit)."""

    t: float
    x: np.ndarray
    u: np.ndarray
    residual: float


def _scales(units):
    return np.array([UNIT_SCALE.get(u, 1.0) for u in units])


def operating_point(scenario, t: float | None = None, loop=None, *, rtol: float = 1e-9,
                    yd: float | None = None) -> LoopPoint:
    """The point :func:`linearize_loop` uses.

    ``t=None``: the equilibrium at rest on a constant reference (y_d = ``yd``, default the
    scenario's y_d(t0), derivatives zero), disturbances zero, the observer's estimates exact
    (x_hat = x, Delta_hat = 0), the controller's states at their initial values (a command
    filter at alpha), polished by ``control.find_operating_point`` if not already stationary.
    ``t`` given: the frozen point of the scenario's trajectory at t: the state the compiled
    loop reaches from the scenario's initial state (scipy's Radau at ``rtol``, per-state
    absolute tolerances), with the exogenous signals at t.
    """
    loop = closed_loop(scenario) if loop is None else loop
    units = _units(scenario)
    if t is None:
        t0 = scenario.sim.t0
        X = scenario.initial_state()
        y0 = float(scenario.reference(t0)) if yd is None else float(yd)
        X[L.X_X1], X[L.X_X2], X[L.X_X3] = y0, 0.0, 0.0
        E = EST.at
        X[E.x_hat1], X[E.x_hat2], X[E.x_hat3] = y0, 0.0, 0.0
        X[E.Delta_hat1] = X[E.Delta_hat2] = 0.0
        if scenario.plant.model == "two_chamber":
            X[L.X_P1], X[L.X_P2] = scenario.plant.initial_pressures(0.0)
        x = loop_state(scenario, X)
        u = np.zeros(loop.ninputs)
        u[loop.input_labels.index("yd")] = y0
        cmd = [i for i, n in enumerate(loop.input_labels) if n.endswith("_in")]
        if cmd:  # broken loop: the plant's command at its closed-loop value
            u[cmd[0]] = _command(scenario, t0, x, u)
        res = _residual(loop, t0, x, u, units)
        if res > 1e-9:
            fixed = list(range(loop.ninputs))
            op = ct.find_operating_point(loop, x, u, iu=fixed, t=t0)
            x = np.asarray(op.states, dtype=float)
            res = _residual(loop, t0, x, u, units)
        return LoopPoint(t0, x, u, res)
    X = _trajectory_state(scenario, float(t), rtol)
    x = loop_state(scenario, X)
    u = exogenous_inputs(scenario, [t], loop)[:, 0]
    cmd = [i for i, n_ in enumerate(loop.input_labels) if n_.endswith("_in")]
    if cmd:
        u[cmd[0]] = _command(scenario, float(t), x, u)
    return LoopPoint(float(t), x, u, _residual(loop, float(t), x, u, units))


def _trajectory_state(scenario, t: float, rtol: float) -> np.ndarray:
    """The kernel state X the scenario's compiled loop reaches at t, by ehss's own Radau IIA
    (:class:`ehss.simulation.radau.RadauRun`, the scenario's compiled family) at ``rtol``."""
    from ehss.simulation import kernel
    from ehss.simulation.family import kernels_for
    from ehss.simulation.radau import RadauRun
    from ehss.simulation.scenario import SimSettings
    from ehss.simulation.simulator import check_log_size

    t0 = scenario.sim.t0
    if t <= t0:
        if t < t0:
            raise ParameterError(f"t = {t} s is before the scenario's start t0 = {t0} s",
                                 field="t", value=t)
        return scenario.initial_state()
    span = t - t0
    sim = SimSettings(duration=span, dt=span / 1000.0, t0=t0, method="radau", rtol=rtol,
                      log_rate=1.0 / span)
    sc = scenario.replace(sim=sim)
    P, I, S, X = sc.pack()
    log = np.zeros((check_log_size(sc, None), L.NL))
    stats = np.zeros(L.NS)
    W = kernel.workspace()
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        RadauRun(kernels_for(sc), sc).simulate_into(t0, X, S, P, I, log, stats, W)
    if stats[L.S_STATUS] != L.ST_OK:
        raise ParameterError(f"the scenario's loop did not reach t = {t} s (status "
                             f"{int(stats[L.S_STATUS])} at step {int(stats[L.S_STEP])})",
                             field="t", value=t)
    return X


def _command(scenario, t, x, u_broken):
    """The controller's command at a loop point (for the broken loop's input)."""
    closed = closed_loop(scenario, outputs=["u" if scenario.plant.input == "valve" else "Q_L"])
    u = np.zeros(closed.ninputs)
    for i in range(closed.ninputs):
        u[i] = u_broken[i]
    closed._update_params({})
    return float(closed._out(t, x, u)[0])


def _residual(loop, t, x, u, units) -> float:
    loop._update_params({})
    dx = loop._rhs(t, x, u)
    return float(np.max(np.abs(dx) / _scales(units))) if dx.size else 0.0


def linearize_loop(scenario, t: float | None = None, *, outputs: Sequence[str] | None = None,
                   open_at: str | None = None, point: LoopPoint | None = None,
                   name: str | None = None) -> ct.StateSpace:
    """The scenario's closed loop (:func:`closed_loop`) linearised about an equilibrium
    (``t=None``) or the frozen point of its trajectory at time ``t`` (:func:`operating_point`;
    or a given ``point``): a named ``control.StateSpace`` whose states, inputs and outputs are
    the loop's (deviations from the point), every nonlinear term of the laws included (the
    barrier z_1/(k_b^2 - z_1^2) of (31), the saturations of (29), the valve (3)-(4)).

    The Jacobians are central differences with per-state steps: 1e-6 of each unit's typical
    magnitude (:data:`UNIT_SCALE`), at most 1e-3 of the observer's saturation layer in
    position and pressure (:func:`_widths`), at least 64 ulp of the value, extrapolated by
    Richardson over three steps (:func:`_jacobian`: O((h/delta)^3) = 1e-9 relative at the
    saturations' kink). At a trajectory point the
    pressure's ulp (1.2e-10 Pa at 1 MPa) against a narrow layer (delta_3 = 5e-4 Pa for the
    RABC's ESMO) limits the observer's pressure-chain entries to about 1e-4 relative; at the
    equilibrium (p_L = 0) there is no such limit.
    """
    loop = closed_loop(scenario, open_at=open_at, outputs=outputs)
    if point is None:
        point = operating_point(scenario, t, loop)
    elif open_at is not None and len(point.u) != loop.ninputs:
        u = np.append(point.u, _command(scenario, point.t, point.x, point.u))
        point = point._replace(u=u)
    units = _units(scenario)
    in_units = [EXOGENOUS_UNITS.get(n, "V" if n == "u_in" else "m^3/s")
                for n in loop.input_labels]
    widths = _widths(scenario)
    hx = _steps(point.x, units, widths)
    hu = _steps(point.u, in_units, {})
    loop._update_params({})
    tt = point.t
    nx = loop.nstates

    def rhs(z):
        return loop._rhs(tt, z[:nx], z[nx:])

    def out(z):
        return loop._out(tt, z[:nx], z[nx:])

    z0 = np.concatenate((point.x, point.u))
    h = np.concatenate((hx, hu))
    JA = _jacobian(rhs, z0, h)
    JC = _jacobian(out, z0, h)
    A, B = JA[:, :nx], JA[:, nx:]
    C, D = JC[:, :nx], JC[:, nx:]
    return ct.ss(A, B, C, D, states=list(loop.state_labels), inputs=list(loop.input_labels),
                 outputs=list(loop.output_labels),
                 name=name or f"{loop.name}_lin" + ("_open" if open_at else ""))


def loop_transfer(scenario, t: float | None = None, *, point: LoopPoint | None = None,
                  name: str = "L") -> ct.StateSpace:
    """The loop transfer at the plant input, the loop broken there: L(s) = -dQ_L/dQ_L_in
    (or -du/du_in with the valve) of the linearised broken loop (:func:`linearize_loop` with
    ``open_at='plant_input'``), so that the closed loop is the negative unity feedback of L,
    the convention of ``control.stability_margins`` and :func:`loop_margins`. A SISO
    ``StateSpace`` with the loop's states."""
    valve = scenario.plant.input == "valve"
    cmd = "u" if valve else "Q_L"
    lin = linearize_loop(scenario, t, outputs=[cmd], open_at="plant_input", point=point)
    i = lin.input_labels.index(f"{cmd}_in")
    return ct.ss(lin.A, lin.B[:, [i]], -lin.C, -lin.D[:, [i]], states=list(lin.state_labels),
                 inputs=[f"{cmd}_in"], outputs=[f"-{cmd}"], name=name)


class LoopMargins(NamedTuple):
    """Margins of a loop transfer L: gain margin ``gm`` [-] (absolute) at the phase crossover
    ``w_pc`` [rad/s] (``inf`` without one), phase margin ``pm`` [deg] at the gain crossover
    ``w_gc`` [rad/s], delay margin ``dm`` [s] (the least pm/w over the gain crossovers; inf
    without one), stability margin ``sm`` [-] (least |1 + L(jw)|) at ``w_sm`` [rad/s]. A gain
    margin below one is a gain-reduction margin (the loop goes unstable when its gain falls by
    that factor)."""

    gm: float
    pm: float
    dm: float
    sm: float
    w_pc: float
    w_gc: float
    w_sm: float


def _freqresp(sys_, w):
    """L(jw) for a SISO StateSpace, with its states scaled to balance the matrix (the loop's
    states span 1e-2 m to 1e9 Pa/s)."""
    import scipy.linalg as sl

    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys_.A, sys_.B, sys_.C, sys_.D))
    if A.size:
        _, (sc, _perm) = sl.matrix_balance(A, permute=False, separate=True)
        A = A * sc[None, :] / sc[:, None]
        B = B / sc[:, None]
        C = C * sc[None, :]
    n = A.shape[0]
    out = np.empty(len(w), dtype=complex)
    eye = np.eye(n)
    for k, wk in enumerate(w):
        out[k] = (C @ np.linalg.solve(1j * wk * eye - A, B))[0, 0] + D[0, 0] if n else D[0, 0]
    return out


def loop_margins(L_, *, omega=None) -> LoopMargins:
    """Gain, phase, delay and stability margins of the SISO loop transfer ``L_`` (negative
    unity feedback), from its frequency response on a log grid (default: 200 points a decade
    over 1e-3 of its slowest nonzero pole to 1e3 of its fastest) with each crossover refined
    by Brent's method. Where a loop crosses |L| = 1 or the -180 deg line more than once, the
    margin is the least one (the phase margin nearest zero, the gain margin nearest one in
    log)."""
    from scipy.optimize import brentq

    if omega is None:
        p = np.abs(np.asarray(L_.poles()))
        p = p[p > 1e-9]
        lo = 1e-3 * (p.min() if p.size else 1.0)
        hi = 1e3 * (p.max() if p.size else 1.0)
        omega = np.logspace(np.log10(lo), np.log10(hi), int(200 * np.log10(hi / lo)) + 1)
    w = np.asarray(omega, dtype=float)
    Lw = _freqresp(L_, w)

    def at(x):
        return _freqresp(L_, [x])[0]

    mag = np.abs(Lw)
    gcs = []
    for k in np.nonzero(np.diff(np.sign(np.log(mag))))[0]:
        wk = brentq(lambda x: np.log(abs(at(x))), w[k], w[k + 1], xtol=1e-14 * w[k])
        gcs.append(wk)
    pm, w_gc, dm = math.inf, math.inf, math.inf
    for wk in gcs:
        ph = math.degrees(np.angle(at(wk)))
        m_ = (ph + 180.0 + 180.0) % 360.0 - 180.0  # 180 + phase, wrapped to [-180, 180)
        if abs(m_) < abs(pm):
            pm, w_gc = m_, wk
        if m_ > 0:
            dm = min(dm, math.radians(m_) / wk)
    gm, w_pc = math.inf, math.inf
    im = Lw.imag
    for k in np.nonzero(np.diff(np.sign(im)))[0]:
        if im[k] == 0.0 and im[k + 1] == 0.0:
            continue
        wk = brentq(lambda x: at(x).imag, w[k], w[k + 1], xtol=1e-14 * w[k])
        v = at(wk)
        if v.real < 0:
            g = 1.0 / abs(v)
            if abs(math.log(g)) < abs(math.log(gm)) if math.isfinite(gm) else True:
                gm, w_pc = g, wk
    d = np.abs(1.0 + Lw)
    k = int(np.argmin(d))
    return LoopMargins(float(gm), float(pm), float(dm), float(d[k]), float(w_pc), float(w_gc),
                       float(w[k]))


def bandwidth(sys_, *, output: str = "x1", input: str = "yd", drop_db: float = -3.0,
              omega=None) -> float:
    """The closed-loop bandwidth [rad/s]: the first frequency where |T(jw)| of the channel
    ``input`` -> ``output`` of a linearised loop (default y_d -> x_1) falls ``drop_db`` below
    its low-frequency gain (refined by Brent's method; inf if it never does on the grid,
    default 1e-2 to 1e8 rad/s)."""
    from scipy.optimize import brentq

    i = sys_.input_labels.index(input)
    o = sys_.output_labels.index(output)
    siso = ct.ss(sys_.A, sys_.B[:, [i]], sys_.C[[o], :], sys_.D[[o]][:, [i]])
    w = np.logspace(-2, 8, 2001) if omega is None else np.asarray(omega, dtype=float)
    mag = np.abs(_freqresp(siso, w))
    level = mag[0] * 10.0 ** (drop_db / 20.0)
    below = np.nonzero(mag < level)[0]
    if not below.size:
        return math.inf
    k = int(below[0])
    if k == 0:
        return float(w[0])
    return float(brentq(lambda x: abs(_freqresp(siso, [x])[0]) - level, w[k - 1], w[k],
                        xtol=1e-12 * w[k]))


class Pole(NamedTuple):
    """A pole ``p`` [rad/s] with its natural frequency ``wn`` = |p| [rad/s] and damping ratio
    ``zeta`` = -Re(p)/|p| [-]."""

    p: complex
    wn: float
    zeta: float


def poles_and_damping(sys_) -> list[Pole]:
    """The poles of ``sys_`` with natural frequency and damping (``control.damp``'s numbers),
    slowest first; one entry per complex pair (the one with Im p >= 0)."""
    out = []
    for p in np.linalg.eigvals(np.asarray(sys_.A, dtype=float)):
        if p.imag < 0:
            continue
        wn = abs(p)
        out.append(Pole(complex(p), float(wn), float(-p.real / wn) if wn else 1.0))
    return sorted(out, key=lambda q: q.wn)


def observer_error_dynamics(scenario, t: float | None = None, *,
                            point: LoopPoint | None = None) -> ct.StateSpace:
    """The observer's error dynamics linearised at the loop's point: with the readings
    and the applied flow held (the plant's trajectory), the error e = (x - x_hat,
    Delta - Delta_hat) obeys e-dot = A_o e with A_o the Jacobian of the observer's update
    with respect to its own states (a ``StateSpace`` with states ``e_x_hat1`` ..., no inputs,
    its states as outputs). For the ESMO its eigenvalues are those of the linear part of (29)
    (:func:`esmo_linear_error_matrix`) when the point is inside the saturation layers."""
    obs = observer_iosystem(scenario)
    if point is None:
        point = operating_point(scenario, t)
    loop = closed_loop(scenario)
    # the observer's inputs at the point: readings from the plant, Q_L from the controller
    outs = closed_loop(scenario, outputs=["x1", "x2", "x3", "Q_L"]
                       + (["u"] if scenario.plant.input == "valve" else []))
    outs._update_params({})
    y = outs._out(point.t, point.x, point.u)
    if scenario.plant.input == "valve":
        P = scenario.pack()[0]
        q = flow_from_voltage(float(y[4]), float(y[2]), P[L.P_PS], P[L.P_QR], P[L.P_UMAX],
                              P[L.P_DPR])
    else:
        q = float(y[3])
    y2 = y[1] if scenario.controller.feed == "true" else 0.0
    u_obs = np.array([y[0], y2, y[2], q])
    np_ = len(plant_rows(scenario))
    xo = point.x[np_:np_ + obs.nstates]
    del loop
    obs._update_params({})
    units = _units(scenario)[np_:np_ + obs.nstates]
    h = _steps(xo, units, _widths(scenario))
    A = _jacobian(lambda z: obs._rhs(point.t, z, u_obs), xo, h)
    names = [f"e_{n}" for n in obs.state_labels]
    return ct.ss(A, np.zeros((len(names), 0)), np.eye(len(names)), np.zeros((len(names), 0)),
                 states=names, outputs=names, inputs=[], name=f"{obs.name}_error")


def esmo_linear_error_matrix(esmo, params) -> np.ndarray:
    """The linear part of the ESMO (29)'s error dynamics, in closed form: inside the saturation
    layers e/(|e| + delta) = e/delta, so with l_1 = L_1/delta_1, l_2 = L_1 L_2/(delta_1
    delta_2), l_3 = L_3/delta_3 and the nominal theta of (5), the error (x_tilde_1, x_tilde_2,
    x_tilde_3, Delta_tilde_1, Delta_tilde_2) obeys (constant Delta)

    .. math::

        \\dot{\\tilde x}_1 = \\tilde x_2 - l_1 \\tilde x_1,\\quad
        \\dot{\\tilde x}_2 = \\theta_1 \\tilde x_3 - \\theta_2 \\tilde x_2 - l_2 \\tilde x_1
        + \\tilde\\Delta_1,\\quad
        \\dot{\\tilde x}_3 = -\\theta_3 \\tilde x_2 - (\\theta_4 + l_3) \\tilde x_3
        + \\tilde\\Delta_2,\\quad
        \\dot{\\tilde\\Delta}_1 = -L_4 l_2 \\tilde x_1,\\quad
        \\dot{\\tilde\\Delta}_2 = -L_5 l_3 \\tilde x_3

    ``params``: the design model's HydraulicParameters (nominal)."""
    th1, th2, th3, th4, _ = params.thetas
    l1 = esmo.L1 / esmo.delta1
    l2 = esmo.L1 * esmo.L2 / (esmo.delta1 * esmo.delta2)
    l3 = esmo.L3 / esmo.delta3
    return np.array([
        [-l1, 1.0, 0.0, 0.0, 0.0],
        [-l2, -th2, th1, 1.0, 0.0],
        [0.0, -th3, -(th4 + l3), 0.0, 1.0],
        [-esmo.L4 * l2, 0.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, -esmo.L5 * l3, 0.0, 0.0],
    ])


def esmo_characteristic_polynomial(esmo, params) -> np.ndarray:
    """Coefficients (highest power first) of det(sI - A) of :func:`esmo_linear_error_matrix`,
    written out: p_1(s) p_3(s) + theta_1 theta_3 s^2 (s + l_1), with the position chain
    p_1(s) = s (s + l_1)(s + theta_2) + l_2 s + L_4 l_2 and the pressure chain
    p_3(s) = s (s + theta_4 + l_3) + L_5 l_3 (the chains couple through theta_1 x_tilde_3 and
    theta_3 x_tilde_2)."""
    th1, th2, th3, th4, _ = params.thetas
    l1 = esmo.L1 / esmo.delta1
    l2 = esmo.L1 * esmo.L2 / (esmo.delta1 * esmo.delta2)
    l3 = esmo.L3 / esmo.delta3
    p1 = np.polyadd(np.polymul([1.0, 0.0], np.polymul([1.0, l1], [1.0, th2])),
                    [l2, esmo.L4 * l2])
    p3 = [1.0, th4 + l3, esmo.L5 * l3]
    return np.polyadd(np.polymul(p1, p3), th1 * th3 * np.array([1.0, l1, 0.0, 0.0]))


__all__ = [
    "DISTURBANCES", "EXOGENOUS", "REFERENCE", "LoopMargins", "LoopPoint", "Pole", "bandwidth",
    "closed_loop", "controller_iosystem", "esmo_characteristic_polynomial",
    "esmo_linear_error_matrix", "exogenous_inputs", "kernel_state", "linearize_loop",
    "loop_margins", "loop_state", "loop_transfer", "observer_error_dynamics",
    "observer_iosystem", "operating_point", "poles_and_damping", "scenario_plant_iosystem",
    "valve_command_iosystem",
]
