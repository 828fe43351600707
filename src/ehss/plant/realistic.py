"""Realistic plant options: two-chamber hydraulics, valve edges, spool dynamics, friction, stops.

The paper's model (1)-(5) lumps the two chambers into the load pressure :math:`p_L = p_1 - p_2`,
drives it with the load flow :math:`Q_L` of (3)/(4), ignores the spool dynamics and names the
friction :math:`F_F` without a model. This module provides the pieces of a more realistic true
plant, each as a compiled pure function of explicit scalars, plus validated parameter classes:

* :func:`valve_flows`: the two metering-edge flows :math:`Q_1, Q_2` of a critically-centred
  symmetric 4-way valve, consistent with (3)/(4);
* :func:`two_chamber_deriv`: the pressure build-up in each chamber (reduces to (2)/(5));
* :func:`spool_first_order_deriv`, :func:`spool_second_order_deriv`: the spool (valve) dynamics
  from the command voltage to the effective opening, with saturation at :math:`\\pm u_{max}`;
* :func:`friction_force`: Coulomb + Stribeck + viscous friction, a model for :math:`F_F` of (1);
* :func:`end_stop_force`: stiff spring-damper end stops beyond the stroke.

Sign conventions
----------------
``x1`` [m] is the rod position (positive extends the rod, chamber 1 grows), ``x2`` [m/s] its
velocity; ``p1``, ``p2`` [Pa] the chamber pressures, :math:`p_L = p_1 - p_2`. ``Q1`` [m^3/s] is
the flow **into chamber 1**, ``Q2`` the flow **out of chamber 2** (both positive for
``u_eff > 0``), so that the load flow of (2) is :math:`Q_L = (Q_1 + Q_2)/2`. The friction and
end-stop forces are returned with the sign of a resisting force, i.e. they enter (1) on its
right-hand side like :math:`F_L` and :math:`F_F`:

.. math::

    m \\dot x_2 = A_p p_L - B_p x_2 - F_L - F_F - F_{stop}

References
----------
H. E. Merritt, *Hydraulic Control Systems*, Wiley, 1967 (valve and chamber equations).
B. Armstrong-Helouvry, P. Dupont, C. Canudas de Wit, "A survey of models, analysis tools and
compensation methods for the control of machines with friction", Automatica 30(7), 1994.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from numba import njit

from ehss._slots import Slot, declare
from ehss._validate import finite, nonnegative, positive
from ehss.errors import ParameterError

__all__ = [
    "PLANT_EXTRA_X",
    "V_MIN_FRACTION",
    "EndStops",
    "Friction",
    "SpoolDynamics",
    "TwoChamberParameters",
    "chamber_volumes",
    "end_stop_force",
    "friction_force",
    "spool_first_order_deriv",
    "spool_opening",
    "spool_second_order_deriv",
    "two_chamber_deriv",
    "valve_flows",
]

_SQRT2 = math.sqrt(2.0)

#: A chamber volume never falls below ``V_MIN_FRACTION * V0`` in :func:`two_chamber_deriv`
#: (the rod would have to pass the cylinder head; end stops keep it away).
V_MIN_FRACTION = 1e-3

#: The states this module's models add to the joint state X (after the plant's x1, x2, x3).
PLANT_EXTRA_X = declare("X", "plant.extra", "plant", (
    Slot("p1", "Pa", "chamber 1 pressure (two-chamber model; then x3 = p1 - p2)"),
    Slot("p2", "Pa", "chamber 2 pressure (two-chamber model)"),
    Slot("sp", "V", "spool: effective opening u_eff"),
    Slot("dsp", "V/s", "spool: rate of the effective opening"),
))


# ----------------------------------------------------------------------------- valve
@njit(cache=True, inline="always")
def _pos(d):
    """max(d, 0), and 0 for NaN, so that a square root of it is always defined."""
    return d if d > 0.0 else 0.0


@njit(cache=True)
def valve_flows(u_eff, p1, p2, ps, pr, Kq):
    """Metering-edge flows of a critically-centred symmetric 4-way valve, consistent with (3)/(4).

    With :math:`K = \\sqrt{2} K_q` and the effective spool opening ``u_eff`` [V]:

    .. math::

        u \\ge 0:\\quad Q_1 = K u \\sqrt{\\max(p_s - p_1, 0)},\\quad
                        Q_2 = K u \\sqrt{\\max(p_2 - p_r, 0)}

        u < 0:\\quad Q_1 = K u \\sqrt{\\max(p_1 - p_r, 0)},\\quad
                     Q_2 = K u \\sqrt{\\max(p_s - p_2, 0)}

    ``Q1`` flows into chamber 1, ``Q2`` out of chamber 2 [m^3/s]. ``Kq`` is the load-flow gain
    :math:`Q_r/(u_{max}\\sqrt{\\Delta p_r})` of
    :attr:`~ehss.plant.parameters.HydraulicParameters.valve_gain`; the factor :math:`\\sqrt 2`
    makes the load flow equal (3)/(4) on the symmetric pressure split
    :math:`p_{1,2} = (p_s \\pm p_L)/2`, :math:`p_r = 0`: both edges then see
    :math:`(p_s - \\mathrm{sign}(u) p_L)/2`, so

    .. math::

        Q_L = \\frac{Q_1 + Q_2}{2} = \\sqrt 2 K_q u \\sqrt{\\frac{p_s - \\mathrm{sign}(u) p_L}{2}}
            = Q_r \\frac{u}{u_{max}} \\sqrt{\\frac{p_s - \\mathrm{sign}(u) p_L}{\\Delta p_r}}.

    A negative pressure drop across an edge (cavitation, pressure above supply) gives zero flow
    through it, never NaN; the opening is not clamped here (see :func:`spool_opening`).
    """
    k = _SQRT2 * Kq * u_eff
    if u_eff >= 0.0:
        return k * math.sqrt(_pos(ps - p1)), k * math.sqrt(_pos(p2 - pr))
    return k * math.sqrt(_pos(p1 - pr)), k * math.sqrt(_pos(ps - p2))


# ----------------------------------------------------------------------------- chambers
@njit(cache=True)
def chamber_volumes(x1, Ap, V0):
    """Chamber volumes ``(V1, V2) = (V0 + Ap x1, V0 - Ap x1)`` [m^3], each at least
    ``V_MIN_FRACTION * V0``."""
    vmin = V_MIN_FRACTION * V0
    return max(V0 + Ap * x1, vmin), max(V0 - Ap * x1, vmin)


@njit(cache=True)
def two_chamber_deriv(x1, x2, p1, p2, Q1, Q2, Ap, beta_e, V0, Cil, Cel):
    """Pressure rates ``(dp1, dp2)`` [Pa/s] of the two chambers (flow continuity, cf. (2)).

    .. math::

        \\dot p_1 = \\frac{\\beta_e}{V_1}\\left(Q_1 - A_p x_2 - C_{il}(p_1 - p_2)
                    - C_{el} p_1\\right)

        \\dot p_2 = \\frac{\\beta_e}{V_2}\\left(-Q_2 + A_p x_2 + C_{il}(p_1 - p_2)
                    - C_{el} p_2\\right)

    with :math:`V_{1,2} = V_0 \\pm A_p x_1` (:func:`chamber_volumes`; :math:`V_0 = V_t/2` for
    the centred rod), ``Q1`` into chamber 1 and ``Q2`` out of chamber 2 (:func:`valve_flows`),
    internal leakage ``Cil`` from chamber 1 to 2 and external leakage ``Cel`` from each chamber
    to a drain at zero gauge pressure [m^3/(s Pa)].

    Reduction to (2)/(5): with :math:`V_1 = V_2 = V_t/2` and :math:`C_{el} = 0`,

    .. math::

        \\dot p_L = \\dot p_1 - \\dot p_2
        = \\frac{2\\beta_e}{V_t}\\left(Q_1 + Q_2 - 2 A_p x_2 - 2 C_{il} p_L\\right)
        = \\frac{4\\beta_e}{V_t}\\left(Q_L - A_p x_2 - C_{il} p_L\\right),

    which is (2) solved for :math:`\\dot p_L`, i.e. the :math:`x_3` row of (5).
    """
    V1, V2 = chamber_volumes(x1, Ap, V0)
    q_leak = Cil * (p1 - p2)
    dp1 = beta_e / V1 * (Q1 - Ap * x2 - q_leak - Cel * p1)
    dp2 = beta_e / V2 * (-Q2 + Ap * x2 + q_leak - Cel * p2)
    return dp1, dp2


# ----------------------------------------------------------------------------- spool
@njit(cache=True)
def spool_opening(u_eff, u_max):
    """The effective opening used by the flows: ``u_eff`` clamped to ``[-u_max, u_max]`` [V]."""
    return min(max(u_eff, -u_max), u_max)


@njit(cache=True, inline="always")
def _stop_rate(u_eff, rate, u_max):
    """Zero a rate that would push the state further beyond +-u_max."""
    if (u_eff >= u_max and rate > 0.0) or (u_eff <= -u_max and rate < 0.0):
        return 0.0
    return rate


@njit(cache=True)
def spool_first_order_deriv(u_eff, u_cmd, tau, u_max):
    """First-order spool: ``d u_eff/dt = (sat(u_cmd) - u_eff)/tau`` [V/s].

    ``tau = 1/(2 pi f_bw)`` [s] for the -3 dB bandwidth ``f_bw`` [Hz]. Saturation: the command
    is clamped to ``+-u_max`` [V], and a rate that would carry ``u_eff`` further beyond
    ``+-u_max`` is zeroed (a hard stop of the spool), so the state stays within the limits up to
    one integration step.
    """
    uc = min(max(u_cmd, -u_max), u_max)
    return _stop_rate(u_eff, (uc - u_eff) / tau, u_max)


@njit(cache=True)
def spool_second_order_deriv(u_eff, du_eff, u_cmd, omega, zeta, u_max):
    """Second-order spool: returns ``(d u_eff/dt, d du_eff/dt)``.

    .. math::

        \\ddot u = \\omega^2 (\\mathrm{sat}(u_{cmd}) - u) - 2 \\zeta \\omega \\dot u

    with ``omega = 2 pi f_bw`` [rad/s] and damping ratio ``zeta``. Saturation as in
    :func:`spool_first_order_deriv`: the command is clamped to ``+-u_max`` and, at a limit, the
    outward position rate is zeroed; the velocity state then decays through the damping term
    (a spool resting on its stop), so an underdamped spool cannot overshoot the limit.
    """
    uc = min(max(u_cmd, -u_max), u_max)
    acc = omega * omega * (uc - u_eff) - 2.0 * zeta * omega * du_eff
    return _stop_rate(u_eff, du_eff, u_max), acc


# ----------------------------------------------------------------------------- friction
@njit(cache=True)
def friction_force(v, Fc, Fs, vs, Bv, v_eps):
    """Coulomb + Stribeck + viscous friction [N], a model of F_F in (1) (resisting sign).

    .. math::

        F = \\left(F_c + (F_s - F_c)\\, e^{-(v/v_s)^2}\\right) \\tanh(v/v_\\epsilon) + B_v v

    ``Fc`` Coulomb and ``Fs`` static (breakaway) force [N], ``vs`` Stribeck velocity [m/s],
    ``Bv`` viscous coefficient [N s/m] (in addition to ``B_p`` of (1); often 0), ``v_eps``
    [m/s] the smoothing velocity of the sign. The plant is integrated by fixed-step RK4, which
    needs a continuous right-hand side: a true ``sign(v)`` makes the velocity chatter around
    zero with an amplitude of about ``F dt / m`` and costs RK4 its order. ``tanh(v/v_eps)`` is
    smooth; near zero it acts as a viscous slope ``Fs/v_eps``, so choose ``v_eps << vs`` and keep
    ``dt * Fs / (m v_eps)`` below about 2.7 (the real-axis stability limit of RK4). With
    ``Fs == Fc`` it is plain (smoothed) Coulomb + viscous friction; F is odd in v.
    """
    g = Fc + (Fs - Fc) * math.exp(-((v / vs) ** 2))
    return g * math.tanh(v / v_eps) + Bv * v


# ----------------------------------------------------------------------------- end stops
@njit(cache=True)
def end_stop_force(x1, x2, x_min, x_max, k_stop, c_stop):
    """End-stop force [N] (resisting sign, enters (1) like F_L): 0 inside the stroke.

    Beyond ``x_max``: ``F = max(k (x1 - x_max) + c x2, 0)``; below ``x_min``:
    ``F = min(k (x1 - x_min) + c x2, 0)``. The clip keeps the damper from pulling the rod onto
    the stop while it moves away (a stop pushes, it never pulls).
    """
    if x1 > x_max:
        return max(k_stop * (x1 - x_max) + c_stop * x2, 0.0)
    if x1 < x_min:
        return min(k_stop * (x1 - x_min) + c_stop * x2, 0.0)
    return 0.0


# ----------------------------------------------------------------------------- Python side
@dataclass(frozen=True)
class TwoChamberParameters:
    """Parameters of the two-chamber model beyond Table 1.

    Parameters
    ----------
    V0 : float or None
        Volume of each chamber at the centred rod [m^3]; ``None`` means ``V_t/2`` of the
        hydraulic parameters (see :meth:`resolved_V0`).
    p_r : float
        Return (tank) pressure [Pa], >= 0 (gauge).
    C_el : float
        External leakage coefficient of each chamber [m^3/(s Pa)], >= 0.
    """

    V0: float | None = None
    p_r: float = 0.0
    C_el: float = 0.0

    def __post_init__(self):
        if self.V0 is not None:
            object.__setattr__(self, "V0", positive("V0", self.V0, "m^3"))
        object.__setattr__(self, "p_r", nonnegative("p_r", self.p_r, "Pa"))
        object.__setattr__(self, "C_el", nonnegative("C_el", self.C_el, "m^3/(s Pa)"))

    def resolved_V0(self, V_t: float | None = None) -> float:
        """``V0`` if given, else ``V_t / 2`` [m^3] (``V_t``: total volume of Table 1)."""
        if self.V0 is not None:
            return self.V0
        if V_t is None:
            raise ParameterError(
                "V0 is None (meaning V_t/2) but no V_t was given; pass V_t=params.V_t or set V0",
                field="V0",
                value=None,
            )
        return positive("V_t", V_t, "m^3") / 2.0



@dataclass(frozen=True)
class SpoolDynamics:
    """Servo-valve spool dynamics from the command voltage to the effective opening.

    Parameters
    ----------
    order : int
        1 (first-order lag) or 2 (second-order).
    bandwidth_hz : float
        Bandwidth f_bw [Hz]: ``tau = 1/(2 pi f_bw)`` (order 1), ``omega = 2 pi f_bw`` (order 2).
    zeta : float
        Damping ratio of the second-order spool [-], > 0 (unused for order 1).
    u_max : float
        Saturation of the opening [V] (Table 1: 10 V).
    """

    order: int = 1
    bandwidth_hz: float = 100.0
    zeta: float = 0.7
    u_max: float = 10.0

    def __post_init__(self):
        if isinstance(self.order, bool) or self.order not in (1, 2):
            raise ParameterError(
                f"order must be 1 (first-order lag) or 2 (second-order), got {self.order!r}",
                field="order",
                value=self.order,
            )
        object.__setattr__(self, "order", int(self.order))
        object.__setattr__(self, "bandwidth_hz", positive("bandwidth_hz", self.bandwidth_hz, "Hz"))
        object.__setattr__(self, "zeta", positive("zeta", self.zeta))
        object.__setattr__(self, "u_max", positive("u_max", self.u_max, "V"))

    @property
    def tau(self) -> float:
        """First-order time constant 1/(2 pi f_bw) [s]."""
        return 1.0 / (2.0 * math.pi * self.bandwidth_hz)

    @property
    def omega(self) -> float:
        """Second-order natural frequency 2 pi f_bw [rad/s]."""
        return 2.0 * math.pi * self.bandwidth_hz


    def deriv(self, u_eff: float, du_eff: float, u_cmd: float) -> tuple[float, float]:
        """Spool rates ``(d u_eff, d du_eff)`` (:func:`spool_first_order_deriv`,
        :func:`spool_second_order_deriv`); for the first-order spool the second is 0."""
        if self.order == 1:
            return float(spool_first_order_deriv(float(u_eff), float(u_cmd), self.tau,
                                                 self.u_max)), 0.0
        a, b = spool_second_order_deriv(float(u_eff), float(du_eff), float(u_cmd), self.omega,
                                        self.zeta, self.u_max)
        return float(a), float(b)


@dataclass(frozen=True)
class Friction:
    """Coulomb + Stribeck + viscous friction (:func:`friction_force`).

    Parameters
    ----------
    coulomb : float
        Coulomb force F_c [N], >= 0.
    static : float or None
        Static (breakaway) force F_s [N], >= coulomb; ``None`` means ``coulomb`` (no Stribeck
        peak).
    stribeck_velocity : float
        v_s [m/s], > 0.
    viscous : float
        B_v [N s/m], >= 0, added to B_p of (1).
    smoothing_velocity : float
        v_eps of the tanh sign [m/s], > 0; keep it well below ``stribeck_velocity``.
    """

    coulomb: float
    static: float | None = None
    stribeck_velocity: float = 0.01
    viscous: float = 0.0
    smoothing_velocity: float = 1e-4

    def __post_init__(self):
        fc = nonnegative("coulomb", self.coulomb, "N")
        fs = fc if self.static is None else nonnegative("static", self.static, "N")
        if fs < fc:
            raise ParameterError(
                f"static friction ({fs!r} N) must be >= coulomb friction ({fc!r} N); raise "
                "static or lower coulomb",
                field="static",
                value=self.static,
            )
        object.__setattr__(self, "coulomb", fc)
        object.__setattr__(self, "static", fs)
        object.__setattr__(
            self, "stribeck_velocity", positive("stribeck_velocity", self.stribeck_velocity, "m/s")
        )
        object.__setattr__(self, "viscous", nonnegative("viscous", self.viscous, "N s/m"))
        object.__setattr__(
            self,
            "smoothing_velocity",
            positive("smoothing_velocity", self.smoothing_velocity, "m/s"),
        )


    def force(self, v: float) -> float:
        """Friction force at velocity v [m/s] [N]; see :func:`friction_force`."""
        return float(
            friction_force(
                float(v),
                self.coulomb,
                self.static,
                self.stribeck_velocity,
                self.viscous,
                self.smoothing_velocity,
            )
        )


@dataclass(frozen=True)
class EndStops:
    """Stiff spring-damper end stops beyond the stroke (:func:`end_stop_force`).

    Parameters
    ----------
    x_min, x_max : float
        Stroke limits of the rod position [m], ``x_min < x_max``.
    stiffness : float
        k_stop [N/m], > 0.
    damping : float
        c_stop [N s/m], >= 0.
    """

    x_min: float
    x_max: float
    stiffness: float = 1e8
    damping: float = 1e4

    def __post_init__(self):
        x_min = finite("x_min", self.x_min)
        x_max = finite("x_max", self.x_max)
        if not x_min < x_max:
            raise ParameterError(
                f"x_min must be < x_max, got x_min={self.x_min!r} m, x_max={self.x_max!r} m; "
                "swap them or widen the stroke",
                field="x_min",
                value=self.x_min,
            )
        object.__setattr__(self, "x_min", x_min)
        object.__setattr__(self, "x_max", x_max)
        object.__setattr__(self, "stiffness", positive("stiffness", self.stiffness, "N/m"))
        object.__setattr__(self, "damping", nonnegative("damping", self.damping, "N s/m"))


    def force(self, x1: float, x2: float) -> float:
        """End-stop force [N] at position x1 [m], velocity x2 [m/s]."""
        return float(
            end_stop_force(
                float(x1), float(x2), self.x_min, self.x_max, self.stiffness, self.damping
            )
        )
