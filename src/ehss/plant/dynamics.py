"""Compiled plant dynamics: the load-pressure model (5) with the lumped uncertainties injected.

.. math::

    \\dot x_1 = x_2,\\qquad
    \\dot x_2 = \\theta_1 x_3 - \\theta_2 x_2 + \\Delta_1(t) - (F_L(t) + F_F(x_2))/m
    + \\mu(t),\\qquad
    \\dot x_3 = -\\theta_3 x_2 - \\theta_4 x_3 + \\theta_5 Q_L + \\Delta_2(t)

with the *true* theta (the nominal parameters times the mismatch factors). The sign of Delta_2:
(5) prints ``- Delta_2`` under the brace, but defines Delta_2 = -Delta theta_3 x_2 - Delta theta_4
x_3 and uses x_3-dot = ... + Delta_2 in (9) and (47); we follow (9)/(47), so Delta_2 enters with +.
Friction F_F (Coulomb + Stribeck + viscous, :func:`ehss.plant.realistic.friction_force`) and end
stops are optional.

The lumped uncertainties an observer sees are everything the nominal model does not contain:
Delta_1,total = x_2-dot - (theta_1^n x_3 - theta_2^n x_2) and Delta_2,total = x_3-dot -
(-theta_3^n x_2 - theta_4^n x_3 + theta_5^n Q_L); :func:`lumped_uncertainty` computes them and
they are what the simulator logs as the truth ``Delta1``, ``Delta2``.
"""

from __future__ import annotations

from ehss.core.jit import inline_law, law
from ehss.plant import PLANT_I, PLANT_P, PLANT_TWO_CHAMBER
from ehss.plant.model import DESIGN_P, PLANT_X, accel, pressure_rate
from ehss.plant.realistic import (
    CAVITY_BAND_FRACTION,
    PLANT_EXTRA_X,
    Valve,
    bulk_modulus,
    cavity_rates,
    chamber_net_flows,
    chamber_volumes,
    end_stop_force,
    friction_force,
    spool_first_order_deriv,
    spool_second_order_deriv,
    valve_flows,
)
from ehss.plant.valve import flow_from_voltage
from ehss.signals import SV_DELTA1, SV_DELTA2, SV_FL, SV_MU

PA, IA, DA = PLANT_P.at, PLANT_I.at, DESIGN_P.at  # offsets (numba folds them to constants)
XA, XE = PLANT_X.at, PLANT_EXTRA_X.at


#: 1: :func:`plant_deriv` holds the terms of :mod:`ehss.plant.realistic` (spool, friction, end
#: stops, the two-chamber model), each taken where the switches I say; 0: the load-pressure
#: model (5) alone. A constant of each compiled copy: the loop of a scenario that uses none of
#: them is compiled with 0 (:mod:`ehss.simulation.family`), so numba prunes those branches and
#: compiles nothing of :mod:`ehss.plant.realistic` (the results are the same: the switches
#: would skip them).
REALISTIC = 1


@inline_law
def spool_and_forces(X, u_cmd, F, P, I, dX):
    """(u_eff, F): the valve opening after the spool's dynamics (their derivatives into dX) and
    the force F [N] with friction and end stops added, as the switches I say."""
    x1 = X[XA.x1]
    x2 = X[XA.x2]
    u_eff = u_cmd
    spool = I[IA.spool]
    if spool == 1:
        u_eff = X[XE.sp]
        dX[XE.sp] = spool_first_order_deriv(u_eff, u_cmd, P[PA.sp_tau], P[PA.sp_umax])
    elif spool == 2:
        u_eff = X[XE.sp]
        dX[XE.sp], dX[XE.dsp] = spool_second_order_deriv(
            u_eff, X[XE.dsp], u_cmd, P[PA.sp_w], P[PA.sp_z], P[PA.sp_umax]
        )
    if I[IA.friction] == 1:
        F += friction_force(x2, P[PA.fc], P[PA.fs], P[PA.fsv], P[PA.fv], P[PA.fvs])
    if I[IA.endstop] == 1:
        F += end_stop_force(x1, x2, P[PA.xmin], P[PA.xmax], P[PA.kstop], P[PA.cstop])
    return u_eff, F


@inline_law
def plant_deriv(X, Q_cmd, u_cmd, sv, P, I, dX):
    """Derivative of the plant states for the commanded load flow Q_cmd [m^3/s] (input 'flow')
    or valve voltage u_cmd [V] (input 'valve'); returns the load flow actually delivered.

    Load-pressure model (5) (``I_PLANT = PLANT_LOAD_PRESSURE``): x3 = p_L is a state and the
    valve delivers (3). Two-chamber model (``PLANT_TWO_CHAMBER``, see
    :mod:`ehss.plant.realistic`): p1, p2 are states with rod-dependent volumes, the valve
    delivers Q1, Q2 through its two metering edges, and x3 = p1 - p2 is integrated alongside
    (its derivative is dp1 - dp2, so it stays equal to p1 - p2); the bulk modulus is constant or
    falls with pressure (entrained air, :func:`~ehss.plant.realistic.bulk_modulus`) and a
    cavitation floor holds each chamber at or above the vapour pressure
    (:func:`~ehss.plant.realistic.cavity_rates`). Optional spool dynamics between the command
    and the effective opening (saturating at the spool's own ``u_max``; the valve clamps the
    opening to its range in :func:`~ehss.plant.realistic.valve_flows`), Coulomb + Stribeck +
    viscous friction and end stops.
    """
    x1 = X[XA.x1]
    x2 = X[XA.x2]
    x3 = X[XA.x3]
    # valve opening and the forces beyond (5): load, friction, end stops
    u_eff = u_cmd
    F = sv[SV_FL]
    if REALISTIC == 1:
        u_eff, F = spool_and_forces(X, u_cmd, F, P, I, dX)
    dX[XA.x1] = x2
    a = accel(P[PA.th1], P[PA.th2], x2, x3) + sv[SV_DELTA1] + sv[SV_MU]  # (5)
    if F != 0.0:  # skips a division per stage in the paper's study (no force terms)
        a -= F / P[PA.mass]
    dX[XA.x2] = a
    if REALISTIC == 1 and I[IA.plant] == PLANT_TWO_CHAMBER:
        p1 = X[XE.p1]
        p2 = X[XE.p2]
        Q1, Q2 = valve_flows(u_eff, p1, p2, Valve(P[PA.ps], P[PA.pr], P[PA.kq], P[PA.umax],
                                                  P[PA.ptr], P[PA.ulap]))
        V1, V2 = chamber_volumes(x1, P[PA.ap], P[PA.v0])
        n1, n2 = chamber_net_flows(x2, p1, p2, Q1, Q2, P[PA.ap], P[PA.cil], P[PA.cel])
        b1 = P[PA.beta]
        b2 = b1
        if I[IA.fluid] == 1:  # entrained air: the modulus falls with pressure
            b1 = bulk_modulus(p1, P[PA.beta], P[PA.air], P[PA.patm], P[PA.pvap])
            b2 = bulk_modulus(p2, P[PA.beta], P[PA.air], P[PA.patm], P[PA.pvap])
        d2 = sv[SV_DELTA2]  # a lumped pressure-rate disturbance, split over the chambers
        if I[IA.cavitation] == 1:
            band = CAVITY_BAND_FRACTION * P[PA.v0]
            dp1, dX[XE.vc1] = cavity_rates(p1, X[XE.vc1], n1 + 0.5 * d2 * V1 / b1, b1, V1,
                                           P[PA.pvap], band)
            dp2, dX[XE.vc2] = cavity_rates(p2, X[XE.vc2], n2 - 0.5 * d2 * V2 / b2, b2, V2,
                                           P[PA.pvap], band)
            dX[XE.p1] = dp1
            dX[XE.p2] = dp2
        else:
            dX[XE.p1] = b1 / V1 * n1 + 0.5 * d2
            dX[XE.p2] = b2 / V2 * n2 - 0.5 * d2
        dX[XA.x3] = dX[XE.p1] - dX[XE.p2]
        return 0.5 * (Q1 + Q2)
    if I[IA.valve] == 1:
        Qa = flow_from_voltage(u_eff, x3, P[PA.ps], P[PA.qr], P[PA.umax], P[PA.dpr])
    else:
        Qa = Q_cmd
    dX[XA.x3] = pressure_rate(P[PA.th3], P[PA.th4], x2, x3) + P[PA.th5] * Qa + sv[SV_DELTA2]
    return Qa


plant_deriv_call = law(plant_deriv.py_func)
""":func:`plant_deriv` compiled as a function of its own, not inlined: what the sampled-data loop
calls once a step (so that loop does not compile a second inlined copy of the plant) and what
:class:`ehss.realtime.SimulatedBench` calls from Python."""


@law
def lumped_uncertainty(X, dX, Q_L, P):
    """(Delta_1, Delta_2) relative to the nominal design model, from the true derivative dX."""
    x2 = X[XA.x2]
    x3 = X[XA.x3]
    d1 = dX[XA.x2] - accel(P[DA.m_th1], P[DA.m_th2], x2, x3)
    d2 = dX[XA.x3] - (pressure_rate(P[DA.m_th3], P[DA.m_th4], x2, x3) + P[DA.m_th5] * Q_L)
    return d1, d2
