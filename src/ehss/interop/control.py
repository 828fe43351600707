"""python-control bridge: the plant (5) with the servo valve (3)-(4) as python-control systems.

* :func:`valve_coefficients` -- the flow gain K_q and the flow-pressure coefficient K_c of the
  valve (3) at an operating point (u0, p_L0);
* :func:`linearize` -- (5) with the valve linearised there, a ``control.StateSpace`` with named
  states ``x1, x2, x3``, input ``u`` (or ``Q_L``) and the outputs you name;
* :func:`operating_point` -- a stationary operating point (constant velocity and load pressure);
* :func:`hydraulic_natural_frequency` -- omega_h = sqrt(4 beta_e A_p^2/(V_t m)) and the damping
  ratio of the linearised pair of poles;
* :func:`plant_iosystem` -- the nonlinear (5) with the valve (3) as a
  ``control.NonlinearIOSystem`` (the package's compiled valve and model functions), for
  ``control.input_output_response``;
* :func:`margins` (``control.stability_margins`` with named fields) and :func:`bode` (a headless
  Bode figure, saved if given a path). For frequency responses use python-control's own
  ``control.frequency_response(sys, omega)``.

The closed loop (issue 29; ``examples/tutorial_control.py`` walks through it):

* :func:`observer_iosystem`, :func:`controller_iosystem` -- any observer (ESMO (29), ESMOSign
  (8), ESO, a plug-in) and any controller (BC, OCNCS (31), RABC (58), PID, a plug-in such as
  ``examples/custom_controller.py``'s SlidingMode) as a ``control.NonlinearIOSystem`` with named
  inputs, outputs, states and params, calling the compiled law the simulator inlines (one
  compiled wrapper per law; about 0.6 us a call of the wrapper, about 13 us a call of
  python-control's ``output()`` on it); :func:`scenario_plant_iosystem` the scenario's plant as
  the simulator integrates it;
* :func:`closed_loop` -- plant, observer, valve command and controller by
  ``control.interconnect``, the reference and the disturbances as inputs (:data:`REFERENCE`,
  :data:`DISTURBANCES`; :func:`exogenous_inputs` gives the scenario's); its x-dot is the
  kernel's compiled loop bit for bit; ``open_at='plant_input'`` breaks it at the plant input;
* :func:`linearize_loop` -- a named ``StateSpace`` about an equilibrium or a frozen point of the
  trajectory (:func:`loop_operating_point`), the barrier term and the saturations included;
  :func:`poles_and_damping`, :func:`bandwidth` (y_d -> x_1, -3 dB); :func:`loop_transfer` (L
  at the plant input, broken loop) and :func:`loop_margins` (gain, phase, delay and stability
  margins);
* :func:`observer_error_dynamics` -- the observer's linearised error dynamics, against the
  closed form of the linear part of (29) (:func:`esmo_linear_error_matrix`,
  :func:`esmo_characteristic_polynomial`).

Signals and units, as in (5): x1 = x_p [m], x2 = x_p-dot [m/s], x3 = p_L [Pa]; u [V] (valve
voltage), Q_L [m^3/s] (load flow), F_L [N] (external load force, an optional second input).

>>> from ehss.plant.parameters import HydraulicParameters
>>> from ehss.interop.control import linearize, hydraulic_natural_frequency
>>> sys = linearize(HydraulicParameters.table1(), outputs=("x1", "x3"))
>>> sys.state_labels, sys.input_labels, sys.output_labels
(['x1', 'x2', 'x3'], ['u'], ['x1', 'x3'])
>>> mode = hydraulic_natural_frequency(HydraulicParameters.table1())
>>> round(mode.omega_h, 1), round(mode.zeta, 4)
(226.6, 0.0441)

python-control is an optional dependency (``pip install ehss[control]``); ``import ehss`` never
imports it, only importing this module does.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from typing import NamedTuple

try:
    import control as ct
except ImportError as exc:  # pragma: no cover - exercised in a subprocess by the tests
    raise ImportError(
        "ehss.interop.control needs python-control >= 0.10: pip install ehss[control] "
        "(or the dev extra, pip install ehss[dev])"
    ) from exc
import numpy as np

from ehss.core.validate import choice, finite, nonnegative
from ehss.errors import ParameterError
from ehss.plant.model import accel, pressure_rate
from ehss.plant.parameters import HydraulicParameters
from ehss.plant.valve import flow_from_voltage, voltage_from_flow

__all__ = [
    "HydraulicMode", "Margins", "OperatingPoint", "bode", "hydraulic_natural_frequency",
    "linearize", "margins", "operating_point", "plant_iosystem", "valve_coefficients",
]

STATES = ("x1", "x2", "x3")
#: Output names either system accepts: the three states of (5) and the load flow Q_L.
OUTPUTS = (*STATES, "Q_L")
#: Units of every signal name used here.
UNITS = {"x1": "m", "x2": "m/s", "x3": "Pa", "u": "V", "Q_L": "m^3/s", "F_L": "N"}
_INPUTS = {"voltage": "u", "flow": "Q_L"}


def _params(params) -> HydraulicParameters:
    if params is None:
        return HydraulicParameters.table1()
    if not isinstance(params, HydraulicParameters):
        raise ParameterError("params must be HydraulicParameters (e.g. "
                             "HydraulicParameters.table1())", field="params", value=params)
    return params


def _outputs(outputs) -> tuple[str, ...]:
    names = (outputs,) if isinstance(outputs, str) else tuple(outputs)
    if not names:
        raise ParameterError(f"outputs must name at least one of {OUTPUTS}", field="outputs")
    for n in names:
        choice("outputs", n, OUTPUTS)
    if len(set(names)) != len(names):
        raise ParameterError(f"outputs {names} name a signal twice", field="outputs",
                             value=names)
    return names


def _inputs(input: str, load_force: bool) -> tuple[str, ...]:
    choice("input", input, tuple(_INPUTS))
    return (_INPUTS[input], "F_L") if load_force else (_INPUTS[input],)


# ------------------------------------------------------------------------------ the valve
def valve_coefficients(params: HydraulicParameters | None = None, u0: float = 0.0,
                       p_L0: float = 0.0) -> tuple[float, float]:
    """Small-signal coefficients (K_q, K_c) of the servo valve (3)-(4) at (u0, p_L0).

    With (3) written as Q_L(u, p_L) = Q_r (u/u_max) sqrt((p_s - sign(u) p_L)/Delta p_r) (the
    form :func:`ehss.plant.valve.flow_from_voltage` computes), the linearisation
    dQ_L = K_q du - K_c dp_L has

    .. math::

        K_q = \\frac{\\partial Q_L}{\\partial u}
            = \\frac{Q_r}{u_{max}}\\sqrt{\\frac{p_s - \\mathrm{sign}(u_0) p_{L0}}{\\Delta p_r}}
        \\;[\\mathrm{m^3/(s\\,V)}],\\qquad
        K_c = -\\frac{\\partial Q_L}{\\partial p_L}
            = \\frac{Q_r |u_0|}{2 u_{max}\\sqrt{\\Delta p_r (p_s - \\mathrm{sign}(u_0) p_{L0})}}
            = \\frac{|Q_{L0}|}{2 (p_s - \\mathrm{sign}(u_0) p_{L0})}
        \\;[\\mathrm{m^3/(s\\,Pa)}]

    (K_c >= 0 by this sign convention: more load pressure, less flow).

    Convention at null, u0 = 0: K_c = 0, since (3) describes an ideal critically-lapped valve
    whose flow vanishes at u = 0 whatever the pressure (a real valve's null leakage gives a small
    positive K_c: pass it to :func:`linearize` as ``K_c=``). If also p_L0 != 0, (3) has a kink at
    u = 0 (the other metering edge opens, against p_s + p_L0 instead of p_s - p_L0) and K_q is
    the mean of the two one-sided slopes, (Q_r/u_max)(sqrt((p_s - p_L0)/Dp_r) + sqrt((p_s +
    p_L0)/Dp_r))/2, which is what a central difference returns; at p_L0 = 0 it is the plain
    derivative Q_r sqrt(p_s/Dp_r)/u_max.

    Raises ParameterError where (3) has no small-signal gain: a saturated voltage
    (|u0| >= u_max, the valve's clamp) or a metering edge that cannot pass flow
    (|p_L0| >= p_s).
    """
    p = _params(params)
    u0 = finite("u0", u0)
    p_L0 = finite("p_L0", p_L0)
    if abs(u0) >= p.u_max:
        raise ParameterError(
            f"u0 = {u0!r} V is at or beyond the valve's saturation u_max = {p.u_max!r} V, where "
            "(3) has no small-signal gain; linearise at |u0| < u_max", field="u0", value=u0)
    if abs(p_L0) >= p.p_s:
        raise ParameterError(
            f"|p_L0| = {abs(p_L0)!r} Pa is not below the supply pressure p_s = {p.p_s!r} Pa: a "
            "metering edge of (3) passes no flow there; linearise at |p_L0| < p_s",
            field="p_L0", value=p_L0)
    scale = p.Q_r / p.u_max
    if u0 == 0.0:
        K_q = 0.5 * scale * (math.sqrt((p.p_s - p_L0) / p.dp_r)
                             + math.sqrt((p.p_s + p_L0) / p.dp_r))
        return K_q, 0.0
    drop = p.p_s - math.copysign(1.0, u0) * p_L0
    K_q = scale * math.sqrt(drop / p.dp_r)
    K_c = scale * abs(u0) / (2.0 * math.sqrt(p.dp_r * drop))
    return K_q, K_c


class OperatingPoint(NamedTuple):
    """A stationary operating point of (5) with the valve (3): constant velocity and pressure.

    u0 [V], p_L0 [Pa], x2_0 [m/s], Q_L0 [m^3/s] (the valve's flow there) and F_L [N], the
    constant load force that, with the viscous force, balances A_p p_L0 in (1)."""

    u0: float
    p_L0: float
    x2_0: float
    Q_L0: float
    F_L: float


def operating_point(params: HydraulicParameters | None = None, *, x2_0: float = 0.0,
                    F_L: float = 0.0) -> OperatingPoint:
    """The stationary point of (1)-(5) at velocity x2_0 [m/s] under the load force F_L [N].

    x2-dot = 0 in (5) (force balance (1)) gives p_L0 = (F_L + B_p x2_0)/A_p; x3-dot = 0 (flow
    continuity (2)) gives Q_L0 = A_p x2_0 + C_il p_L0; the voltage is (4),
    u0 = :func:`ehss.plant.valve.voltage_from_flow` (Q_L0, p_L0). x1 is free (it ramps at x2_0),
    so the deviations about this point obey a time-invariant linear model, :func:`linearize`.
    Raises ParameterError if the valve cannot deliver Q_L0 at p_L0 below saturation.
    """
    p = _params(params)
    x2_0 = finite("x2_0", x2_0)
    F_L = finite("F_L", F_L)
    p_L0 = (F_L + p.B_p * x2_0) / p.A_p
    Q_L0 = p.A_p * x2_0 + p.C_il * p_L0
    if abs(p_L0) >= p.p_s:
        raise ParameterError(
            f"the stationary load pressure p_L0 = {p_L0!r} Pa for x2_0 = {x2_0!r} m/s and "
            f"F_L = {F_L!r} N is not below p_s = {p.p_s!r} Pa", field="x2_0", value=x2_0)
    u0 = voltage_from_flow(Q_L0, p_L0, p.p_s, p.Q_r, p.u_max, p.dp_r)
    if abs(u0) >= p.u_max:
        raise ParameterError(
            f"the valve cannot deliver Q_L0 = {Q_L0!r} m^3/s against p_L0 = {p_L0!r} Pa below "
            f"saturation (u_max = {p.u_max!r} V); choose a smaller x2_0 or F_L",
            field="x2_0", value=x2_0)
    return OperatingPoint(u0, p_L0, x2_0, Q_L0, F_L)


# ------------------------------------------------------------------------------ linear model
def linearize(params: HydraulicParameters | None = None, *, u0: float = 0.0, p_L0: float = 0.0,
              x2_0: float = 0.0, input: str = "voltage", outputs: str | Sequence[str] = ("x1",),
              K_c: float | None = None, load_force: bool = False,
              check_equilibrium: bool = True, name: str = "ehss_plant_lin") -> ct.StateSpace:
    """The plant (5) with the valve (3)-(4) linearised at (u0, p_L0, x2_0): a StateSpace.

    States (deviations from the operating point): ``x1`` position x_p [m], ``x2`` velocity
    x_p-dot [m/s], ``x3`` load pressure p_L [Pa]. Input ``u`` [V] (``input='voltage'``, through
    the valve) or ``Q_L`` [m^3/s] (``input='flow'``, (5) driven by the load flow as in the
    paper's simulation); with ``load_force=True`` a second input ``F_L`` [N] enters as
    -F_L/m (Delta_1 of (5)). Outputs: any of ``x1``, ``x2``, ``x3``, ``Q_L`` by name, in the
    order given. With the thetas of (5) and (K_q, K_c) of :func:`valve_coefficients`:

    .. math::

        \\dot x_1 = x_2,\\quad
        \\dot x_2 = \\theta_1 x_3 - \\theta_2 x_2 \\;[- F_L/m],\\quad
        \\dot x_3 = -\\theta_3 x_2 - (\\theta_4 + \\theta_5 K_c) x_3 + \\theta_5 K_q u

    (for ``input='flow'``: -theta_4 x_3 + theta_5 Q_L), and Q_L = K_q u - K_c x_3 (or the
    input itself). The characteristic polynomial is s (s^2 + (theta_2 + theta_4') s + theta_1
    theta_3 + theta_2 theta_4'), theta_4' = theta_4 + theta_5 K_c: a free integrator and the
    hydraulic resonance (:func:`hydraulic_natural_frequency`).

    Operating point. (5) is linear in the state, so only the valve depends on the operating
    point, through (u0, p_L0); x2_0 enters only the equilibrium check. With
    ``check_equilibrium=True`` (default) the point must be stationary for x3 (flow continuity
    (2)): Q_L(u0, p_L0) = A_p x2_0 + C_il p_L0 to 1e-9 relative, else ParameterError, which
    names the stationary voltage; :func:`operating_point` builds a consistent point. (u0, p_L0,
    x2_0) = (0, 0, 0), the default, is one. A point with p_L0 != B_p x2_0/A_p is held by the
    constant load force F_L = A_p p_L0 - B_p x2_0, which the linear model does not need (it
    enters additively). x1 never enters, so x1_0 is arbitrary and may ramp at x2_0.
    ``check_equilibrium=False`` linearises anywhere (a Jacobian off equilibrium).

    ``K_c`` overrides the valve's flow-pressure coefficient (e.g. a leakage-based value at
    null, where (3) gives 0; see :func:`valve_coefficients`); voltage input only. With
    ``input='flow'`` the valve is not part of the model: u0 must be 0 and K_c None.
    """
    p = _params(params)
    outs = _outputs(outputs)
    ins = _inputs(input, load_force)
    u0, p_L0, x2_0 = finite("u0", u0), finite("p_L0", p_L0), finite("x2_0", x2_0)
    th1, th2, th3, th4, th5 = p.thetas
    if input == "voltage":
        K_q, K_c_valve = valve_coefficients(p, u0, p_L0)
        K_c = K_c_valve if K_c is None else nonnegative("K_c", K_c, "m^3/(s Pa)")
        if check_equilibrium:
            _check_stationary(p, u0, p_L0, x2_0)
        b, q_x3, q_u = th5 * K_q, -K_c, K_q
        a33 = -(th4 + th5 * K_c)
    else:
        if u0 != 0.0 or K_c is not None:
            raise ParameterError(
                "input='flow' drives (5) by Q_L directly, without the valve: leave u0 = 0 and "
                "K_c = None (or use input='voltage')", field="input", value=input)
        b, q_x3, q_u = th5, 0.0, 1.0
        a33 = -th4
    A = np.array([[0.0, 1.0, 0.0], [0.0, -th2, th1], [0.0, -th3, a33]])
    B = np.zeros((3, len(ins)))
    B[2, 0] = b
    if load_force:
        B[1, 1] = -1.0 / p.m
    rows = {"x1": ([1.0, 0.0, 0.0], 0.0), "x2": ([0.0, 1.0, 0.0], 0.0),
            "x3": ([0.0, 0.0, 1.0], 0.0), "Q_L": ([0.0, 0.0, q_x3], q_u)}
    C = np.array([rows[o][0] for o in outs])
    D = np.zeros((len(outs), len(ins)))
    D[:, 0] = [rows[o][1] for o in outs]
    return ct.ss(A, B, C, D, states=list(STATES), inputs=list(ins), outputs=list(outs),
                 name=name)


def _check_stationary(p: HydraulicParameters, u0: float, p_L0: float, x2_0: float) -> None:
    Q0 = flow_from_voltage(u0, p_L0, p.p_s, p.Q_r, p.u_max, p.dp_r)
    need = p.A_p * x2_0 + p.C_il * p_L0
    scale = max(abs(Q0), abs(need), abs(p.A_p * x2_0), abs(p.C_il * p_L0))
    if abs(Q0 - need) <= 1e-9 * scale + 1e-15 * p.Q_r:
        return
    u_eq = voltage_from_flow(need, p_L0, p.p_s, p.Q_r, p.u_max, p.dp_r)
    raise ParameterError(
        f"(u0, p_L0, x2_0) = ({u0!r} V, {p_L0!r} Pa, {x2_0!r} m/s) is not stationary: the valve "
        f"delivers Q_L = {Q0!r} m^3/s but flow continuity (2) needs A_p x2_0 + C_il p_L0 = "
        f"{need!r} m^3/s (x3-dot = {p.theta5 * (Q0 - need)!r} Pa/s); use u0 = {u_eq!r} V "
        "(operating_point() builds a consistent point) or check_equilibrium=False",
        field="u0", value=u0)


class HydraulicMode(NamedTuple):
    """The hydraulic resonance: ``omega_h`` = sqrt(4 beta_e A_p^2/(V_t m)) [rad/s] (the closed
    form, no damping or leakage), ``zeta`` [-] and ``omega_n`` [rad/s] of the linearised pair
    of poles (with B_p, C_il and the valve's K_c)."""

    omega_h: float
    zeta: float
    omega_n: float


def hydraulic_natural_frequency(params: HydraulicParameters | None = None, *, u0: float = 0.0,
                                p_L0: float = 0.0, x2_0: float = 0.0,
                                K_c: float | None = None) -> HydraulicMode:
    """omega_h = sqrt(4 beta_e A_p^2/(V_t m)) = sqrt(theta_1 theta_3) of (5) (the package's
    :attr:`HydraulicParameters.natural_frequency`), and the damping ratio and natural frequency
    of the pair of poles of :func:`linearize` at the operating point given (voltage input; the
    same arguments as there): the nonzero roots s_a, s_b of s (s^2 + (theta_2 + theta_4') s +
    theta_1 theta_3 + theta_2 theta_4'), omega_n = sqrt(s_a s_b), zeta = -(s_a + s_b)/(2
    omega_n) (zeta >= 1 if the pair is real)."""
    p = _params(params)
    poles = linearize(p, u0=u0, p_L0=p_L0, x2_0=x2_0, K_c=K_c).poles()
    pair = sorted(poles, key=abs)[1:]  # the integrator's pole is the smallest
    omega_n = math.sqrt((pair[0] * pair[1]).real)
    zeta = -(pair[0] + pair[1]).real / (2.0 * omega_n)
    return HydraulicMode(float(p.natural_frequency), float(zeta), float(omega_n))


# ------------------------------------------------------------------------------ nonlinear model
def plant_iosystem(params: HydraulicParameters | None = None, *, input: str = "voltage",
                   outputs: str | Sequence[str] = ("x1",), load_force: bool = False,
                   name: str = "ehss_plant") -> ct.NonlinearIOSystem:
    """The nonlinear plant (5), driven through the valve (3), as a ``control.NonlinearIOSystem``.

    States ``x1`` [m], ``x2`` [m/s], ``x3`` [Pa] (absolute, not deviations); input ``u`` [V]
    (``input='voltage'``: Q_L = :func:`ehss.plant.valve.flow_from_voltage` (u, x3), clamped to
    +-u_max, zero flow against a pressure it cannot overcome) or ``Q_L`` [m^3/s]
    (``input='flow'``); with ``load_force=True`` a second input ``F_L`` [N] enters x2-dot as
    -F_L/m. The update function evaluates the package's compiled model parts
    (:func:`ehss.plant.model.accel`, :func:`ehss.plant.model.pressure_rate`), the same the
    simulator integrates (without its uncertainty signals, friction and end stops). Outputs:
    any of ``x1``, ``x2``, ``x3``, ``Q_L`` by name. Use it with
    ``control.input_output_response(sys, T, U, X0)``; tight tolerances (states of very
    different scales) go in ``solve_ivp_kwargs``, e.g. ``rtol=1e-9, atol=[1e-12, 1e-10,
    1e-4]``.
    """
    p = _params(params)
    outs = _outputs(outputs)
    ins = _inputs(input, load_force)
    th1, th2, th3, th4, th5 = p.thetas
    ps, qr, umax, dpr, mass = p.p_s, p.Q_r, p.u_max, p.dp_r, p.m
    voltage = input == "voltage"

    def flow(x, u):
        if voltage:
            return flow_from_voltage(float(u[0]), float(x[2]), ps, qr, umax, dpr)
        return float(u[0])

    def update(t, x, u, params):
        x2, x3 = float(x[1]), float(x[2])
        a = accel(th1, th2, x2, x3)
        if load_force:
            a -= float(u[1]) / mass
        return np.array([x2, a, pressure_rate(th3, th4, x2, x3) + th5 * flow(x, u)])

    index = {"x1": 0, "x2": 1, "x3": 2}

    def output(t, x, u, params):
        return np.array([flow(x, u) if o == "Q_L" else float(x[index[o]]) for o in outs])

    return ct.NonlinearIOSystem(update, output, states=list(STATES), inputs=list(ins),
                                outputs=list(outs), name=name)


# ------------------------------------------------------------------------------ analysis
class Margins(NamedTuple):
    """``control.stability_margins`` with names: gain margin ``gm`` [-] (absolute, not dB) at
    the phase crossover ``w_pc`` [rad/s], phase margin ``pm`` [deg] at the gain crossover
    ``w_gc`` [rad/s], stability margin ``sm`` [-] (least distance of the Nyquist curve to -1)
    at ``w_sm`` [rad/s]. ``inf`` where a crossover does not exist."""

    gm: float
    pm: float
    sm: float
    w_pc: float
    w_gc: float
    w_sm: float


def margins(loop) -> Margins:
    """Stability margins of the loop transfer ``loop`` (a SISO python-control system, e.g.
    ``k_p * linearize(params, input='flow')`` for a P controller on the load flow), by
    ``control.stability_margins``. For that loop the gain margin is (theta_2 + theta_4)
    (theta_1 theta_3 + theta_2 theta_4)/(k_p theta_1 theta_5) at w_pc = sqrt(theta_1 theta_3 +
    theta_2 theta_4) (the Routh bound of :class:`ehss.PID`)."""
    gm, pm, sm, w_pc, w_gc, w_sm = ct.stability_margins(loop)
    return Margins(*(float(v) for v in (gm, pm, sm, w_pc, w_gc, w_sm)))


def bode(sys, path: str | os.PathLike | None = None, *, omega=None, display_margins=None,
         title: str | None = None):
    """A Bode figure of ``sys`` by ``control.bode_plot``, drawn on a
    :class:`matplotlib.figure.Figure` of its own (Agg canvas, never pyplot's figure manager,
    so it works headless and leaves no open pyplot figure); saved to ``path`` if given (the
    suffix picks the format). ``omega`` [rad/s]: the frequencies (python-control picks them if
    None); ``display_margins``: as in ``control.bode_plot`` (True marks the margins of a SISO
    loop). Returns the Figure."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    response = ct.frequency_response(sys, omega)
    n_out, n_in = response.noutputs, response.ninputs
    fig = Figure(figsize=(4.0 + 2.5 * n_in, 2.0 + 2.5 * n_out), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(2 * n_out, n_in, sharex=True, squeeze=False)
    ct.bode_plot(response, ax=axes, display_margins=display_margins,
                 title=title if title is not None else f"Bode plot of {sys.name}")
    if path is not None:
        fig.savefig(os.fspath(path), dpi=120)
    return fig


# ------------------------------------------------------------------------------ the closed loop
from ehss.interop._control_loop import (  # noqa: E402 (needs ct and the names above)
    DISTURBANCES,
    EXOGENOUS,
    REFERENCE,
    LoopMargins,
    LoopPoint,
    Pole,
    bandwidth,
    closed_loop,
    controller_iosystem,
    esmo_characteristic_polynomial,
    esmo_linear_error_matrix,
    exogenous_inputs,
    kernel_state,
    linearize_loop,
    loop_margins,
    loop_state,
    loop_transfer,
    observer_error_dynamics,
    observer_iosystem,
    poles_and_damping,
    scenario_plant_iosystem,
    valve_command_iosystem,
)
from ehss.interop._control_loop import operating_point as loop_operating_point  # noqa: E402

__all__ += [
    "DISTURBANCES", "EXOGENOUS", "REFERENCE", "LoopMargins", "LoopPoint", "Pole", "bandwidth",
    "closed_loop",
    "controller_iosystem", "esmo_characteristic_polynomial", "esmo_linear_error_matrix",
    "exogenous_inputs", "kernel_state", "linearize_loop", "loop_margins", "loop_operating_point",
    "loop_state", "loop_transfer", "observer_error_dynamics", "observer_iosystem",
    "poles_and_damping", "scenario_plant_iosystem", "valve_command_iosystem",
]
