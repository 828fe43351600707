"""Compiled observer laws: the ESMO with sign functions (8), with saturation functions (29) and
its copy (57) used by the RABC, and a linear extended state observer (ESO).

All three share the structure of the design model (5) plus output injections:

.. math::

    \\dot{\\hat x}_1 = \\hat x_2 + v_1,\\quad
    \\dot{\\hat x}_2 = \\theta_1 \\hat x_3 - \\theta_2 \\hat x_2 + v_2 + \\hat\\Delta_1,\\quad
    \\dot{\\hat x}_3 = -\\theta_3 \\hat x_2 - \\theta_4 \\hat x_3 + \\theta_5 Q_L + v_3
    + \\hat\\Delta_2,\\quad
    \\dot{\\hat\\Delta}_1 = r_1,\\quad \\dot{\\hat\\Delta}_2 = r_2

so one derivative function (:func:`observer_deriv`) serves every observer and only the injections
(:func:`observer_injections`) differ:

* ESMO (29)/(57): :math:`v_{2eq} = L_1 \\tilde y_1/(|\\tilde y_1| + \\delta_1)`,
  :math:`v_1 = v_{2eq}`,
  :math:`v_2 = L_2 v_{2eq}/(|v_{2eq}| + \\delta_2)`,
  :math:`v_3 = L_3 \\tilde y_3/(|\\tilde y_3| + \\delta_3)`, :math:`r_1 = L_4 v_2`,
  :math:`r_2 = L_5 v_3`. (57) equals (29) with p_L measured as x_3, so it is the same law.
* ESMO (8): :math:`v_1 = L_1\\,\\mathrm{sign}(\\tilde y_1)`,
  :math:`v_2 = L_2\\,\\mathrm{sign}(\\tilde y_2)`,
  :math:`v_3 = L_3\\,\\mathrm{sign}(\\tilde y_3)`, :math:`r_1 = L_4 v_2`, :math:`r_2 = L_5 v_3`.
  **Sign choice.** (8) prints :math:`-L_i\\,\\mathrm{sign}(\\cdot)` in the state equations, which
  is inconsistent with its own error dynamics (9) (that require +) and with (29); with the printed
  minus the estimation error is pushed away from zero. We use + (``signs='corrected'``); the printed
  signs remain selectable (``signs='paper'``) to show that they diverge. (8) needs the velocity
  error :math:`\\tilde x_2`; it is taken from the velocity signal the observer is given (the true
  x_2 in the paper's simulation, or differentiated x_1 on a bench).
* Linear ESO: the position chain has the characteristic polynomial :math:`(s+\\omega_o)^3`,
  :math:`v_1 = 3\\omega_o\\tilde y_1`, :math:`v_2 = 3\\omega_o^2 \\tilde y_1`,
  :math:`r_1 = \\omega_o^3 \\tilde y_1`; the pressure chain :math:`(s+\\omega_p)^2`,
  :math:`v_3 = 2\\omega_p \\tilde y_3`, :math:`r_2 = \\omega_p^2 \\tilde y_3`.
"""

from __future__ import annotations

import math

from ehss import _layout as L
from ehss._jit import inline_law, law


@inline_law
def _sign(v):
    if v > 0.0:
        return 1.0
    if v < 0.0:
        return -1.0
    return 0.0


@inline_law
def esmo_sat_injections(e1, e3, L1, L2, L3, L4, L5, d1, d2, d3, inj):
    """Injections of the ESMO with saturation functions (29) (and (57))."""
    v2eq = L1 * e1 / (abs(e1) + d1)
    v2 = L2 * v2eq / (abs(v2eq) + d2)
    v3 = L3 * e3 / (abs(e3) + d3)
    inj[L.O_V1] = v2eq
    inj[L.O_V2] = v2
    inj[L.O_V3] = v3
    inj[L.O_R1] = L4 * v2
    inj[L.O_R2] = L5 * v3


@inline_law
def esmo_sign_injections(e1, e2, e3, L1, L2, L3, L4, L5, paper_signs, inj):
    """Injections of the ESMO with sign functions (8) (corrected signs unless paper_signs)."""
    s = -1.0 if paper_signs else 1.0
    inj[L.O_V1] = s * L1 * _sign(e1)
    inj[L.O_V2] = s * L2 * _sign(e2)
    inj[L.O_V3] = s * L3 * _sign(e3)
    inj[L.O_R1] = L4 * L2 * _sign(e2)
    inj[L.O_R2] = L5 * L3 * _sign(e3)


@inline_law
def eso_injections(e1, e3, w, wp, inj):
    """Injections of the linear ESO with bandwidths w (position chain) and wp (pressure chain)."""
    inj[L.O_V1] = 3.0 * w * e1
    inj[L.O_V2] = 3.0 * w * w * e1
    inj[L.O_R1] = w * w * w * e1
    inj[L.O_V3] = 2.0 * wp * e3
    inj[L.O_R2] = wp * wp * e3


@inline_law
def observer_injections(kind, X, y1, y2, y3, P, paper_signs, inj):
    """Output injections of observer ``kind`` (OBS_*) from the measured y1 = x1 [m],
    y2 = x2 [m/s] (used by (8) only) and y3 = p_L [Pa]."""
    e1 = y1 - X[L.X_XH1]
    e3 = y3 - X[L.X_XH3]
    if kind == L.OBS_ESMO_SAT:
        esmo_sat_injections(
            e1, e3, P[L.P_L1], P[L.P_L2], P[L.P_L3], P[L.P_L4], P[L.P_L5],
            P[L.P_D1], P[L.P_D2], P[L.P_D3], inj,
        )
    elif kind == L.OBS_ESMO_SIGN:
        esmo_sign_injections(
            e1, y2 - X[L.X_XH2], e3, P[L.P_L1], P[L.P_L2], P[L.P_L3], P[L.P_L4], P[L.P_L5],
            paper_signs, inj,
        )
    elif kind == L.OBS_ESO:
        eso_injections(e1, e3, P[L.P_ESO_W], P[L.P_ESO_WP], inj)
    else:
        for i in range(L.NO):
            inj[i] = 0.0


@inline_law
def observer_deriv(X, Q_L, P, inj, dX):
    """Time derivative of the observer block of X given the injections and the load flow Q_L
    the observer believes was applied (the design model (5) with the nominal theta)."""
    th1 = P[L.P_M_TH1]
    th2 = P[L.P_M_TH2]
    th3 = P[L.P_M_TH3]
    th4 = P[L.P_M_TH4]
    th5 = P[L.P_M_TH5]
    xh2 = X[L.X_XH2]
    xh3 = X[L.X_XH3]
    dX[L.X_XH1] = xh2 + inj[L.O_V1]
    dX[L.X_XH2] = th1 * xh3 - th2 * xh2 + inj[L.O_V2] + X[L.X_DH1]
    dX[L.X_XH3] = -th3 * xh2 - th4 * xh3 + th5 * Q_L + inj[L.O_V3] + X[L.X_DH2]
    dX[L.X_DH1] = inj[L.O_R1]
    dX[L.X_DH2] = inj[L.O_R2]


@inline_law
def implicit_sat(r, c, d):
    """The e that solves e + c e/(|e| + d) = r (c >= 0, d > 0): the backward-Euler step of a
    saturation injection, unique because the left side is strictly increasing and odd."""
    a = abs(r)
    b = d + c - a
    q = math.sqrt(b * b + 4.0 * a * d)
    e = 2.0 * a * d / (b + q) if b >= 0.0 else 0.5 * (q - b)
    return e if r >= 0.0 else -e


@law
def esmo_sat_discrete_step(X, y1, y3, Q_L, T, P, inj):
    """One sample of the ESMO (29) at period T, semi-implicit: the design model by one RK4 step
    with the inputs held, the saturation injections by backward (implicit) Euler.

    Why. On a 1 ms target the experimental gains make the injections stiff far beyond T:
    the pressure chain linearises to s^2 + (L_3/delta_3) s + L_5 L_3/delta_3 (about 1.6e7 rad/s
    for L_3 = 30, L_5 = 4e9, delta_3 = 5e-4), so forward Euler turns the injection into a relay
    that pumps energy into x_hat_3, Delta_hat_2 and diverges. Evaluating the injections at the
    end of the step (Acary & Brogliato's implicit discretisation of sliding modes) makes each
    correction a monotone projection of the prediction onto the measurement, stable for any
    gain, and leaves the continuous-time law (29) unchanged as T -> 0. The model part is not
    stepped by forward Euler either: the design model's hydraulic resonance (sqrt(theta_1
    theta_3) ~ 227 rad/s, damping (theta_2 + theta_4)/2 ~ 10 1/s) grows by |1 + j w T| per
    step under forward Euler (about e^25 per second at 1 ms), faster than the weak velocity
    injection (L_2 = 0.8) can correct; RK4 is accurate there (w T ~ 0.23).

    Steps: prediction x_hat^- = RK4 step of f(x_hat, Q_L) + Delta_hat; position chain
    e_1 + T L_1 s_1(e_1) = y_1 - x_hat_1^- gives e_1^+, v_2eq = L_1 s_1(e_1^+),
    v_2 = L_2 s_2(v_2eq); pressure chain e_3 + T L_3 (1 + T L_5) s_3(e_3) = y_3 - x_hat_3^-
    gives e_3^+ and v_3 = L_3 s_3(e_3^+); then x_hat_1 = y_1 - e_1^+,
    x_hat_2 = x_hat_2^- + T v_2, Delta_hat_1 += T L_4 v_2, Delta_hat_2 += T L_5 v_3,
    x_hat_3 = y_3 - e_3^+ (= x_hat_3^- + T v_3 + T (Delta_hat_2^+ - Delta_hat_2)).
    """
    th1 = P[L.P_M_TH1]
    th2 = P[L.P_M_TH2]
    th3 = P[L.P_M_TH3]
    th4 = P[L.P_M_TH4]
    th5 = P[L.P_M_TH5]
    L1 = P[L.P_L1]
    L2 = P[L.P_L2]
    L3 = P[L.P_L3]
    L4 = P[L.P_L4]
    L5 = P[L.P_L5]
    d1 = P[L.P_D1]
    d2 = P[L.P_D2]
    d3 = P[L.P_D3]
    xh1 = X[L.X_XH1]
    xh2 = X[L.X_XH2]
    xh3 = X[L.X_XH3]
    dh1 = X[L.X_DH1]
    dh2 = X[L.X_DH2]
    # prediction: one RK4 step of the design model (5) with Delta_hat and Q_L held
    u3 = th5 * Q_L + dh2
    a1 = xh2
    a2 = th1 * xh3 - th2 * xh2 + dh1
    a3 = -th3 * xh2 - th4 * xh3 + u3
    h = 0.5 * T
    b2 = th1 * (xh3 + h * a3) - th2 * (xh2 + h * a2) + dh1
    b3 = -th3 * (xh2 + h * a2) - th4 * (xh3 + h * a3) + u3
    b1 = xh2 + h * a2
    c2 = th1 * (xh3 + h * b3) - th2 * (xh2 + h * b2) + dh1
    c3 = -th3 * (xh2 + h * b2) - th4 * (xh3 + h * b3) + u3
    c1 = xh2 + h * b2
    q2 = th1 * (xh3 + T * c3) - th2 * (xh2 + T * c2) + dh1
    q3 = -th3 * (xh2 + T * c2) - th4 * (xh3 + T * c3) + u3
    q1 = xh2 + T * c2
    p1 = xh1 + T / 6.0 * (a1 + 2.0 * b1 + 2.0 * c1 + q1)
    p2 = xh2 + T / 6.0 * (a2 + 2.0 * b2 + 2.0 * c2 + q2)
    p3 = xh3 + T / 6.0 * (a3 + 2.0 * b3 + 2.0 * c3 + q3)
    e1 = implicit_sat(y1 - p1, T * L1, d1)
    v2eq = L1 * e1 / (abs(e1) + d1)
    v2 = L2 * v2eq / (abs(v2eq) + d2)
    e3 = implicit_sat(y3 - p3, T * L3 * (1.0 + T * L5), d3)
    v3 = L3 * e3 / (abs(e3) + d3)
    X[L.X_XH1] = y1 - e1
    X[L.X_XH2] = p2 + T * v2
    X[L.X_XH3] = y3 - e3
    X[L.X_DH1] = dh1 + T * L4 * v2
    X[L.X_DH2] = dh2 + T * L5 * v3
    inj[L.O_V1] = v2eq
    inj[L.O_V2] = v2
    inj[L.O_V3] = v3
    inj[L.O_R1] = L4 * v2
    inj[L.O_R2] = L5 * v3
