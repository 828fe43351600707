"""Compiled control laws: BC (Sect. 4 i), OCNCS (31) with or without Delta_hat (Sect. 4 ii/iv),
ESMO-based RABC (57)-(58) (Sect. 4 iii) and a PID position controller.

Every law is a pure function of the fed state (x1, x2, x3), the disturbance estimates, the
reference and its derivatives, the controller's own state (command filters, adaptive estimates,
PID integral) and the parameter vector; it returns Q_L [m^3/s] and writes its internal terms
(z_1..z_3, alpha_1, alpha_2, their derivatives, the barrier term) to ``aux``.

Virtual-control derivatives (``I[I_DERIV]``)
--------------------------------------------
``analytic``
    Chain rule on the design model with the available estimates: x1-dot = x2,
    x2-dot = theta_1 x3 - theta_2 x2 + Delta_hat_1 (and, when ``I_EST_RATE`` is set,
    Delta_hat_1-dot from the observer's own injection (29)). This is implementable on a bench
    because everything it uses is measured or estimated.
``numeric``
    Backward difference of the virtual control against its value at the last control instant
    (what a Simulink Derivative block computes); zero at the first instant.
``filter``
    A second-order command filter alpha_c'' = w_f^2 (alpha - alpha_c) - 2 zeta_f w_f alpha_c'
    whose output rate alpha_c' replaces alpha-dot (command-filtered backstepping). The tracking
    errors z_2, z_3 still use the unfiltered alpha_1, alpha_2.

Sign corrections (``I[I_SIGNS]`` = 0, the default)
--------------------------------------------------
The BC of Sect. 4 i is printed as alpha_2 = (k2 z2 + z1 + theta_2 x2 + alpha_1-dot)/theta_1 and
Q_L = (theta_1 z2 + k3 z3 + alpha_2-dot + theta_3 x2 + theta_4 x3)/theta_5. With V = (z1^2 + z2^2 +
z3^2)/2 these signs give z2-dot = +k2 z2 + ... and z3-dot = +k3 z3 + 2 theta_1 z2 + ..., an
unstable loop. The standard backstepping law that makes V-dot = -k1 z1^2 - k2 z2^2 - k3 z3^2 is

    alpha_1 = -k1 z1 + y_d-dot
    alpha_2 = (theta_2 x2 - k2 z2 - z1 + alpha_1-dot) / theta_1
    Q_L     = (theta_3 x2 + theta_4 x3 + alpha_2-dot - k3 z3 - theta_1 z2) / theta_5

i.e. (31) with the barrier replaced by the quadratic function. (58) prints +theta_1 z2 in Q_L; the
cross term theta_1 z2 z3 left by step 2 is cancelled only by -theta_1 z2, so that sign is corrected
too. ``signs='paper'`` reproduces the printed formulas.

RABC reconstruction (57)-(58)
-----------------------------
(58) leaves x_pr, alpha_1, alpha_2, phi_2..phi_4 and alpha_2c undefined. Reconstructed from
adaptive backstepping with theta_2, theta_3, theta_4 uncertain and theta_1, theta_5 known:

* x_pr is the position reference y_d; z1 = x1 - y_d, alpha_1 = -k1 z1 + y_d-dot.
* alpha_2 = (theta_hat_2 x2 - k2 z2 - z1 + alpha_1-dot - Delta_hat_1)/theta_1, so that
  z2-dot = theta_1 z3 - k2 z2 - z1 - theta_tilde_2 x2 + Delta_tilde_1
  (theta_tilde = theta - theta_hat).
* Q_L = (-k3 z3 - theta_1 z2 + theta_hat_3 x2 + theta_hat_4 x3 - Delta_hat_2 + alpha_2c-dot)/theta_5
  with alpha_2c-dot the derivative of alpha_2 from the selected mode (the command filter's output
  in mode ``filter``, which is what the subscript c denotes), so that
  z3-dot = -k3 z3 - theta_1 z2 - theta_tilde_3 x2 - theta_tilde_4 x3 + Delta_tilde_2 + eps_f,
  eps_f = alpha_2c-dot - alpha_2-dot.
* With V = (z1^2 + z2^2 + z3^2)/2 + sum_i theta_tilde_i^2/(2 tau_i), the adaptation laws
  theta_hat_i-dot = tau_i phi_i with phi_2 = -x2 z2, phi_3 = -x2 z3, phi_4 = -x3 z3 cancel every
  theta_tilde term and leave V-dot = -k1 z1^2 - k2 z2^2 - k3 z3^2 + z2 Delta_tilde_1
  + z3 (Delta_tilde_2 + eps_f), i.e. input-to-state stability with respect to the observer errors
  (which the ESMO drives to a small ball, (20)-(27)) and the filter error eps_f (zero in mode
  ``analytic``). "Robust" is provided by a projection that keeps theta_hat_i inside
  nominal * (1 +- P_THPROJ), which preserves the V-dot bound (the projected update never
  increases theta_tilde^2).

OCNCS (31)
----------
z1 = x1 - y_d, alpha_1 = -k1 z1 (k_b^2 - z1^2) + y_d-dot,
alpha_2 = (theta_2 x2 - k2 z2 + alpha_1-dot - z1/(k_b^2 - z1^2) - Delta_hat_1)/theta_1,
Q_L = (theta_3 x2 + theta_4 x3 - Delta_hat_2 + alpha_2-dot - k3 z3 - theta_1 z2)/theta_5;
with the BLF (33) the closed loop satisfies (49).
The law is undefined for |z1| >= k_b. The simulator refuses to start there and, by default, stops
when the bound is reached; in ``record`` mode it continues with z1 clipped to +-(1 - eps) k_b
inside the law (a saturated barrier that keeps the restoring sign) and records the violation.
"""

from __future__ import annotations

from ehss import _layout as L
from ehss._jit import inline_law


@inline_law
def virtual_derivative(mode, alpha, analytic, xf, X, prev, inv_h, valid, P, dX):
    """alpha-dot by the selected mode (``inv_h`` = 1/h, h the time since the last control
    instant); in mode 'filter' also writes the filter state derivative into dX[xf], dX[xf + 1]."""
    if mode == L.DERIV_ANALYTIC:
        return analytic
    if mode == L.DERIV_NUMERIC:
        if valid:
            return (alpha - prev) * inv_h
        return 0.0
    wf = P[L.P_WF]
    zf = P[L.P_ZF]
    ac = X[xf]
    dac = X[xf + 1]
    dX[xf] = dac
    dX[xf + 1] = wf * wf * (alpha - ac) - 2.0 * zf * wf * dac
    return dac


@inline_law
def _project(rate, value, nominal, rel):
    """Projection of an adaptation rate onto [nominal (1 - rel), nominal (1 + rel)]."""
    lo = nominal * (1.0 - rel)
    hi = nominal * (1.0 + rel)
    if lo > hi:
        lo, hi = hi, lo
    if value >= hi and rate > 0.0:
        return 0.0
    if value <= lo and rate < 0.0:
        return 0.0
    return rate


@inline_law
def _clamp(value, nominal, rel):
    lo = nominal * (1.0 - rel)
    hi = nominal * (1.0 + rel)
    if lo > hi:
        lo, hi = hi, lo
    if value < lo:
        return lo
    if value > hi:
        return hi
    return value


@inline_law
def clamp_adaptive(X, P, I):
    """Keep theta_hat_2..4 inside nominal (1 +- P_THPROJ) after an integration step: the rate
    projection of :func:`_project` stops the drift at the bound, this removes the overshoot a
    finite step can make past it (a discrete projection onto the same set)."""
    if I[L.I_CTRL] != L.CTRL_RABC:
        return
    rel = P[L.P_THPROJ]
    X[L.X_TH2] = _clamp(X[L.X_TH2], P[L.P_M_TH2], rel)
    X[L.X_TH3] = _clamp(X[L.X_TH3], P[L.P_M_TH3], rel)
    X[L.X_TH4] = _clamp(X[L.X_TH4], P[L.P_M_TH4], rel)


@inline_law
def backstepping_law(kind, x1, x2, x3, d1h, d2h, dd1h, sv, X, mem, h, valid, P, I, aux, dX):
    """BC, OCNCS (31) and RABC (58) share this three-step backstepping design.

    kind = CTRL_OCNCS uses the barrier Lyapunov function (33); CTRL_BC and CTRL_RABC the quadratic
    one; CTRL_RABC adds the adaptive theta_hat_2..4 of (58).
    """
    th1 = P[L.P_M_TH1]
    th5 = P[L.P_M_TH5]
    k1 = P[L.P_K1]
    k2 = P[L.P_K2]
    k3 = P[L.P_K3]
    mode = I[L.I_DERIV]
    paper = I[L.I_SIGNS] == 1
    yd = sv[L.SV_YD]
    dyd = sv[L.SV_DYD]
    ddyd = sv[L.SV_DDYD]
    dddyd = sv[L.SV_DDDYD]

    if kind == L.CTRL_RABC:
        th2 = X[L.X_TH2]
        th3 = X[L.X_TH3]
        th4 = X[L.X_TH4]
    else:
        th2 = P[L.P_M_TH2]
        th3 = P[L.P_M_TH3]
        th4 = P[L.P_M_TH4]

    # Divisions are the slowest arithmetic of the loop (a batch of scenarios is bound by their
    # throughput), so each divisor is inverted once and multiplied: 1/h for both numeric
    # derivatives, 1/(k_b^2 - z1^2) for the barrier term and its rate, 1/theta_1 for alpha_2
    # and its rate.
    inv_h = 1.0 / h if (valid and mode == L.DERIV_NUMERIC) else 0.0
    inv1 = 1.0 / th1
    z1 = x1 - yd
    z1d = x2 - dyd
    x2d = th1 * x3 - th2 * x2 + d1h  # design model with the available estimates
    z1dd = x2d - ddyd

    if kind == L.CTRL_OCNCS:  # barrier Lyapunov function (33)
        kb = P[L.P_KB]
        kb2 = kb * kb
        lim = kb * (1.0 - P[L.P_BARRIER_EPS])
        zc = z1
        if zc > lim:
            zc = lim
        elif zc < -lim:
            zc = -lim
        den = kb2 - zc * zc
        alpha1 = -k1 * zc * den + dyd  # (31)
        g = kb2 - 3.0 * zc * zc
        da1_an = -k1 * z1d * g + ddyd
        dda1_an = -k1 * (z1dd * g - 6.0 * zc * z1d * z1d) + dddyd
        inv_den = 1.0 / den
        bar = zc * inv_den  # z1 / (k_b^2 - z1^2)
        dbar = z1d * (kb2 + zc * zc) * (inv_den * inv_den)
    else:  # quadratic Lyapunov function
        alpha1 = -k1 * z1 + dyd
        da1_an = -k1 * z1d + ddyd
        dda1_an = -k1 * z1dd + dddyd
        bar = z1
        dbar = z1d

    da1 = virtual_derivative(mode, alpha1, da1_an, L.X_A1C, X, mem[L.M_A1], inv_h, valid, P,
                             dX)
    z2 = x2 - alpha1

    # RABC adaptation (58): theta_hat_2-dot = tau_2 phi_2, phi_2 = -x2 z2
    dth2 = 0.0
    if kind == L.CTRL_RABC:
        rel = P[L.P_THPROJ]
        dth2 = _project(-P[L.P_TAU2] * x2 * z2, th2, P[L.P_M_TH2], rel)
        dX[L.X_TH2] = dth2

    if paper and kind == L.CTRL_BC:  # Sect. 4 i as printed
        alpha2 = (k2 * z2 + bar + th2 * x2 + da1) * inv1
        da2_an = (th2 * x2d + k2 * (x2d - da1_an) + dda1_an + dbar) * inv1
    else:
        alpha2 = (th2 * x2 - k2 * z2 + da1 - bar - d1h) * inv1  # (31)
        da2_an = (th2 * x2d + dth2 * x2 - k2 * (x2d - da1_an) + dda1_an - dbar - dd1h) * inv1

    da2 = virtual_derivative(mode, alpha2, da2_an, L.X_A2C, X, mem[L.M_A2], inv_h, valid, P,
                             dX)
    z3 = x3 - alpha2

    if paper and kind == L.CTRL_BC:
        Q = (th1 * z2 + k3 * z3 + da2 + th3 * x2 + th4 * x3) / th5
    elif paper and kind == L.CTRL_RABC:
        Q = (-k3 * z3 + th1 * z2 + th3 * x2 + th4 * x3 - d2h + da2) / th5
    else:
        Q = (th3 * x2 + th4 * x3 - d2h + da2 - k3 * z3 - th1 * z2) / th5  # (31)

    if kind == L.CTRL_RABC:
        rel = P[L.P_THPROJ]
        dX[L.X_TH3] = _project(-P[L.P_TAU3] * x2 * z3, th3, P[L.P_M_TH3], rel)
        dX[L.X_TH4] = _project(-P[L.P_TAU4] * x3 * z3, th4, P[L.P_M_TH4], rel)

    aux[L.A_Z1] = z1
    aux[L.A_Z2] = z2
    aux[L.A_Z3] = z3
    aux[L.A_ALPHA1] = alpha1
    aux[L.A_ALPHA2] = alpha2
    aux[L.A_DALPHA1] = da1
    aux[L.A_DALPHA2] = da2
    aux[L.A_BARRIER] = bar if kind == L.CTRL_OCNCS else 0.0
    aux[L.A_QCMD] = Q
    return Q


@inline_law
def pid_law(x1, x2, sv, X, P, aux, dX):
    """PID position controller with optional velocity feed-forward:
    Q_L = k_p e + k_i int(e) + k_d e-dot + k_ff A_p y_d-dot, e = y_d - x1, e-dot = y_d-dot - x2.
    (A_p = theta_3/theta_5 of the nominal model.)"""
    e = sv[L.SV_YD] - x1
    de = sv[L.SV_DYD] - x2
    Ap = P[L.P_M_TH3] / P[L.P_M_TH5]
    Q = P[L.P_KP] * e + P[L.P_KI] * X[L.X_PID] + P[L.P_KD] * de + P[L.P_KFF] * Ap * sv[L.SV_DYD]
    dX[L.X_PID] = e
    aux[L.A_Z1] = -e
    aux[L.A_Z2] = -de
    aux[L.A_Z3] = 0.0
    aux[L.A_ALPHA1] = 0.0
    aux[L.A_ALPHA2] = 0.0
    aux[L.A_DALPHA1] = 0.0
    aux[L.A_DALPHA2] = 0.0
    aux[L.A_BARRIER] = 0.0
    aux[L.A_QCMD] = Q
    return Q


@inline_law
def control_law(kind, x1, x2, x3, d1h, d2h, dd1h, sv, X, mem, h, valid, P, I, aux, dX):
    """Dispatch to the controller ``kind`` (CTRL_*); returns the commanded Q_L [m^3/s]."""
    if kind == L.CTRL_PID:
        return pid_law(x1, x2, sv, X, P, aux, dX)
    if kind == L.CTRL_NONE:
        for i in range(L.NA):
            aux[i] = 0.0
        aux[L.A_Z1] = x1 - sv[L.SV_YD]
        return 0.0
    return backstepping_law(kind, x1, x2, x3, d1h, d2h, dd1h, sv, X, mem, h, valid, P, I, aux, dX)
