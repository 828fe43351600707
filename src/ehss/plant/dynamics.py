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

from ehss import _layout as L
from ehss._jit import inline_law, law
from ehss.plant.model import accel, pressure_rate
from ehss.plant.realistic import (
    end_stop_force,
    friction_force,
    spool_first_order_deriv,
    spool_second_order_deriv,
    two_chamber_deriv,
    valve_flows,
)
from ehss.plant.valve import flow_from_voltage


@inline_law
def plant_deriv(X, Q_cmd, u_cmd, sv, P, I, dX):
    """Derivative of the plant states for the commanded load flow Q_cmd [m^3/s] (input 'flow')
    or valve voltage u_cmd [V] (input 'valve'); returns the load flow actually delivered.

    Load-pressure model (5) (``I_PLANT = PLANT_LOAD_PRESSURE``): x3 = p_L is a state and the
    valve delivers (3). Two-chamber model (``PLANT_TWO_CHAMBER``, see
    :mod:`ehss.plant.realistic`): p1, p2 are states with rod-dependent volumes, the valve
    delivers Q1, Q2 through its two metering edges, and x3 = p1 - p2 is integrated alongside
    (its derivative is dp1 - dp2, so it stays equal to p1 - p2). Optional spool dynamics between
    the command and the effective opening, Coulomb + Stribeck + viscous friction and end stops.
    """
    x1 = X[L.X_X1]
    x2 = X[L.X_X2]
    x3 = X[L.X_X3]
    # valve opening
    u_eff = u_cmd
    spool = I[L.I_SPOOL]
    if spool == 1:
        u_eff = X[L.X_SP]
        dX[L.X_SP] = spool_first_order_deriv(u_eff, u_cmd, P[L.P_SP_TAU], P[L.P_UMAX])
    elif spool == 2:
        u_eff = X[L.X_SP]
        dX[L.X_SP], dX[L.X_DSP] = spool_second_order_deriv(
            u_eff, X[L.X_DSP], u_cmd, P[L.P_SP_W], P[L.P_SP_Z], P[L.P_UMAX]
        )
    # forces beyond (5): load, friction, end stops
    F = sv[L.SV_FL]
    if I[L.I_FRICTION] == 1:
        F += friction_force(x2, P[L.P_FC], P[L.P_FS], P[L.P_FSV], P[L.P_FV], P[L.P_FVS])
    if I[L.I_ENDSTOP] == 1:
        F += end_stop_force(x1, x2, P[L.P_XMIN], P[L.P_XMAX], P[L.P_KSTOP], P[L.P_CSTOP])
    dX[L.X_X1] = x2
    a = accel(P[L.P_TH1], P[L.P_TH2], x2, x3) + sv[L.SV_DELTA1] + sv[L.SV_MU]  # (5)
    if F != 0.0:  # skips a division per stage in the paper's study (no force terms)
        a -= F / P[L.P_MASS]
    dX[L.X_X2] = a
    if I[L.I_PLANT] == L.PLANT_TWO_CHAMBER:
        p1 = X[L.X_P1]
        p2 = X[L.X_P2]
        Q1, Q2 = valve_flows(u_eff, p1, p2, P[L.P_PS], P[L.P_PR], P[L.P_KQ])
        dp1, dp2 = two_chamber_deriv(
            x1, x2, p1, p2, Q1, Q2, P[L.P_AP], P[L.P_BETA], P[L.P_V0], P[L.P_CIL], P[L.P_CEL]
        )
        d2 = sv[L.SV_DELTA2]  # a lumped pressure-rate disturbance, split over the chambers
        dX[L.X_P1] = dp1 + 0.5 * d2
        dX[L.X_P2] = dp2 - 0.5 * d2
        dX[L.X_X3] = dX[L.X_P1] - dX[L.X_P2]
        return 0.5 * (Q1 + Q2)
    if I[L.I_VALVE] == 1:
        Qa = flow_from_voltage(u_eff, x3, P[L.P_PS], P[L.P_QR], P[L.P_UMAX], P[L.P_DPR])
    else:
        Qa = Q_cmd
    dX[L.X_X3] = pressure_rate(P[L.P_TH3], P[L.P_TH4], x2, x3) + P[L.P_TH5] * Qa + sv[L.SV_DELTA2]
    return Qa


@law
def lumped_uncertainty(X, dX, Q_L, P):
    """(Delta_1, Delta_2) relative to the nominal design model, from the true derivative dX."""
    x2 = X[L.X_X2]
    x3 = X[L.X_X3]
    d1 = dX[L.X_X2] - accel(P[L.P_M_TH1], P[L.P_M_TH2], x2, x3)
    d2 = dX[L.X_X3] - (pressure_rate(P[L.P_M_TH3], P[L.P_M_TH4], x2, x3) + P[L.P_M_TH5] * Q_L)
    return d1, d2
