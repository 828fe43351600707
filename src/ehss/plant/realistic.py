"""Realistic plant options: two-chamber hydraulics, valve edges, spool dynamics, friction, stops.

The paper's model (1)-(5) lumps the two chambers into the load pressure :math:`p_L = p_1 - p_2`,
drives it with the load flow :math:`Q_L` of (3)/(4), ignores the spool dynamics and names the
friction :math:`F_F` without a model. This module provides the pieces of a more realistic true
plant, each as a compiled pure function of explicit scalars, plus validated parameter classes:

* :func:`valve_flows`: the two chamber flows :math:`Q_1, Q_2` of a symmetric 4-way valve, every
  land a bidirectional orifice (:func:`orifice_root`), zero-lapped by default (optionally
  underlapped), consistent with (3)/(4);
* :func:`two_chamber_deriv`: the pressure build-up in each chamber (reduces to (2)/(5));
* :func:`bulk_modulus`: the effective bulk modulus of oil with entrained air (falls with
  pressure), and :func:`cavity_rates`: the cavitation floor at the vapour pressure;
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
M. Jelali, A. Kroll, *Hydraulic Servo-systems: Modelling, Identification and Control*,
Springer, 2003 (four-land valve with underlap, Sect. 3.3; effective bulk modulus, Sect. 3.1).
H. Gholizadeh, R. Burton, G. Schoenau, "Fluid bulk modulus: a literature survey", Int. J.
Fluid Power 12(3), 2011 (entrained-air models of the effective bulk modulus).
MathWorks, Simscape Fluids, "Isothermal Liquid Properties (IL)" (entrained air, vapour
pressure) and "Orifice (IL)" (laminar-turbulent transition of an orifice).
B. Armstrong-Helouvry, P. Dupont, C. Canudas de Wit, "A survey of models, analysis tools and
compensation methods for the control of machines with friction", Automatica 30(7), 1994.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

from ehss.core.jit import njit
from ehss.core.slots import Slot, declare
from ehss.core.validate import choice, finite, nonnegative, positive
from ehss.errors import ParameterError

__all__ = [
    "PLANT_EXTRA_X",
    "P_ATM",
    "V_MIN_FRACTION",
    "CAVITY_BAND_FRACTION",
    "Chambers",
    "EndStops",
    "Fluid",
    "Friction",
    "SpoolDynamics",
    "TwoChamberParameters",
    "Valve",
    "bulk_modulus",
    "cavity_rates",
    "chamber_net_flows",
    "chamber_volumes",
    "orifice_root",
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

#: The cavity volume over which a collapsing vapour cavity hands over to pressure build-up in
#: :func:`cavity_rates`, as a fraction of V0 [-] (1.9e-9 m^3 with Table 1: about 40 times the
#: forward-difference increment a stiff integrator takes on a cavity volume of 0).
CAVITY_BAND_FRACTION = 1e-5

#: The states this module's models add to the joint state X (after the plant's x1, x2, x3).
PLANT_EXTRA_X = declare("X", "plant.extra", "plant", (
    Slot("p1", "Pa", "chamber 1 pressure (two-chamber model; then x3 = p1 - p2)"),
    Slot("p2", "Pa", "chamber 2 pressure (two-chamber model)"),
    Slot("sp", "V", "spool: effective opening u_eff"),
    Slot("dsp", "V/s", "spool: rate of the effective opening"),
    Slot("vc1", "m^3", "cavity (vapour) volume in chamber 1 (cavitation floor)"),
    Slot("vc2", "m^3", "cavity (vapour) volume in chamber 2 (cavitation floor)"),
))

#: Atmospheric pressure [Pa]: the model's pressures are gauge (p_r = 0 is the tank).
P_ATM = 101325.0


# ----------------------------------------------------------------------------- valve
@njit(cache=True, inline="always")
def orifice_root(dp, p_tr):
    """The pressure term of a bidirectional turbulent orifice, :math:`\\mathrm{sign}(\\Delta p)
    \\sqrt{|\\Delta p|}` [Pa^0.5], regularised below the transition pressure ``p_tr`` [Pa].

    For :math:`|\\Delta p| \\ge p_{tr}` it is exactly the textbook square root (Merritt, Sect.
    5); inside, the odd cubic :math:`\\sqrt{p_{tr}}\\,(\\tfrac54 x - \\tfrac14 x^3)`,
    :math:`x = \\Delta p/p_{tr}`, which matches value and slope at :math:`|x| = 1` (C1), is
    monotone, and has the finite slope :math:`\\tfrac54/\\sqrt{p_{tr}}` at
    :math:`\\Delta p = 0` (the square root's is infinite), so the Jacobian the stiff integrator
    needs stays finite. Physically the cubic stands for the laminar flow of a nearly equalised
    land (Simscape's "Orifice (IL)" uses the same idea with a critical Reynolds number); the
    default ``p_tr`` (:class:`TwoChamberParameters`) is a numerical regularisation, far below
    every operating pressure drop. A NaN ``dp`` gives NaN (the kernel's check reports it).

    Error bound: the cubic differs from the square root only inside the band, by at most
    :math:`\\max_{0 \\le x \\le 1} |\\sqrt x - \\tfrac54 x + \\tfrac14 x^3|\\,\\sqrt{p_{tr}} =
    0.2011\\sqrt{p_{tr}}` (at :math:`x = 0.165`), so a land of opening :math:`a` carries at
    most :math:`0.2011\\,K a \\sqrt{p_{tr}}` [m^3/s] more or less than the textbook orifice,
    and only while its drop is within :math:`p_{tr}` of zero; where that flow is balanced
    (a chamber held at supply or tank pressure) the pressure it settles at moves by less than
    :math:`p_{tr}`. With the default ``p_tr`` = 1 Pa the two-chamber plant is within 4e-8 of
    the textbook model in relative pressure on a reversal and an end-stop run (1e4 Pa, the old
    default: 4e-5 and 4e-4; tests/test_orifice_textbook.py).
    """
    if dp >= p_tr:
        return math.sqrt(dp)
    if dp <= -p_tr:
        return -math.sqrt(-dp)
    x = dp / p_tr
    return math.sqrt(p_tr) * x * (1.25 - 0.25 * x * x)


class Valve(NamedTuple):
    """The metering parameters of the 4-way valve (:func:`valve_flows`)."""

    ps: float  #: supply pressure [Pa]
    pr: float  #: return pressure [Pa]
    Kq: float  #: load-flow gain Q_r/(u_max sqrt(dp_r)) [m^3/(s V sqrt(Pa))]
    u_max: float  #: the valve's range of opening [V]
    p_tr: float  #: transition pressure of :func:`orifice_root` [Pa]
    u_lap: float  #: underlap of each land [V] (0: critically centred)


@njit(cache=True)
def valve_flows(u_eff, p1, p2, valve):
    """Chamber flows of a symmetric 4-way valve (:class:`Valve` ``valve``: ``ps``, ``pr``,
    ``Kq``, ``u_max``, ``p_tr``, ``u_lap``), consistent with (3)/(4); every land is a
    bidirectional orifice.

    The opening ``u_eff`` [V] is clamped to the valve's range ``[-u_max, u_max]`` here, the one
    place the plant clamps it. With :math:`K = \\sqrt{2} K_q`, the land openings
    :math:`a_+ = \\max(u + u_{lap}, 0)` (supply to chamber 1, chamber 2 to return) and
    :math:`a_- = \\max(-u + u_{lap}, 0)` (chamber 1 to return, supply to chamber 2), and
    :math:`r(\\Delta p)` = :func:`orifice_root`:

    .. math::

        Q_1 = K\\,(a_+ r(p_s - p_1) - a_- r(p_1 - p_r)),\\qquad
        Q_2 = K\\,(a_+ r(p_2 - p_r) - a_- r(p_s - p_2))

    ``Q1`` flows into chamber 1, ``Q2`` out of chamber 2 [m^3/s]. ``u_lap`` [V] is the underlap
    of each land in volts of opening (Jelali & Kroll, Sect. 3.3): 0 is the critically-centred
    (zero-lap) valve of (3), the default; ``u_lap > 0`` opens all four lands by ``u_lap`` at
    null, which gives the centre leakage flow and the doubled flow gain around null of an
    underlapped valve. ``Kq`` is the load-flow gain :math:`Q_r/(u_{max}\\sqrt{\\Delta p_r})` of
    :attr:`~ehss.plant.parameters.HydraulicParameters.valve_gain`. For a zero-lap valve with
    :math:`u \\ge 0` this is :math:`Q_1 = K u\\, r(p_s - p_1)`, :math:`Q_2 = K u\\, r(p_2 - p_r)`;
    on the symmetric split :math:`p_{1,2} = (p_s \\pm p_L)/2`, :math:`p_r = 0` both lands see
    :math:`(p_s - \\mathrm{sign}(u) p_L)/2`, so (for drops above ``p_tr``)

    .. math::

        Q_L = \\frac{Q_1 + Q_2}{2} = \\sqrt 2 K_q u \\sqrt{\\frac{p_s - \\mathrm{sign}(u) p_L}{2}}
            = Q_r \\frac{u}{u_{max}} \\sqrt{\\frac{p_s - \\mathrm{sign}(u) p_L}{\\Delta p_r}}.

    A reversed drop reverses the flow through the land (a chamber above supply pressure
    pushes oil back into the supply line; a chamber below tank pressure draws oil from the
    return line), as in a real valve; it is never a check valve.
    """
    ps, pr, Kq, u_max, p_tr, u_lap = valve
    u = spool_opening(u_eff, u_max)
    ap = u + u_lap
    am = u_lap - u
    ap = ap if ap > 0.0 else 0.0
    am = am if am > 0.0 else 0.0
    k = _SQRT2 * Kq
    Q1 = k * (ap * orifice_root(ps - p1, p_tr) - am * orifice_root(p1 - pr, p_tr))
    Q2 = k * (ap * orifice_root(p2 - pr, p_tr) - am * orifice_root(ps - p2, p_tr))
    return Q1, Q2


# ----------------------------------------------------------------------------- chambers
@njit(cache=True)
def chamber_volumes(x1, Ap, V0):
    """Chamber volumes ``(V1, V2) = (V0 + Ap x1, V0 - Ap x1)`` [m^3], each at least
    ``V_MIN_FRACTION * V0``."""
    vmin = V_MIN_FRACTION * V0
    return max(V0 + Ap * x1, vmin), max(V0 - Ap * x1, vmin)


class Chambers(NamedTuple):
    """The cylinder's two chambers (:func:`two_chamber_deriv`)."""

    Ap: float  #: piston area [m^2]
    beta_e: float  #: bulk modulus [Pa]
    V0: float  #: volume of each chamber with the rod centred [m^3]
    Cil: float  #: internal leakage coefficient [m^3/(s Pa)]
    Cel: float  #: external leakage coefficient [m^3/(s Pa)]


@njit(cache=True)
def two_chamber_deriv(x1, x2, p1, p2, Q1, Q2, cyl):
    """Pressure rates ``(dp1, dp2)`` [Pa/s] of the two chambers (flow continuity, cf. (2)) of
    the :class:`Chambers` ``cyl`` (``Ap``, ``beta_e``, ``V0``, ``Cil``, ``Cel``).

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
    Ap, beta_e, V0, Cil, Cel = cyl
    V1, V2 = chamber_volumes(x1, Ap, V0)
    n1, n2 = chamber_net_flows(x2, p1, p2, Q1, Q2, Ap, Cil, Cel)
    return beta_e / V1 * n1, beta_e / V2 * n2


@njit(cache=True)
def chamber_net_flows(x2, p1, p2, Q1, Q2, Ap, Cil, Cel):
    """Net oil flow into each chamber less its volume growth [m^3/s] (the brackets of
    :func:`two_chamber_deriv`): ``n1 = Q1 - Ap x2 - Cil (p1 - p2) - Cel p1``,
    ``n2 = -Q2 + Ap x2 + Cil (p1 - p2) - Cel p2``; each chamber's pressure rate is
    ``beta(p)/V * n``."""
    q_leak = Cil * (p1 - p2)
    return Q1 - Ap * x2 - q_leak - Cel * p1, -Q2 + Ap * x2 + q_leak - Cel * p2


# ----------------------------------------------------------------------------- fluid
@njit(cache=True)
def bulk_modulus(p, beta_l, alpha, p_atm, p_floor):
    """Effective bulk modulus [Pa] of oil carrying the volume fraction ``alpha`` of entrained
    (undissolved) air at atmospheric pressure, at the gauge pressure ``p`` [Pa].

    The isothermal entrained-air model (Gholizadeh, Burton & Schoenau 2011, Sect. 3; Simscape
    Fluids' isothermal liquid with entrained air, polytropic index 1; Jelali & Kroll, Sect.
    3.1): per unit volume of liquid the mixture holds the air volume
    :math:`\\alpha\\, p_{atm}/p_a` at the absolute pressure :math:`p_a = p + p_{atm}`, so
    :math:`-dV/dp = V_l/\\beta_l + \\alpha V_l p_{atm}/p_a^2` and

    .. math::

        \\beta(p) = \\beta_l \\frac{1 + \\alpha p_{atm}/p_a}
                                {1 + \\alpha \\beta_l p_{atm}/p_a^2}.

    It tends to the liquid's ``beta_l`` at high pressure and falls steeply towards vacuum
    (about :math:`p_a` itself there: the air dominates). ``alpha = 0`` gives ``beta_l``
    exactly. The pressure is taken at least ``p_floor`` (the vapour pressure, gauge; see
    :func:`cavity_rates`), so the modulus stays positive and finite for any state.
    """
    pa = (p if p > p_floor else p_floor) + p_atm
    r = alpha * p_atm / pa
    return beta_l * (1.0 + r) / (1.0 + r * beta_l / pa)


@njit(cache=True)
def cavity_rates(p, vc, net, beta, V, p_floor, v_band):
    """Pressure rate [Pa/s] and cavity-volume rate [m^3/s] of a chamber with a cavitation floor.

    ``net`` is the chamber's net inflow (:func:`chamber_net_flows`), ``beta`` its bulk modulus
    (:func:`bulk_modulus`), ``V`` its volume [m^3], ``vc`` [m^3] the vapour cavity in it,
    ``p_floor`` the vapour pressure (gauge), ``v_band`` [m^3] the cavity volume over which a
    collapsing cavity hands over to pressure build-up (:data:`CAVITY_BAND_FRACTION` of V0).

    * At or below the vapour pressure and losing oil (``p <= p_floor``, ``net < 0``), the
      pressure is held and the imbalance opens the cavity: ``(0, -net)``.
    * Without a cavity (``vc <= 0``) the pressure builds: ``(beta/V net, 0)``.
    * With one, above the vapour pressure and losing oil, the oil that fills ``V - vc``
      expands first and the cavity keeps its volume: ``(beta/(V - vc) net, 0)`` (a cavity
      grows only at the vapour pressure).
    * With one, gaining oil, the share ``w = min(vc/v_band, 1)`` of the inflow fills the
      cavity and the rest compresses the oil: ``((1 - w) beta/(V - vc) net, -w net)``; a
      cavity wider than ``v_band`` holds the pressure, as at the floor.

    This keeps every chamber at or above its vapour pressure (up to one integration step's
    overshoot), conserves the oil exactly (``(V - vc) dp/beta + dV/dt - dvc/dt`` is the port
    flow in each case), and the cavity that a rebound opens has to be refilled before the
    pressure rises (a lumped vapour-cavity model, as in column-separation models of water
    hammer). The rates are continuous in ``vc`` (and in ``net``): a hard switch at ``vc = 0``
    (pressure held for any cavity, however small) made them jump by ``beta/V net`` there, and
    since a chamber without a cavity sits exactly on ``vc = 0``, a finite-difference Jacobian
    (``method='radau'``) saw entries of 1e18 and the stiff integrator's step collapsed; a
    cavity that grew above the vapour pressure would let a Newton iterate's stray
    ``vc > 0`` open a cavity at supply pressure. The one switch left is the floor itself.
    """
    if p <= p_floor and net < 0.0:
        return 0.0, -net
    if vc <= 0.0:
        return beta / V * net, 0.0
    if net <= 0.0:
        return beta / (V - vc) * net, 0.0
    w = vc / v_band if vc < v_band else 1.0
    return (1.0 - w) * beta / (V - vc) * net, -w * net


# ----------------------------------------------------------------------------- spool
@njit(cache=True, inline="always")
def spool_opening(u_eff, u_max):
    """The effective opening used by the flows: ``u_eff`` clamped to ``[-u_max, u_max]`` [V].

    The one definition of the clamp: :func:`valve_flows` applies it with the valve's range
    (Table 1's u_max), the spool models with the spool's own ``SpoolDynamics.u_max``."""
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
    uc = spool_opening(u_cmd, u_max)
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
    uc = spool_opening(u_cmd, u_max)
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
class Fluid:
    """The oil of the two-chamber model: its bulk modulus and cavitation.

    Parameters
    ----------
    bulk_modulus : {'constant', 'entrained_air'}
        'constant': the plant's :math:`\\beta_e` at every pressure (the modulus of (2)/(5));
        'entrained_air': :func:`bulk_modulus` with the plant's :math:`\\beta_e` as the liquid's
        modulus and ``air_fraction`` of entrained air.
    air_fraction : float
        Volume fraction of entrained air at atmospheric pressure [-], in [0, 0.5).
    cavitation : bool
        Hold each chamber at or above ``vapour_pressure`` (:func:`cavity_rates`).
    vapour_pressure : float
        Absolute pressure [Pa] below which the oil cavitates, > 0 (2 kPa: the order of the
        vapour pressure of mineral oil's volatile fractions; the gaseous air release begins
        higher, which the entrained-air modulus already covers).
    """

    bulk_modulus: str = "constant"
    air_fraction: float = 0.0
    cavitation: bool = True
    vapour_pressure: float = 2e3

    def __post_init__(self):
        choice("bulk_modulus", self.bulk_modulus, ("constant", "entrained_air"))
        a = nonnegative("air_fraction", self.air_fraction)
        if a >= 0.5:
            raise ParameterError(
                f"air_fraction must be below 0.5 (a volume fraction of entrained air), got {a!r}",
                field="air_fraction", value=a)
        object.__setattr__(self, "air_fraction", a)
        if not isinstance(self.cavitation, bool):
            raise ParameterError(f"cavitation must be true or false, got {self.cavitation!r}",
                                 field="cavitation", value=self.cavitation)
        pv = positive("vapour_pressure", self.vapour_pressure, "Pa")
        if pv >= P_ATM:
            raise ParameterError(
                f"vapour_pressure is absolute and must be below atmospheric ({P_ATM} Pa), got "
                f"{pv!r} Pa", field="vapour_pressure", value=pv)
        object.__setattr__(self, "vapour_pressure", pv)

    @property
    def floor_gauge(self) -> float:
        """The vapour pressure as a gauge pressure [Pa] (negative)."""
        return self.vapour_pressure - P_ATM

    def modulus(self, p: float, beta_l: float) -> float:
        """Effective bulk modulus [Pa] at gauge pressure ``p`` for liquid modulus ``beta_l``."""
        alpha = self.air_fraction if self.bulk_modulus == "entrained_air" else 0.0
        return float(bulk_modulus(float(p), float(beta_l), alpha, P_ATM, self.floor_gauge))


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
    stroke : float or None
        Cylinder stroke [m]; the rod moves in [-stroke/2, stroke/2] around the centre. ``None``
        means ``V0/A_p`` (:meth:`resolved_stroke`): at either end the compressed chamber keeps
        half its centred volume as dead volume (ports, hoses, manifold). The paper gives no
        stroke; with Table 1 this is 0.101 m, i.e. +-50.5 mm, the span of the bench's
        +-50 mm displacement sensor. ``A_p stroke/2`` must stay below ``V0``.
    end_stops : bool
        Hard stops at +-stroke/2 (:class:`EndStops` defaults) unless
        :attr:`ehss.plant.Plant.end_stops` gives others; False: none.
    transition_pressure : float
        ``p_tr`` of :func:`orifice_root` [Pa], > 0: below this drop a land's flow is the
        regularising cubic, within 0.2011 K a sqrt(p_tr) of the textbook orifice (see
        :func:`orifice_root`). The default 1 Pa makes the plant the textbook two-chamber model
        to about 4e-8 in relative pressure while the land's slope at zero drop stays finite
        (1.25/sqrt(p_tr)) for the stiff integrator. A fixed-step RK4 at a coarse step may
        need a wider band to resolve a land near zero drop (the simulated bench at dt = 1e-4 s
        keeps 1e4 Pa, :data:`ehss.paper.bench_setup.TRANSITION_PRESSURE`, which says why).
    underlap : float
        Underlap of each land [V of opening], >= 0 (:func:`valve_flows`); 0: the zero-lap valve.
    fluid : Fluid
        Bulk modulus model and cavitation floor.
    """

    V0: float | None = None
    p_r: float = 0.0
    C_el: float = 0.0
    stroke: float | None = None
    end_stops: bool = True
    transition_pressure: float = 1.0
    underlap: float = 0.0
    fluid: Fluid = field(default_factory=Fluid)

    def __post_init__(self):
        if self.V0 is not None:
            object.__setattr__(self, "V0", positive("V0", self.V0, "m^3"))
        object.__setattr__(self, "p_r", nonnegative("p_r", self.p_r, "Pa"))
        object.__setattr__(self, "C_el", nonnegative("C_el", self.C_el, "m^3/(s Pa)"))
        if self.stroke is not None:
            object.__setattr__(self, "stroke", positive("stroke", self.stroke, "m"))
        if not isinstance(self.end_stops, bool):
            raise ParameterError(f"end_stops must be true or false, got {self.end_stops!r}",
                                 field="end_stops", value=self.end_stops)
        object.__setattr__(self, "transition_pressure",
                           positive("transition_pressure", self.transition_pressure, "Pa"))
        object.__setattr__(self, "underlap", nonnegative("underlap", self.underlap, "V"))
        if not isinstance(self.fluid, Fluid):
            raise ParameterError("fluid must be a Fluid", field="fluid", value=self.fluid)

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

    def resolved_stroke(self, V_t: float, A_p: float) -> float:
        """``stroke`` if given, else ``V0/A_p`` [m]; checked against the chamber volume."""
        V0 = self.resolved_V0(V_t)
        s = self.stroke if self.stroke is not None else V0 / A_p
        if A_p * s / 2.0 >= V0:
            raise ParameterError(
                f"stroke {s!r} m empties a chamber before the end stop (A_p stroke/2 = "
                f"{A_p * s / 2.0!r} m^3 >= V0 = {V0!r} m^3); shorten the stroke or enlarge V0",
                field="stroke", value=self.stroke)
        return s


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


    @classmethod
    def from_stroke(cls, stroke: float) -> EndStops:
        """Stops at +-stroke/2 with the default contact (stiffness 1e8 N/m, damping 1e4 N s/m).

        Contact model (:func:`end_stop_force`): a unilateral spring-damper that only pushes.
        With the bench's 500 kg the contact frequency is sqrt(k/m) = 447 rad/s, the damping
        ratio c/(2 sqrt(k m)) = 0.022, the coefficient of restitution about 0.93, and a 10 kN
        push penetrates 0.1 mm: a steel stop without end cushioning."""
        return cls(x_min=-0.5 * stroke, x_max=0.5 * stroke)

    def force(self, x1: float, x2: float) -> float:
        """End-stop force [N] at position x1 [m], velocity x2 [m/s]."""
        return float(
            end_stop_force(
                float(x1), float(x2), self.x_min, self.x_max, self.stiffness, self.damping
            )
        )
