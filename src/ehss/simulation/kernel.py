"""The compiled closed-loop simulation kernel.

One fixed-step loop (:func:`run_template`, compiled once per mode) composes the compiled laws
(plant (5), the observer and the controller of the scenario, reached through the dispatch
:mod:`ehss.simulation.dispatch` generates from the registries) over the joint state
X = [plant | observer | controller | plant extras], whose layout the blocks declare
(:mod:`ehss.core.slots`). The same :func:`simulate_into` is called by the single-run API and by
the batch runner (in a ``prange`` over scenarios); its sample-instant step
:func:`control_sample` is what the real-time loop (:mod:`ehss.realtime`) runs on a bench; a
plug-in law runs through a copy of these very functions (:mod:`ehss.simulation.family`).
There is no other copy of the maths.

Two modes
---------
continuous (``I_SAMPLED = 0``)
    The continuous study of Sect. 4: classical RK4 on the joint plant + observer + controller
    state, the control law evaluated at every RK4 stage (the closed loop is one ODE, as in a
    Simulink model of continuous blocks with a fixed-step ode4 solver). Memory for numeric
    derivatives and measured velocity is updated after the first stage of each step, as a
    Simulink Derivative block updates at major time steps; mode 'numeric' holds the
    derivatives of the major step over the step's other stages (``M_HOLD``).
sampled (``I_SAMPLED = 1``)
    Sampled-data control (:func:`control_sample`): every m = T_s/dt steps the measurements
    are sampled (through the bench's sensor chain when configured), the law is evaluated, the
    observer steps once (the semi-implicit ESMO step by default, else forward Euler, what a
    discrete-time integrator on a target computer does), the controller states take a
    forward-Euler step (command filters backward Euler), and the command, after the D/A and
    the computation delay, is held (ZOH) while the plant is integrated by RK4 at dt. The
    Delta_hat_1 rate of the analytic alpha_2-dot (``estimate_rate``) is the one the observer's
    step applies: under forward Euler the injection r_1 it is about to apply; after the
    observer's own discrete step, the rate that step applied over the last period,
    (Delta_hat_1[k] - Delta_hat_1[k-1])/T_s (mem[M_DD1H]; see
    :func:`ehss.observers.esmo.esmo_discrete_step` for why).

Signals depend only on time, so each step evaluates them at t + dt/2 and t + dt only (in one
pass over the signal table, :func:`ehss.signals.eval_signals_pair`) and carries the latter over
to the next step.

Status codes (stats[S_STATUS]): ST_OK, ST_NONFINITE (NaN/Inf), ST_LIMIT (a state beyond its
physical limit), ST_BARRIER (|z_1| >= k_b for a barrier law in 'raise' mode), ST_INTERRUPTED
(a stop request in the workspace's control row, honoured at the next logged sample or within
STOP_POLL + 1 steps, whichever comes first, with a log row at the step it stops).
"""

from __future__ import annotations

import math
from collections import namedtuple
from typing import Any, NamedTuple

import numpy as np

from ehss.controllers import BUILTIN as _CONTROLLERS
from ehss.controllers.base import (
    COMMON_I,
    COMMON_P,
    DERIV,
    FEED,
    FILTER_X,
    TERMS,
    Context,
    Estimates,
    Fed,
)
from ehss.core import layout as L
from ehss.core.jit import as_tuple, inline_law, law, rebind
from ehss.core.slots import codes, region
from ehss.observers import BUILTIN as _OBSERVERS
from ehss.observers.base import COMMON_I as OBS_I
from ehss.observers.base import EST, INJ, ObserverContext, Readings
from ehss.plant.dynamics import lumped_uncertainty, plant_deriv, plant_deriv_call
from ehss.plant.rng import rng_normal_at
from ehss.plant.signal_chain import (
    ACTUATOR_DAC_BITS,
    ACTUATOR_DAC_VMAX,
    ACTUATOR_DAC_VMIN,
    ACTUATOR_MA_PER_V,
    SENSOR_ADC_BITS,
    SENSOR_ADC_VMAX,
    SENSOR_ADC_VMIN,
    SENSOR_HI,
    SENSOR_LO,
    SENSOR_SIZE,
    actuate,
    code_to_current,
    code_to_physical,
    sense,
    transmit,
)
from ehss.plant.valve import flow_from_voltage, voltage_from_flow
from ehss.signals import eval_signals as _eval_signals_call
from ehss.signals import eval_signals_pair as _eval_signals_pair_call
from ehss.simulation import rk4
from ehss.simulation.dispatch import build as _build_dispatch
from ehss.simulation.step import check, state_fault

CI = COMMON_I.at
CP = COMMON_P.at
T = TERMS.at
OI = OBS_I.at

E = EST.at
FX = FILTER_X.at
INJR1 = INJ.at.inj_rate1
NP, NI = L.NP, L.NI  # (module globals: numba passes them to as_tuple as literals)
X_OBS = E.x_hat1  # first row of the observer's estimates
X_CTRL = region("X", "controller")[0]  # the plain RK4 loop integrates the rows before this

#: The built-in laws, dispatched by code: generated source (``DISPATCH.source``, printed by
#: ``ehss.simulation.explain``) compiled into the five functions the loop calls, which a
#: plug-in family replaces by its own (:mod:`ehss.simulation.family`).
DISPATCH = _build_dispatch(_CONTROLLERS, _OBSERVERS)
control_law = DISPATCH.control_law
controller_project = DISPATCH.controller_project
observer_injections = DISPATCH.observer_injections
observer_derivative = DISPATCH.observer_derivative
observer_discrete_step = DISPATCH.observer_discrete_step


class Loop(NamedTuple):
    """What one closed-loop evaluation reads and writes besides the time, the state, the
    signals and the derivative: the loop's parameters and switches, its memory of the last
    control instant and its outputs (a numba named tuple; the kernel builds it once per run
    from its workspace, :func:`loop_of`)."""

    P: Any  #: parameters (an array, or in the continuous loop a tuple, :func:`as_tuple`)
    I: Any  #: switches
    mem: Any  #: memory of the last control instant (``ehss.core.layout.MEM``)
    aux: Any  #: controller terms (``TERMS``)
    inj: Any  #: observer injections (``INJ``)
    io: Any  #: loop outputs (``ehss.core.layout.IO``)




def _closed_loop_rhs(t, X, sv, dX, lp):
    """Evaluate the whole loop at (t, X) with signals ``sv``: measurements, observer
    injections, control law, valve, plant and observer derivatives, for the loop record ``lp``
    (:class:`Loop`).

    Writes dX (all blocks), lp.aux (controller terms), lp.inj (observer injections) and
    lp.io (:data:`ehss.core.layout.IO`: q_cmd, q_applied, u, v_measured, q_observer) and returns
    nothing. For 'flow' input the valve voltage u is not needed by the loop and is left to
    :func:`write_log`.

    dX is not cleared: each configured block writes every entry it owns on every call, and the
    entries of absent blocks must be zero on entry (the kernel zeroes its workspace once).
    """
    P = lp.P
    I = lp.I
    mem = lp.mem
    inj = lp.inj
    io = lp.io
    x1 = X[L.X_X1]
    x2 = X[L.X_X2]
    x3 = X[L.X_X3]
    if I[L.I_SENSORS] == 1:  # readings taken by the kernel at the sample instant
        y1 = mem[L.M_Y1]
        y3 = mem[L.M_Y3]
    else:
        y1 = x1
        y3 = x3
    h = t - mem[L.M_T]
    valid = mem[L.M_N] > 0.5 and h > 0.0
    vm = 0.0
    feed = I[CI.feed]
    if valid and feed != FEED.true:  # velocity by differentiating x1
        vraw = (y1 - mem[L.M_X1]) / h
        tau = P[CP.velocity_tau]
        if tau > 0.0:
            vm = mem[L.M_V] + (h / (tau + h)) * (vraw - mem[L.M_V])
        else:
            vm = vraw
    y2 = x2 if feed == FEED.true else vm
    obs = I[OI.kind]
    o = ObserverContext(X, Readings(y1, y2, y3), P, I, inj)
    observer_injections(obs, o)
    if feed == FEED.true:
        fed = Fed(x1, x2, x3)
    elif feed == FEED.observer:
        fed = Fed(X[E.x_hat1], X[E.x_hat2], X[E.x_hat3])
    else:
        fed = Fed(y1, vm, y3)
    d1h = 0.0
    d2h = 0.0
    dd1h = 0.0
    if I[CI.use_estimates] == 1:
        d1h = X[E.Delta_hat1]
        d2h = X[E.Delta_hat2]
        if I[CI.estimate_rate] == 1:
            # Delta_hat_1-dot of (29): the injection r_1 at (t, X), unless the observer steps by
            # its own discrete step (sampled mode), whose rate is the one it applied
            # (see control_sample)
            dd1h = mem[L.M_DD1H] if mem[L.M_STEPPED] > 0.5 else inj[INJR1]
    ctx = Context(fed, Estimates(d1h, d2h, dd1h), sv, X, dX, P, I, mem, h, valid, lp.aux)
    Q = control_law(I[CI.kind], ctx)
    ps = P[L.P_PS]
    qr = P[L.P_QR]
    umax = P[L.P_UMAX]
    dpr = P[L.P_DPR]
    if I[L.I_VALVE] == 1:
        u = voltage_from_flow(Q, y3, ps, qr, umax, dpr)  # (4) on the measured p_L
        Qo = flow_from_voltage(u, y3, ps, qr, umax, dpr)  # what the observer believes
    else:
        Qo = Q
        u = 0.0  # not used by a 'flow' plant; write_log computes (4) for the record
    Qa = plant_deriv(X, Q, u, sv, P, I, dX)  # (3) on the true pressures
    if obs != 0:
        observer_derivative(obs, o, Qo, dX)
    io[L.IO_Q_CMD] = Q
    io[L.IO_Q_APPLIED] = Qa
    io[L.IO_U] = u
    io[L.IO_V_MEASURED] = vm
    io[L.IO_Q_OBSERVER] = Qo


@inline_law
def loop_of(P, I, W):
    """The :class:`Loop` record over the kernel workspace ``W`` (:data:`WS`)."""
    return Loop(P, I, W[WS.mem], W[WS.aux], W[WS.inj], W[WS.io])


@law
def sample_sensors(X, P, I, mem, stats, n_sample):
    """Take the sampled readings of x1 and p_L = p1 - p2 through the bench sensor chain
    (:func:`ehss.plant.signal_chain.sense`) into mem[M_Y1], mem[M_Y3]. A flagged reading (wire
    break, over-range) is not scaled: the last good value is kept and the fault counted."""
    x1, p1, p2, n1, n2, n3 = sensor_inputs(X, P, I, n_sample)
    r1, s1 = _sense(x1, P, L.P_SENS_X, n1)
    r2, s2 = _sense(p1, P, L.P_SENS_P1, n2)
    r3, s3 = _sense(p2, P, L.P_SENS_P2, n3)
    first = mem[L.M_N] < 0.5
    if s1 == 0:
        mem[L.M_Y1] = r1
    elif first:
        mem[L.M_Y1] = x1
        stats[L.S_NFAULT] += 1.0
    else:
        stats[L.S_NFAULT] += 1.0
    if s2 == 0 and s3 == 0:
        mem[L.M_Y3] = r2 - r3
    elif first:
        mem[L.M_Y3] = X[L.X_X3]
        stats[L.S_NFAULT] += 1.0
    else:
        stats[L.S_NFAULT] += 1.0


@inline_law
def sensor_inputs(X, P, I, n_sample):
    """What the three transmitters see at sample ``n_sample``: (x1, p1, p2) and their noise
    samples (the load-pressure model has no chamber pressures: p_L is split symmetrically)."""
    x1 = X[L.X_X1]
    if I[L.I_PLANT] == L.PLANT_TWO_CHAMBER:
        p1 = X[L.X_P1]
        p2 = X[L.X_P2]
    else:
        p1 = 0.5 * (P[L.P_PS] + X[L.X_X3])
        p2 = 0.5 * (P[L.P_PS] - X[L.X_X3])
    n1 = rng_normal_at(np.uint64(I[L.I_KEY_X]), np.uint64(n_sample))
    n2 = rng_normal_at(np.uint64(I[L.I_KEY_P1]), np.uint64(n_sample))
    n3 = rng_normal_at(np.uint64(I[L.I_KEY_P2]), np.uint64(n_sample))
    return x1, p1, p2, n1, n2, n3


@law
def transmit_sensors(X, P, I, n_sample, out):
    """The raw side of :func:`sample_sensors` (what a bench puts on the wire): for the
    displacement, p1 and p2 transmitters in turn (channel c of :data:`ehss.core.layout.CH`),
    out[NWIRE c + WIRE.code] = A/D code, out[NWIRE c + WIRE.status] = loop status,
    out[NWIRE c + WIRE.current] = loop current [mA] (:func:`ehss.plant.signal_chain.transmit`),
    the same inputs and noise samples as :func:`sample_sensors` at sample ``n_sample``."""
    x1, p1, p2, n1, n2, n3 = sensor_inputs(X, P, I, n_sample)
    for c in range(L.NCH):
        v = x1 if c == L.CH_X else (p1 if c == L.CH_P1 else p2)
        n = n1 if c == L.CH_X else (n2 if c == L.CH_P1 else n3)
        o = _sensor_slots(c)
        code, st, cur = transmit(v, P[o : o + SENSOR_SIZE], n)
        out[NWIRE * c + WIRE.code] = code
        out[NWIRE * c + WIRE.status] = st
        out[NWIRE * c + WIRE.current] = cur


#: One transmitter's entries in the output of :func:`transmit_sensors` (NWIRE per channel).
WIRE = codes("wire", ("code", "status", "current"))
NWIRE = len(WIRE)


@inline_law
def _sensor_slots(c):
    """The first P slot of channel c's sensor (:data:`ehss.plant.signal_chain.SENSOR_SLOTS`)."""
    return L.P_SENS_X if c == L.CH_X else (L.P_SENS_P1 if c == L.CH_P1 else L.P_SENS_P2)


@inline_law
def _code_to_physical(code, P, o):
    return code_to_physical(code, P[o + SENSOR_LO], P[o + SENSOR_HI], P[o + SENSOR_ADC_VMIN],
                            P[o + SENSOR_ADC_VMAX], P[o + SENSOR_ADC_BITS])


@law
def readings_from_codes(codes, P, out):
    """The real-time side: A/D codes of the displacement, p1 and p2 transmitters (codes[c] for
    the channels c of :data:`ehss.core.layout.CH`) -> the readings vector
    (:data:`ehss.core.layout.RD`):
    out[RD_X1] = x1 [m], out[RD_P_L] = p_L = p1 - p2 [Pa] with the nominal scaling
    (:func:`ehss.plant.signal_chain.code_to_physical`), out[RD_I_X + c] = the loop currents
    [mA] the codes stand for. Bit-identical to the readings :func:`sample_sensors` takes."""
    for c in range(L.NCH):
        o = _sensor_slots(c)
        out[L.RD_I_X + c] = code_to_current(codes[c], P[o + SENSOR_ADC_VMIN],
                                            P[o + SENSOR_ADC_VMAX], P[o + SENSOR_ADC_BITS])
    out[L.RD_X1] = _code_to_physical(codes[L.CH_X], P, L.P_SENS_X)
    out[L.RD_P_L] = (_code_to_physical(codes[L.CH_P1], P, L.P_SENS_P1)
                     - _code_to_physical(codes[L.CH_P2], P, L.P_SENS_P2))


@inline_law
def _sense(value, P, o, noise):
    return sense(value, P[o : o + SENSOR_SIZE], noise)


@inline_law
def apply_actuator(u, P, I):
    """The commanded voltage as the D/A delivers it (clamp and 12-bit quantisation)."""
    if I[L.I_ACTUATOR] == 1:
        o = L.P_ACT
        ua, _ = actuate(u, P[o + ACTUATOR_DAC_VMIN], P[o + ACTUATOR_DAC_VMAX],
                        P[o + ACTUATOR_DAC_BITS], P[o + ACTUATOR_MA_PER_V])
        return ua
    return u


# The continuous loop inlines the signal evaluation of its RK4 stages (the same function,
# compiled in place); everything else (the start, the sample instants, the plant-only step)
# calls the one compiled copy of ehss.signals, so no other loop compiles its own.
eval_signals_pair = inline_law(_eval_signals_pair_call.py_func)

closed_loop_rhs = inline_law(_closed_loop_rhs)
"""The closed loop, inlined (numba IR) into the kernel's single RK4 stage site."""
closed_loop_rhs_call = law(_closed_loop_rhs)
"""The same function compiled as a callable (sample instants, initialisation, real-time use)."""


@inline_law
def command_filter_backward_euler(X, xf, dxf, alpha, T, P):
    """One backward-Euler step of alpha_c'' = w^2 (alpha - alpha_c) - 2 zeta w alpha_c' (the
    filter's value in row xf of X, its rate in row dxf)."""
    w = P[CP.filter_omega]
    z = P[CP.filter_zeta]
    a = X[xf]
    d = (X[dxf] + T * w * w * (alpha - a)) / (1.0 + 2.0 * z * w * T + w * w * T * T)
    X[xf] = a + T * d
    X[dxf] = d


@inline_law
def command_filter_exact(X, xf, dxf, alpha, rate, T, P):
    """The exact step over T of alpha_c'' = w^2 (alpha - alpha_c) - 2 zeta w alpha_c' (value
    in row xf of X, rate in row dxf) for the input ramp alpha(t_k + s) = alpha + rate s:
    ramp-invariant, so stable for any w T and, with ``rate`` the backward difference of the
    last two samples, without backward Euler's extra period of lag (its O(T) error).

    In the error coordinates eps = alpha_c - alpha(t) + 2 zeta rate/w, f = alpha_c' - rate
    the filter is homogeneous, [eps, f]' = A [eps, f] with A = [[0, 1], [-w^2, -2 zeta w]],
    so one step is [eps, f](T) = e^{A T} [eps, f](0), e^{A T} = e^{mu T} (C I + S (A - mu I)),
    mu = -zeta w, nu^2 = w^2 (zeta^2 - 1): C = cosh(nu T), S = sinh(nu T)/nu (nu real; as
    e^{(mu +- nu) T} halves, without overflow), cos and sin/|nu| (nu imaginary), 1 and T
    (critical damping)."""
    w = P[CP.filter_omega]
    z = P[CP.filter_zeta]
    mu = -z * w
    nu2 = w * w * (z * z - 1.0)
    if nu2 * T * T > 1e-16:
        nu = math.sqrt(nu2)
        ep = math.exp((mu + nu) * T)
        em = math.exp((mu - nu) * T)
        c = 0.5 * (ep + em)
        sn = 0.5 * (ep - em) / nu
    elif nu2 * T * T < -1e-16:
        nu = math.sqrt(-nu2)
        g = math.exp(mu * T)
        c = g * math.cos(nu * T)
        sn = g * math.sin(nu * T) / nu
    else:
        g = math.exp(mu * T)
        c = g
        sn = g * T
    e0 = X[xf] - alpha + 2.0 * z * rate / w
    f0 = X[dxf] - rate
    e1 = c * e0 + sn * (z * w * e0 + f0)
    f1 = c * f0 + sn * (-w * w * e0 - z * w * f0)
    X[xf] = alpha + rate * T - 2.0 * z * rate / w + e1
    X[dxf] = rate + f1


@inline_law
def remember(mem, t, aux, x1, io):
    """What the numeric derivatives and the velocity difference need from a control instant
    (continuous mode: each major step; sampled mode: each sample), in one place. Sets
    ``M_HOLD``: until :func:`release` the law of mode 'numeric' uses the alpha-dots of this
    instant (the RK4 stages of the step it starts)."""
    mem[L.M_T] = t
    mem[L.M_A1] = aux[T.alpha1]
    mem[L.M_A2] = aux[T.alpha2]
    mem[L.M_DA1] = aux[T.dalpha1]
    mem[L.M_DA2] = aux[T.dalpha2]
    mem[L.M_HOLD] = 1.0
    mem[L.M_X1] = x1
    mem[L.M_V] = io[L.IO_V_MEASURED]
    mem[L.M_N] += 1.0


@inline_law
def release(mem):
    """End the hold :func:`remember` set: the next law evaluation is a control instant."""
    mem[L.M_HOLD] = 0.0


@law
def control_sample(t, X, sv, dXs, lp):
    """One instant of the sampled-data controller (``lp``: the :class:`Loop` record, ``dXs`` a
    scratch derivative): evaluate observer injections and the law on the sampled
    measurements, remember what the numeric derivatives and the velocity difference need,
    queue the command (through the D/A when configured) in mem[M_QP], mem[M_UP], and take one
    step of length T_s of the observer (forward Euler, or the semi-implicit ESMO step of
    :func:`ehss.observers.esmo.esmo_discrete_step` when I[I_OBS_DISC] = 1) and of the
    controller states (forward Euler; the command filters of mode 'filter' by backward Euler).
    After the observer's own discrete step, its applied Delta_hat_1 rate
    (Delta_hat_1[k+1] - Delta_hat_1[k])/T_s goes to mem[M_DD1H], and the law reads it at the
    next instant in place of the explicit r_1 (:func:`_closed_loop_rhs`).

    The kernel calls it every T_s in sampled mode and :mod:`ehss.realtime` calls it on a bench;
    with ``I[I_SENSORS] = 1`` the readings are mem[M_Y1] (x1 [m]) and mem[M_Y3] (p_L [Pa]).
    """
    P = lp.P
    I = lp.I
    mem = lp.mem
    aux = lp.aux
    inj = lp.inj
    io = lp.io
    release(mem)  # a control instant: mode 'numeric' differences afresh
    closed_loop_rhs_call(t, X, sv, dXs, lp)
    if I[L.I_VALVE] == 0:  # 'flow' input: record the voltage (4) of the held command
        y3 = mem[L.M_Y3] if I[L.I_SENSORS] == 1 else X[L.X_X3]
        io[L.IO_U] = voltage_from_flow(io[L.IO_Q_CMD], y3, P[L.P_PS], P[L.P_QR], P[L.P_UMAX],
                                     P[L.P_DPR])
    # the last instant's virtual controls (before remember() overwrites them) and whether
    # there was one: the ramp of the exact command-filter step
    a1_last = mem[L.M_A1]
    a2_last = mem[L.M_A2]
    had_last = mem[L.M_N] > 0.5
    remember(mem, t, aux, mem[L.M_Y1] if I[L.I_SENSORS] == 1 else X[L.X_X1], io)
    mem[L.M_QP] = io[L.IO_Q_CMD]
    mem[L.M_UP] = apply_actuator(io[L.IO_U], P, I)
    ts = P[L.P_TS]
    nsub = max(I[L.I_OBS_SUB], 1)  # observer sub-steps of T_s/nsub each
    hs = ts / nsub
    first = X_OBS
    y1 = mem[L.M_Y1] if I[L.I_SENSORS] == 1 else X[L.X_X1]
    y2 = X[L.X_X2] if I[CI.feed] == FEED.true else io[L.IO_V_MEASURED]
    y3 = mem[L.M_Y3] if I[L.I_SENSORS] == 1 else X[L.X_X3]
    o = ObserverContext(X, Readings(y1, y2, y3), P, I, inj)
    if I[L.I_OBS_DISC] == 1:
        # the observer's own discrete step on the same readings (the semi-implicit ESMO (29));
        # the controller states by forward Euler
        d1_old = X[E.Delta_hat1]
        if observer_discrete_step(I[OI.kind], o, io[L.IO_Q_OBSERVER], hs):
            for _ in range(nsub - 1):
                observer_discrete_step(I[OI.kind], o, io[L.IO_Q_OBSERVER], hs)
            first = X_CTRL
            # the law's Delta_hat_1 rate from the next instant on: the one this step applied
            # (its backward difference; for the semi-implicit ESMO L_4 v_2 of the implicit
            # injection, not the explicit r_1 the loop evaluated above)
            mem[L.M_DD1H] = (X[E.Delta_hat1] - d1_old) / ts
            mem[L.M_STEPPED] = 1.0
    filt = I[CI.derivative] == DERIV.filter
    for i in range(first, L.X_PLANT_EXTRA):  # forward Euler of observer + controller states
        if i < FX.alpha1_c or i > FX.dalpha2_c or not filt:
            X[i] += (hs if i < X_CTRL else ts) * dXs[i]
    if first == X_OBS and nsub > 1 and I[OI.kind] != 0:
        # the observer's remaining forward-Euler sub-steps: its injections and derivative
        # afresh at each (the controller rows of dXs were used above)
        for _ in range(nsub - 1):
            observer_injections(I[OI.kind], o)
            observer_derivative(I[OI.kind], o, io[L.IO_Q_OBSERVER], dXs)
            for i in range(X_OBS, X_CTRL):
                X[i] += hs * dXs[i]
    controller_project(I[CI.kind], X, P, I)
    if filt:
        # the command filters by backward Euler: stable for any omega_f T_s (forward Euler is
        # unstable once omega_f T_s > 2 zeta_f, e.g. the default 1e4 rad/s at 1 ms)
        if I[L.I_FILT_DISC] == 1:
            # exact for the ramp through the last two instants (SimSettings.filter_discretisation)
            r1 = (aux[T.alpha1] - a1_last) / ts if had_last else 0.0
            r2 = (aux[T.alpha2] - a2_last) / ts if had_last else 0.0
            command_filter_exact(X, FX.alpha1_c, FX.dalpha1_c, aux[T.alpha1], r1, ts, P)
            command_filter_exact(X, FX.alpha2_c, FX.dalpha2_c, aux[T.alpha2], r2, ts, P)
        else:
            command_filter_backward_euler(X, FX.alpha1_c, FX.dalpha1_c, aux[T.alpha1], ts, P)
            command_filter_backward_euler(X, FX.alpha2_c, FX.dalpha2_c, aux[T.alpha2], ts, P)


#: The plant-only step's storage (:func:`plant_step`): the joint state X, the stage input Xt,
#: the stage derivatives k1..k4, the held command (Qh [m^3/s], uh [V]), the signals at
#: t + dt/2 (svh) and t + dt (sv1), P and I.
PlantStep = namedtuple("PlantStep", ("X", "Xt", "k1", "k2", "k3", "k4", "Qh", "uh", "svh",
                                     "sv1", "P", "I"))

#: What a simulated bench integrates between two sample instants (:func:`bench_advance`): from
#: global step k0 (time t0 + k0 dt), m steps, the held command (q_old [m^3/s], u_old [V]) for
#: the first ``delay`` of them and (q_new, u_new) after them.
BenchSpan = namedtuple("BenchSpan", ("t0", "k0", "m", "delay", "q_old", "u_old", "q_new",
                                     "u_new"))


@inline_law
def _plant_stage(c, s, t, dt):
    """Stage s of :func:`plant_step` (:func:`ehss.simulation.rk4.step`): the plant rows of
    X + h k_s, then the plant derivative under the held command into k_{s+1}."""
    kp = c.k1 if s == 1 else (c.k2 if s == 2 else c.k3)
    ks = c.k2 if s == 1 else (c.k3 if s == 2 else c.k4)
    h = rk4.stage_offset(s, dt)
    for i in range(X_OBS):
        c.Xt[i] = rk4.stage_input(c.X[i], h, kp[i])
    for i in range(L.X_PLANT_EXTRA, L.NX):
        c.Xt[i] = rk4.stage_input(c.X[i], h, kp[i])
    plant_deriv(c.Xt, c.Qh, c.uh, c.svh if s < 3 else c.sv1, c.P, c.I, ks)


@inline_law
def _plant_update(c, dt):
    for i in range(X_OBS):
        c.X[i] += rk4.increment(dt, c.k1[i], c.k2[i], c.k3[i], c.k4[i])
    for i in range(L.X_PLANT_EXTRA, L.NX):
        c.X[i] += rk4.increment(dt, c.k1[i], c.k2[i], c.k3[i], c.k4[i])


@law
def plant_step(c, dt):
    """One RK4 step (:func:`ehss.simulation.rk4.step`) of the plant states alone under the
    held command of ``c`` (a :data:`PlantStep`); c.k1 must hold the plant derivative at the
    start of the step, c.svh/c.sv1 the signals at t + dt/2 and t + dt. Observer and controller
    states are left as they are."""
    for i in range(L.NX):
        c.Xt[i] = c.X[i]
    rk4.step(_plant_stage, rk4.no_major, _plant_update, c, 0.0, dt, 1, (False,))


@law
def advance_plant(S, t, X, Qh, uh, P, I, W):
    """The plant-only step of sampled mode and of :class:`ehss.realtime.SimulatedBench` (one
    compiled function both call): the signals at t + dt/2 and t + dt (into W[WS.svh],
    W[WS.sv1]), then :func:`plant_step` of P[P_DT] under the held command (Qh [m^3/s],
    uh [V]); W[WS.k1] holds the plant derivative at t."""
    dt = P[L.P_DT]
    svh = W[WS.svh]
    sv1 = W[WS.sv1]
    _eval_signals_pair_call(S, t + rk4.stage_offset(1, dt), t + rk4.stage_offset(3, dt), svh,
                            sv1)
    plant_step(PlantStep(X, W[WS.xt], W[WS.k1], W[WS.k2], W[WS.k3], W[WS.k4], Qh, uh, svh, sv1,
                         P, I), dt)


@law
def bench_advance(S, X, P, I, W, span):
    """A simulated bench's plant between two sample instants, as the sampled loop of
    :func:`run_template` integrates it: ``span`` (a :data:`BenchSpan`, passed from Python as
    a plain tuple in its field order: see :func:`ehss.realtime.tick.tick_setup` for why) RK4
    steps of P[P_DT];
    the signals carried over in W[WS.sv0] (at step 0 the caller evaluates them at t0). Returns
    0, or ST_NONFINITE / ST_LIMIT when the plant state became non-finite or left its limits
    (:func:`ehss.simulation.step.state_fault`; the bench keeps integrating, it reports it)."""
    span = BenchSpan(*span)
    dt = P[L.P_DT]
    sv0 = W[WS.sv0]
    sv1 = W[WS.sv1]
    k1 = W[WS.k1]
    Qh = span.q_old
    uh = span.u_old
    for j in range(span.m):
        if j == span.delay:
            Qh = span.q_new
            uh = span.u_new
        t = span.t0 + (span.k0 + j) * dt
        plant_deriv_call(X, Qh, uh, sv0, P, I, k1)
        advance_plant(S, t, X, Qh, uh, P, I, W)
        for i in range(L.NSV):
            sv0[i] = sv1[i]
    return state_fault(X, X_OBS, P)


#: The loop's vectors besides X, P and I that a log row reads (:func:`write_log`): the signals
#: at the row's time, the memory, the controller's terms, the observer's injections and the
#: I/O block.
LoopVectors = namedtuple("LoopVectors", ("sv", "mem", "aux", "inj", "io"))


@law
def write_log(row, t, X, v, d1, d2, P, I):
    """One log row at t: the simulator's columns (:data:`ehss.core.layout.LOG_CORE`; d1, d2 the
    lumped uncertainties), then the controller's and observer's logged terms and states from the
    sources the scenario chose (``I[I_LOGMAP + i]``, see
    :func:`ehss.simulation.logtable.sources`); ``v`` the :data:`LoopVectors` it reads.

    A function of its own (not inlined): it runs at the log rate only, and every loop (the two
    modes, the lane kernel) calls this one compiled copy instead of compiling its own."""
    sv = v.sv
    io = v.io
    row[L.L_T] = t
    row[L.L_YD] = sv[L.SV_YD]
    row[L.L_DYD] = sv[L.SV_DYD]
    row[L.L_X1] = X[L.X_X1]
    row[L.L_X2] = X[L.X_X2]
    row[L.L_X3] = X[L.X_X3]
    row[L.L_XH1] = X[E.x_hat1]
    row[L.L_XH2] = X[E.x_hat2]
    row[L.L_XH3] = X[E.x_hat3]
    row[L.L_DH1] = X[E.Delta_hat1]
    row[L.L_DH2] = X[E.Delta_hat2]
    row[L.L_D1] = d1
    row[L.L_D2] = d2
    row[L.L_QL] = io[L.IO_Q_APPLIED]
    if I[L.I_VALVE] == 1 or I[L.I_SAMPLED] == 1:
        row[L.L_U] = io[L.IO_U]
    else:  # continuous 'flow' input: the voltage (4) that would demand this flow
        row[L.L_U] = voltage_from_flow(
            io[L.IO_Q_APPLIED], X[L.X_X3], P[L.P_PS], P[L.P_QR], P[L.P_UMAX], P[L.P_DPR]
        )
    if I[L.I_SENSORS] == 1:  # the last sampled readings (what the paper's metrics use)
        row[L.L_Y1M] = v.mem[L.M_Y1]
        row[L.L_Y3M] = v.mem[L.M_Y3]
    else:
        row[L.L_Y1M] = X[L.X_X1]
        row[L.L_Y3M] = X[L.X_X3]
    for i in range(L.NLC):
        code = I[L.I_LOGMAP + i]
        if code < 0:
            row[L.NL_CORE + i] = 0.0
            continue
        o = code % L.LOG_SRC
        vec = code // L.LOG_SRC
        if vec == L.LOG_A:
            row[L.NL_CORE + i] = v.aux[o]
        elif vec == L.LOG_O:
            row[L.NL_CORE + i] = v.inj[o]
        else:
            row[L.NL_CORE + i] = X[o]


@law
def init_command_filters(t0, X, S, P, I, W):
    """Start the command filters (mode 'filter') at the analytic alpha, alpha-dot of t0."""
    if I[CI.derivative] != DERIV.filter:
        return
    sv = W[WS.sv0]
    mem = W[WS.mem]
    aux = W[WS.aux]
    for i in range(W.shape[1]):
        mem[i] = 0.0
    mem[L.M_Y1] = X[L.X_X1]  # the readings a bench would give at t0
    mem[L.M_Y3] = X[L.X_X3]
    _eval_signals_call(S, t0, sv, W[WS.tmp])
    I[CI.derivative] = DERIV.analytic
    closed_loop_rhs_call(t0, X, sv, W[WS.dxs], loop_of(P, I, W))
    I[CI.derivative] = DERIV.filter
    X[FX.alpha1_c] = aux[T.alpha1]
    X[FX.dalpha1_c] = aux[T.dalpha1]
    X[FX.alpha2_c] = aux[T.alpha2]
    X[FX.dalpha2_c] = aux[T.dalpha2]


#: Rows of the kernel workspace, by name: one assignment for the kernel, the lane kernel's
#: start-up (:func:`init_command_filters`) and the real-time loop.
WS = codes("workspace", ("sv0", "svh", "sv1", "tmp", "mem", "k1", "k2", "k3", "k4", "xt", "aux",
                         "svc", "inj", "io", "dxs", "ctl"))
#: The loop also looks for a stop request every STOP_POLL + 1 steps (a few ms of work), so a
#: sparse log (log_rate = 0.1 Hz: one sample per 1e7 steps at dt = 1 us) does not delay it.
STOP_POLL = 4095
# ctl: W[WS.ctl, 0] != 0 asks a running loop to stop at its next logged sample or poll (an
# interrupt: ehss.simulation.simulator sets it from the main thread); the loop never clears it.
NW = len(WS)
WCOLS = max(L.NX, L.NSV, L.NM, L.NA, L.NO, L.NIO)  # the workspace's width


def workspace() -> np.ndarray:
    """Scratch memory for :func:`simulate_into` (the kernel itself never allocates)."""
    return np.zeros((NW, WCOLS))


@inline_law
def _stage_input(Xt, X, h, k, full, front):
    """Xt = X + h k (:func:`ehss.simulation.rk4.stage_input`) over the plant and observer
    blocks (a fixed loop bound: LLVM unrolls and vectorises it), or, when ``full`` (I[I_NXA]),
    over the rows the scenario's blocks use: [0, ``front``) (I[I_LIVE_FRONT]) and the plant's
    extra rows [X_PLANT_EXTRA, ``full``) when it has them (the rows between, the unused
    capacity of the component regions, have k = 0: they are not touched, and Xt holds their
    value from the start of the run)."""
    if full:
        for i in range(front):
            Xt[i] = rk4.stage_input(X[i], h, k[i])
        for i in range(L.X_PLANT_EXTRA, full):
            Xt[i] = rk4.stage_input(X[i], h, k[i])
    else:
        for i in range(X_CTRL):
            Xt[i] = rk4.stage_input(X[i], h, k[i])


@inline_law
def _rk4_update(X, dt, k1, k2, k3, k4, full, front):
    """X += the RK4 increment over the rows of :func:`_stage_input`."""
    if full:
        for i in range(front):
            X[i] += rk4.increment(dt, k1[i], k2[i], k3[i], k4[i])
        for i in range(L.X_PLANT_EXTRA, full):
            X[i] += rk4.increment(dt, k1[i], k2[i], k3[i], k4[i])
    else:
        for i in range(X_CTRL):
            X[i] += rk4.increment(dt, k1[i], k2[i], k3[i], k4[i])


#: The continuous loop's storage and settings, as :func:`ehss.simulation.rk4.step` hands them
#: to its stage functions (:func:`_loop_stage`, :func:`_loop_major`, :func:`_loop_update`):
#: the signal table S, the state X, the stage input Xt, the stage derivatives k1..k4, the
#: signals at t, t + dt/2, t + dt, the parameter and switch vectors (P, I), the closed loop's
#: :class:`Loop` record (over the tuples of P and I, what the inlined loop reads: see
#: :func:`ehss.core.jit.as_tuple`; the memory, terms, injections and I/O block), how many rows
#: of X are integrated beyond the plain loop's (``full``: 0, or I[I_NXA]; ``front``:
#: I[I_LIVE_FRONT], :func:`_stage_input`), the log, the workspace (its stop request), the step
#: count, the log interval.
ContinuousLoop = namedtuple("ContinuousLoop", (
    "S", "X", "Xt", "k1", "k2", "k3", "k4", "sv0", "svh", "sv1", "P", "I", "lp", "full", "front",
    "log", "W", "n", "every"))


@inline_law
def _loop_stage(c, s, t, dt):
    """Stage s of the continuous loop: its input (X at stage 0, X + h k_s after it, the signals
    at t + dt/2 and t + dt evaluated before stage 1) and the closed loop (one call site, so it
    is inlined once) into k_{s+1}."""
    Xs = c.Xt
    svs = c.svh
    ks = c.k2
    if s == 0:
        Xs = c.X
        svs = c.sv0
        ks = c.k1
    elif s == 1:
        eval_signals_pair(c.S, t + rk4.stage_offset(1, dt), t + rk4.stage_offset(3, dt), c.svh,
                          c.sv1)
        _stage_input(c.Xt, c.X, rk4.stage_offset(1, dt), c.k1, c.full, c.front)
    elif s == 2:
        _stage_input(c.Xt, c.X, rk4.stage_offset(2, dt), c.k2, c.full, c.front)
        ks = c.k3
    else:
        _stage_input(c.Xt, c.X, rk4.stage_offset(3, dt), c.k3, c.full, c.front)
        svs = c.sv1
        ks = c.k4
    closed_loop_rhs(rk4.stage_time(s, t, dt), Xs, svs, ks, c.lp)


@inline_law
def _loop_major(c, t, m):
    """After the first stage of step k: the log row (every I[I_LOG_EVERY] steps and at the
    last), the stop request, then what numeric derivatives and the measured velocity need from
    this major step (:func:`remember`). ``m`` = (end the run, stop requested, k, step of the
    next log row, rows logged)."""
    _end, stop, k, next_log, nlog = m
    if k == next_log or k == c.n:
        next_log += c.every
        if nlog < c.log.shape[0]:
            lp = c.lp
            d1, d2 = lumped_uncertainty(c.X, c.k1, lp.io[L.IO_Q_APPLIED], c.P)
            write_log(c.log[nlog], t, c.X, LoopVectors(c.sv0, lp.mem, lp.aux, lp.inj, lp.io), d1,
                      d2, c.P, c.I)
            nlog += 1
        stop = c.W[WS.ctl, 0] != 0.0
    end = k == c.n or stop
    if not end:
        remember(c.lp.mem, t, c.lp.aux, c.X[L.X_X1], c.lp.io)
    return end, stop, k, next_log, nlog


@inline_law
def _loop_update(c, dt):
    _rk4_update(c.X, dt, c.k1, c.k2, c.k3, c.k4, c.full, c.front)


#: What a compiled copy of :func:`run_template` runs: SAMPLED_MODE = 0 the continuous loop,
#: 1 the sampled-data loop (a constant of each copy, so numba prunes the other branch and a
#: continuous run does not compile the sample-instant machinery, nor a sampled one the inlined
#: closed loop).
SAMPLED_MODE = 0


@law
def run_template(t0, X, S, P, I, log, stats, W):
    """Run one scenario from state X at t0 for I[I_NSTEPS] steps of P[P_DT] (the template of
    :data:`simulate_continuous` and :data:`simulate_sampled`; :func:`simulate_into` picks one).

    X is advanced in place (on a failure it holds the offending state); ``log`` (n_log x NL)
    receives one row every I[I_LOG_EVERY] steps, the last at the final time; ``stats`` (NS)
    receives the status, the failing step, the violation counters and the number of rows logged;
    ``W`` is the scratch workspace from :func:`workspace`.

    Compiled without numba's reference-counting runtime (``_nrt=False``): the loop passes
    arrays between inlined laws on every RK4 stage, and the atomic reference counts numba would
    otherwise emit cost ten times the arithmetic. Nothing in it allocates.
    """
    dt = P[L.P_DT]
    n = I[L.I_NSTEPS]
    every = I[L.I_LOG_EVERY]
    m = I[L.I_M]
    nlog_max = log.shape[0]
    for i in range(L.NS):
        stats[i] = 0.0
    stats[L.S_FIRSTVIOL] = -1.0

    nxa = I[L.I_NXA]
    full = nxa if nxa > X_CTRL else 0  # (0: the plain loop's fixed rows)
    front = I[L.I_LIVE_FRONT]
    for r in range(WS.ctl):  # (not the control row: a stop request may already be there)
        for c in range(W.shape[1]):
            W[r, c] = 0.0
    sv0 = W[WS.sv0]
    svh = W[WS.svh]
    sv1 = W[WS.sv1]
    tmp = W[WS.tmp]
    mem = W[WS.mem]
    k1 = W[WS.k1]
    k2 = W[WS.k2]
    k3 = W[WS.k3]
    k4 = W[WS.k4]
    Xt = W[WS.xt]
    aux = W[WS.aux]
    svc = W[WS.svc]
    inj = W[WS.inj]
    io = W[WS.io]
    dXs = W[WS.dxs]
    if full:  # the rows _stage_input leaves out keep their value in the stage input
        for i in range(L.NX):
            Xt[i] = X[i]
    _eval_signals_call(S, t0, sv0, tmp)
    if SAMPLED_MODE == 0:  # (the sampled loop passes the arrays to functions it calls)
        # see ehss.core.jit.as_tuple: parameter reads hoisted out of the loop
        lp = Loop(as_tuple(P, NP), as_tuple(I, NI), mem, aux, inj, io)
        c = ContinuousLoop(S, X, Xt, k1, k2, k3, k4, sv0, svh, sv1, P, I, lp, full, front, log,
                           W, n, every)
    else:
        lp = Loop(P, I, mem, aux, inj, io)
    nlog = 0
    Qh = 0.0
    uh = 0.0
    status = L.ST_OK
    k = 0
    j = 0  # steps since the last control instant (sampled mode)
    n_sample = 0  # control instants taken
    next_log = 0  # step of the next log row (no integer division in the loop)
    stop = False  # a stop request seen (checked at each logged sample)
    while True:
        t = t0 + k * dt
        if (k & STOP_POLL) == 0 and W[WS.ctl, 0] != 0.0:
            next_log = k  # a stop request between two logged samples: log this step, stop
        if SAMPLED_MODE == 1:
            if j == m:
                j = 0
                if I[L.I_DELAY] == m:  # a delay of one whole period: the previous instant's
                    Qh = mem[L.M_QP]  # command reaches the valve now, before the next one is
                    uh = mem[L.M_UP]  # computed (j never equals m below)
            if j == 0:
                if I[L.I_SENSORS] == 1:
                    sample_sensors(X, P, I, mem, stats, n_sample)
                # the sample instant as a real-time loop counts it: t0 + n T_s
                tc = t0 + n_sample * P[L.P_TS]
                n_sample += 1
                _eval_signals_call(S, tc, svc, tmp)
                control_sample(tc, X, svc, dXs, lp)
            if j == I[L.I_DELAY]:  # the new command reaches the valve after the computation delay
                Qh = mem[L.M_QP]
                uh = mem[L.M_UP]
            Qa = plant_deriv_call(X, Qh, uh, sv0, P, I, k1)
            j += 1
            if k == next_log or k == n:
                next_log += every
                if nlog < nlog_max:
                    io[L.IO_Q_APPLIED] = Qa
                    io[L.IO_U] = uh
                    d1, d2 = lumped_uncertainty(X, k1, Qa, P)
                    write_log(log[nlog], t, X, LoopVectors(sv0, mem, aux, inj, io), d1, d2, P,
                              I)
                    nlog += 1
                stop = W[WS.ctl, 0] != 0.0
            if k == n or stop:
                break
            advance_plant(S, t, X, Qh, uh, P, I, W)
        else:
            # classical RK4, the stage sequence of ehss.simulation.rk4.step
            end, stop, _k, next_log, nlog = rk4.step(_loop_stage, _loop_major, _loop_update, c,
                                                     t, dt, 0, (False, stop, k, next_log, nlog))
            if end:
                break
            release(mem)  # the next stage 0 is a major step
            controller_project(I[CI.kind], X, P, I)
        for i in range(L.NSV):
            sv0[i] = sv1[i]
        k += 1
        status = check(X, t0 + k * dt, sv0, P, I, stats, nxa)
        if status != L.ST_OK:
            break
    if stop and k < n:
        status = L.ST_INTERRUPTED
    stats[L.S_STATUS] = status
    stats[L.S_STEP] = k
    stats[L.S_NLOG] = nlog


simulate_continuous = rebind(run_template, {"SAMPLED_MODE": 0}, "continuous")
"""The continuous loop (``I_SAMPLED = 0``), compiled from :func:`run_template`."""
simulate_sampled = rebind(run_template, {"SAMPLED_MODE": 1}, "sampled")
"""The sampled-data loop (``I_SAMPLED = 1``), compiled from :func:`run_template`."""


def simulate_into(t0, X, S, P, I, log, stats, W, family=None):
    """Run one scenario (see :func:`run_template`): the command filters' start when the
    scenario uses them (:func:`init_command_filters`), then the loop of its mode, of the
    compiled ``family`` of its laws (:mod:`ehss.simulation.family`; default: the built-in
    laws)."""
    fns = family.fns if family is not None else globals()
    if I[CI.derivative] == DERIV.filter:
        fns["init_command_filters"](t0, X, S, P, I, W)
    run = fns["simulate_sampled"] if I[L.I_SAMPLED] == 1 else fns["simulate_continuous"]
    run(t0, X, S, P, I, log, stats, W)
