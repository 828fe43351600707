"""Compiled plant dynamics: the load-pressure model (5) with the lumped uncertainties injected.

.. math::

    \\dot x_1 = x_2,\\qquad
    \\dot x_2 = \\theta_1 x_3 - \\theta_2 x_2 + \\Delta_1(t) - (F_L(t) + F_F(x_2))/m
    + \\mu(t),\\qquad
    \\dot x_3 = -\\theta_3 x_2 - \\theta_4 x_3 + \\theta_5 Q_L + \\Delta_2(t)

with the *true* theta (the nominal parameters times the mismatch factors). The sign of Delta_2:
(5) prints ``- Delta_2`` under the brace, but defines Delta_2 = -Delta theta_3 x_2 - Delta theta_4
x_3 and uses x_3-dot = ... + Delta_2 in (9) and (47); we follow (9)/(47), so Delta_2 enters with +.
Friction F_F = F_c tanh(x_2/v_s) + F_v x_2 (Coulomb smoothed over v_s, plus viscous) is optional.

The lumped uncertainties an observer sees are everything the nominal model does not contain:
Delta_1,total = x_2-dot - (theta_1^n x_3 - theta_2^n x_2) and Delta_2,total = x_3-dot -
(-theta_3^n x_2 - theta_4^n x_3 + theta_5^n Q_L); :func:`lumped_uncertainty` computes them and
they are what the simulator logs as the truth ``Delta1``, ``Delta2``.
"""

from __future__ import annotations

import math

from ehss import _layout as L
from ehss._jit import inline_law, law


@inline_law
def friction_force(v, Fc, Fv, vs):
    """Coulomb (smoothed by tanh over v_s) plus viscous friction [N]."""
    return Fc * math.tanh(v / vs) + Fv * v


@inline_law
def plant_deriv(X, Q_L, sv, P, I, dX):
    """Derivative of the plant block X[0:3] for the applied load flow Q_L [m^3/s], (5)."""
    x2 = X[L.X_X2]
    x3 = X[L.X_X3]
    a = P[L.P_TH1] * x3 - P[L.P_TH2] * x2 + sv[L.SV_DELTA1] + sv[L.SV_MU]
    F = sv[L.SV_FL]
    if I[L.I_FRICTION] == 1:
        F += friction_force(x2, P[L.P_FC], P[L.P_FV], P[L.P_FVS])
    dX[L.X_X1] = x2
    dX[L.X_X2] = a - F / P[L.P_MASS]
    dX[L.X_X3] = -P[L.P_TH3] * x2 - P[L.P_TH4] * x3 + P[L.P_TH5] * Q_L + sv[L.SV_DELTA2]


@law
def lumped_uncertainty(X, dX, Q_L, P):
    """(Delta_1, Delta_2) relative to the nominal design model, from the true derivative dX."""
    x2 = X[L.X_X2]
    x3 = X[L.X_X3]
    d1 = dX[L.X_X2] - (P[L.P_M_TH1] * x3 - P[L.P_M_TH2] * x2)
    d2 = dX[L.X_X3] - (-P[L.P_M_TH3] * x2 - P[L.P_M_TH4] * x3 + P[L.P_M_TH5] * Q_L)
    return d1, d2
