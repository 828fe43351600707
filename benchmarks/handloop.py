"""Hand-written scalar numba RK4 kernels of the paper's closed loops: the *baselines* of the
benchmarks, never used by the product.

They are what a researcher would write for one fixed configuration: every state, gain and signal
a local scalar, one sin/cos pair per distinct stage time shared by the three sine sources
(y_d, Delta_1, Delta_2 all have 1 Hz and phase 0), no workspace arrays, no dispatch on switches,
no run-time checks, the valve voltage computed only on logged rows. They perform the library's
floating-point operations in the library's order, so their trajectories agree with
``ehss.simulate`` to the last bit or close to it (the benchmarks print the agreement).

* :func:`run_hand` -- ESMO (29) + OCNCS (31) with Delta_hat (Sect. 4 iv), Q_L input; with
  ``checked=True`` plus the library's post-step checks (finite state, physical limits,
  |z_1| < k_b with max |z_1|), to price those checks separately.
* :func:`run_hand_ocncs`, :func:`run_hand_ocncs_many` -- OCNCS (31) without observer
  (Sect. 4 ii), one scenario, or many in a ``prange``.
* :func:`make_bc_rhs`, :func:`make_esmo_ocncs_rhs` -- the BC and ESMO-OCNCS closed loops as
  plain-Python right-hand sides f(t, x) for the peers benchmark.

Log columns of the hand kernels: see ``HAND_LOG``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

import ehss
from ehss.controllers.base import COMMON_I, COMMON_P, FILTER_X, TERMS
from ehss.controllers.ocncs import GAINS as OCNCS_GAINS
from ehss.controllers.pid import STATES as PID_STATES
from ehss.controllers.rabc import STATES as RABC_STATES
from ehss.core import layout as L
from ehss.observers.base import COMMON_I as OBS_I
from ehss.observers.base import EST as EST_BLOCK
from ehss.observers.base import INJ as INJ_BLOCK
from ehss.observers.esmo import GAINS as ESMO_GAINS
from ehss.signals import _INV_TWO_PI, sincos_cycles

CI, CPA, TA, OI = COMMON_I.at, COMMON_P.at, TERMS.at, OBS_I.at
EST, INJ, FX = EST_BLOCK.at, INJ_BLOCK.at, FILTER_X.at
PID_S, RABC_S = PID_STATES.at, RABC_STATES.at
OG, EG = OCNCS_GAINS.at, ESMO_GAINS.at

HAND_LOG = ("t", "y_d", "x1", "x2", "x3", "x_hat1", "x_hat2", "x_hat3", "Delta_hat1",
            "Delta_hat2", "Q_L", "u")
NH = len(HAND_LOG)


def paper_constants(name: str = "ESMO-OCNCS") -> tuple[np.ndarray, np.ndarray]:
    """(P, X0) of the paper scenario ``name``, packed by the library (so both sides use the very
    same parameter values)."""
    P, _I, _S, X0 = ehss.paper_setup(name).pack()
    return P, X0


@njit(cache=True, inline="always")
def _sources(t):
    """y_d, its three derivatives, Delta_1, Delta_2 at t: one sin/cos pair for all three sines
    (the library's straight-line sincos, so that both sides compute the same bits)."""
    w = 2.0 * math.pi * 1.0
    s, c = sincos_cycles(1.0 * t + 0.0 * _INV_TWO_PI)
    yd = 0.01 * s
    dyd = 0.01 * w * c
    ddyd = -0.01 * w * w * s
    dddyd = -0.01 * w * w * w * c
    return yd, dyd, ddyd, dddyd, 2.0 * s, 2.0e9 * s


@njit(cache=True)
def _esmo_ocncs_rhs(x1, x2, x3, xh1, xh2, xh3, dh1, dh2, yd, dyd, ddyd, dddyd, D1, D2,
                    th1, th2, th3, th4, th5, n1, n2, n3, n4, n5, k1, k2, k3, kb, eps,
                    L1, L2, L3, L4, L5, de1, de2, de3):
    # ESMO (29): injections from the measured x1 and p_L = x3
    e1 = x1 - xh1
    e3 = x3 - xh3
    v2eq = L1 * e1 / (abs(e1) + de1)
    v2 = L2 * v2eq / (abs(v2eq) + de2)
    v3 = L3 * e3 / (abs(e3) + de3)
    r1 = L4 * v2
    r2 = L5 * v3
    # OCNCS (31) on the true states with Delta_hat_1, Delta_hat_2 and d(Delta_hat_1)/dt = r1
    z1 = x1 - yd
    z1d = x2 - dyd
    x2d = n1 * x3 - n2 * x2 + dh1
    z1dd = x2d - ddyd
    kb2 = kb * kb
    lim = kb * (1.0 - eps)
    zc = z1
    if zc > lim:
        zc = lim
    elif zc < -lim:
        zc = -lim
    den = kb2 - zc * zc
    alpha1 = -k1 * zc * den + dyd
    g = kb2 - 3.0 * zc * zc
    da1 = -k1 * z1d * g + ddyd
    dda1 = -k1 * (z1dd * g - 6.0 * zc * z1d * z1d) + dddyd
    inv_den = 1.0 / den
    bar = zc * inv_den
    dbar = z1d * (kb2 + zc * zc) * (inv_den * inv_den)
    z2 = x2 - alpha1
    inv1 = 1.0 / n1
    alpha2 = (n2 * x2 - k2 * z2 + da1 - bar - dh1) * inv1
    da2 = (n2 * x2d - k2 * (x2d - da1) + dda1 - dbar - r1) * inv1
    z3 = x3 - alpha2
    Q = (n3 * x2 + n4 * x3 - dh2 + da2 - k3 * z3 - n1 * z2) / n5
    # plant (5) with Q_L as input, true thetas
    f1 = x2
    f2 = th1 * x3 - th2 * x2 + D1
    f3 = -th3 * x2 - th4 * x3 + th5 * Q + D2
    # observer: design model plus injections
    g1 = xh2 + v2eq
    g2 = n1 * xh3 - n2 * xh2 + v2 + dh1
    g3 = -n3 * xh2 - n4 * xh3 + n5 * Q + v3 + dh2
    return f1, f2, f3, g1, g2, g3, r1, r2, Q


@njit(cache=True, inline="always")
def _voltage(Q, p, ps, qr, umax, dpr):
    # (4), clamped; the library's voltage_from_flow, used on logged rows only
    if Q == 0.0:
        return 0.0
    sg = 1.0 if Q > 0.0 else -1.0
    drop = ps - sg * p
    if drop <= 0.0:
        return sg * umax
    u = umax * math.sqrt(dpr / drop) * Q / qr
    return min(max(u, -umax), umax)


@njit(cache=True)
def _loop(P, X0, n, dt, every, log, out, checked):
    th1, th2, th3, th4, th5 = P[L.P_TH1], P[L.P_TH2], P[L.P_TH3], P[L.P_TH4], P[L.P_TH5]
    n1, n2, n3 = P[L.P_M_TH1], P[L.P_M_TH2], P[L.P_M_TH3]
    n4, n5 = P[L.P_M_TH4], P[L.P_M_TH5]
    k1, k2, k3, kb, eps = P[OG.k1], P[OG.k2], P[OG.k3], P[OG.kb], P[OG.barrier_eps]
    L1, L2, L3, L4, L5 = P[EG.L1], P[EG.L2], P[EG.L3], P[EG.L4], P[EG.L5]
    de1, de2, de3 = P[EG.delta1], P[EG.delta2], P[EG.delta3]
    ps, qr, umax, dpr = P[L.P_PS], P[L.P_QR], P[L.P_UMAX], P[L.P_DPR]
    x1lim, x2lim, x3lim = P[L.P_X1LIM], P[L.P_X2LIM], P[L.P_X3LIM]
    x1, x2, x3 = X0[L.X_X1], X0[L.X_X2], X0[L.X_X3]
    xh1, xh2, xh3 = X0[EST.x_hat1], X0[EST.x_hat2], X0[EST.x_hat3]
    dh1, dh2 = X0[EST.Delta_hat1], X0[EST.Delta_hat2]
    yd0, dyd0, ddyd0, dddyd0, D10, D20 = _sources(0.0)
    nlog = 0
    maxz1 = 0.0
    k = 0
    h2 = 0.5 * dt
    c6 = dt / 6.0
    while True:
        t = k * dt
        a1, a2, a3, b1, b2, b3, q1, q2, Q = _esmo_ocncs_rhs(
            x1, x2, x3, xh1, xh2, xh3, dh1, dh2, yd0, dyd0, ddyd0, dddyd0, D10, D20,
            th1, th2, th3, th4, th5, n1, n2, n3, n4, n5, k1, k2, k3, kb, eps,
            L1, L2, L3, L4, L5, de1, de2, de3)
        if k % every == 0 or k == n:
            if nlog < log.shape[0]:
                row = log[nlog]
                row[0] = t
                row[1] = yd0
                row[2] = x1
                row[3] = x2
                row[4] = x3
                row[5] = xh1
                row[6] = xh2
                row[7] = xh3
                row[8] = dh1
                row[9] = dh2
                row[10] = Q
                row[11] = _voltage(Q, x3, ps, qr, umax, dpr)
                nlog += 1
        if k == n:
            break
        ydh, dydh, ddydh, dddydh, D1h, D2h = _sources(t + 0.5 * dt)
        yd1, dyd1, ddyd1, dddyd1, D11, D21 = _sources(t + dt)
        c1, c2, c3, e1, e2, e3, p1, p2, _ = _esmo_ocncs_rhs(
            x1 + h2 * a1, x2 + h2 * a2, x3 + h2 * a3, xh1 + h2 * b1, xh2 + h2 * b2,
            xh3 + h2 * b3, dh1 + h2 * q1, dh2 + h2 * q2, ydh, dydh, ddydh, dddydh, D1h, D2h,
            th1, th2, th3, th4, th5, n1, n2, n3, n4, n5, k1, k2, k3, kb, eps,
            L1, L2, L3, L4, L5, de1, de2, de3)
        d1, d2, d3, f1, f2, f3, s1, s2, _ = _esmo_ocncs_rhs(
            x1 + h2 * c1, x2 + h2 * c2, x3 + h2 * c3, xh1 + h2 * e1, xh2 + h2 * e2,
            xh3 + h2 * e3, dh1 + h2 * p1, dh2 + h2 * p2, ydh, dydh, ddydh, dddydh, D1h, D2h,
            th1, th2, th3, th4, th5, n1, n2, n3, n4, n5, k1, k2, k3, kb, eps,
            L1, L2, L3, L4, L5, de1, de2, de3)
        g1, g2, g3, j1, j2, j3, u1, u2, _ = _esmo_ocncs_rhs(
            x1 + dt * d1, x2 + dt * d2, x3 + dt * d3, xh1 + dt * f1, xh2 + dt * f2,
            xh3 + dt * f3, dh1 + dt * s1, dh2 + dt * s2, yd1, dyd1, ddyd1, dddyd1, D11, D21,
            th1, th2, th3, th4, th5, n1, n2, n3, n4, n5, k1, k2, k3, kb, eps,
            L1, L2, L3, L4, L5, de1, de2, de3)
        x1 += c6 * (a1 + 2.0 * c1 + 2.0 * d1 + g1)
        x2 += c6 * (a2 + 2.0 * c2 + 2.0 * d2 + g2)
        x3 += c6 * (a3 + 2.0 * c3 + 2.0 * d3 + g3)
        xh1 += c6 * (b1 + 2.0 * e1 + 2.0 * f1 + j1)
        xh2 += c6 * (b2 + 2.0 * e2 + 2.0 * f2 + j2)
        xh3 += c6 * (b3 + 2.0 * e3 + 2.0 * f3 + j3)
        dh1 += c6 * (q1 + 2.0 * p1 + 2.0 * s1 + u1)
        dh2 += c6 * (q2 + 2.0 * p2 + 2.0 * s2 + u2)
        yd0, dyd0, ddyd0, dddyd0, D10, D20 = yd1, dyd1, ddyd1, dddyd1, D11, D21
        k += 1
        if checked:
            if not (math.isfinite(x1) and math.isfinite(x2) and math.isfinite(x3)
                    and math.isfinite(xh1) and math.isfinite(xh2) and math.isfinite(xh3)
                    and math.isfinite(dh1) and math.isfinite(dh2)):
                break
            if abs(x1) > x1lim or abs(x2) > x2lim or abs(x3) > x3lim:
                break
            z1 = abs(x1 - yd0)
            if z1 > maxz1:
                maxz1 = z1
            if z1 >= kb:
                break
    out[0] = x1
    out[1] = x2
    out[2] = x3
    out[3] = xh1
    out[4] = xh2
    out[5] = xh3
    out[6] = dh1
    out[7] = dh2
    out[8] = k
    out[9] = nlog
    out[10] = maxz1


def run_hand(P, X0, duration, dt, log_rate, checked=False):
    """Run a hand kernel; returns (log rows, final plant/observer state (8,), steps, wall s)."""
    import time

    n = int(round(duration / dt))
    every = max(1, int(round(1.0 / (log_rate * dt))))
    log = np.zeros((n // every + 2, NH))
    out = np.zeros(11)
    t0 = time.perf_counter()
    _loop(P, X0, n, dt, every, log, out, checked)
    wall = time.perf_counter() - t0
    return log[: int(out[9])], out[:8].copy(), int(out[8]), wall


@njit(cache=True)
def _ocncs_rhs(x1, x2, x3, yd, dyd, ddyd, dddyd, D1, D2, th1, th2, th3, th4, th5,
               n1, n2, n3, n4, n5, k1, k2, k3, kb, eps):
    # OCNCS (31) with Delta_hat = 0 (Sect. 4 ii) on the true states, plant (5) with Q_L input
    z1 = x1 - yd
    z1d = x2 - dyd
    x2d = n1 * x3 - n2 * x2 + 0.0
    z1dd = x2d - ddyd
    kb2 = kb * kb
    lim = kb * (1.0 - eps)
    zc = z1
    if zc > lim:
        zc = lim
    elif zc < -lim:
        zc = -lim
    den = kb2 - zc * zc
    alpha1 = -k1 * zc * den + dyd
    g = kb2 - 3.0 * zc * zc
    da1 = -k1 * z1d * g + ddyd
    dda1 = -k1 * (z1dd * g - 6.0 * zc * z1d * z1d) + dddyd
    inv_den = 1.0 / den
    bar = zc * inv_den
    dbar = z1d * (kb2 + zc * zc) * (inv_den * inv_den)
    z2 = x2 - alpha1
    inv1 = 1.0 / n1
    alpha2 = (n2 * x2 - k2 * z2 + da1 - bar - 0.0) * inv1
    da2 = (n2 * x2d - k2 * (x2d - da1) + dda1 - dbar - 0.0) * inv1
    z3 = x3 - alpha2
    Q = (n3 * x2 + n4 * x3 - 0.0 + da2 - k3 * z3 - n1 * z2) / n5
    return x2, th1 * x3 - th2 * x2 + D1, -th3 * x2 - th4 * x3 + th5 * Q + D2, Q


@njit(cache=True)
def _ocncs_loop(P, X0, n, dt, every, log, out):
    th1, th2, th3, th4, th5 = P[L.P_TH1], P[L.P_TH2], P[L.P_TH3], P[L.P_TH4], P[L.P_TH5]
    n1, n2, n3 = P[L.P_M_TH1], P[L.P_M_TH2], P[L.P_M_TH3]
    n4, n5 = P[L.P_M_TH4], P[L.P_M_TH5]
    k1, k2, k3, kb, eps = P[OG.k1], P[OG.k2], P[OG.k3], P[OG.kb], P[OG.barrier_eps]
    ps, qr, umax, dpr = P[L.P_PS], P[L.P_QR], P[L.P_UMAX], P[L.P_DPR]
    x1, x2, x3 = X0[L.X_X1], X0[L.X_X2], X0[L.X_X3]
    yd0, dyd0, ddyd0, dddyd0, D10, D20 = _sources(0.0)
    nlog = 0
    k = 0
    h2 = 0.5 * dt
    c6 = dt / 6.0
    while True:
        t = k * dt
        a1, a2, a3, Q = _ocncs_rhs(x1, x2, x3, yd0, dyd0, ddyd0, dddyd0, D10, D20,
                                   th1, th2, th3, th4, th5, n1, n2, n3, n4, n5, k1, k2, k3, kb,
                                   eps)
        if k % every == 0 or k == n:
            if nlog < log.shape[0]:
                row = log[nlog]
                row[0] = t
                row[1] = yd0
                row[2] = x1
                row[3] = x2
                row[4] = x3
                row[10] = Q
                row[11] = _voltage(Q, x3, ps, qr, umax, dpr)
                nlog += 1
        if k == n:
            break
        ydh, dydh, ddydh, dddydh, D1h, D2h = _sources(t + 0.5 * dt)
        yd1, dyd1, ddyd1, dddyd1, D11, D21 = _sources(t + dt)
        c1, c2, c3, _ = _ocncs_rhs(x1 + h2 * a1, x2 + h2 * a2, x3 + h2 * a3, ydh, dydh, ddydh,
                                   dddydh, D1h, D2h, th1, th2, th3, th4, th5, n1, n2, n3, n4,
                                   n5, k1, k2, k3, kb, eps)
        d1, d2, d3, _ = _ocncs_rhs(x1 + h2 * c1, x2 + h2 * c2, x3 + h2 * c3, ydh, dydh, ddydh,
                                   dddydh, D1h, D2h, th1, th2, th3, th4, th5, n1, n2, n3, n4,
                                   n5, k1, k2, k3, kb, eps)
        g1, g2, g3, _ = _ocncs_rhs(x1 + dt * d1, x2 + dt * d2, x3 + dt * d3, yd1, dyd1, ddyd1,
                                   dddyd1, D11, D21, th1, th2, th3, th4, th5, n1, n2, n3, n4,
                                   n5, k1, k2, k3, kb, eps)
        x1 += c6 * (a1 + 2.0 * c1 + 2.0 * d1 + g1)
        x2 += c6 * (a2 + 2.0 * c2 + 2.0 * d2 + g2)
        x3 += c6 * (a3 + 2.0 * c3 + 2.0 * d3 + g3)
        yd0, dyd0, ddyd0, dddyd0, D10, D20 = yd1, dyd1, ddyd1, dddyd1, D11, D21
        k += 1
    out[0] = x1
    out[1] = x2
    out[2] = x3
    out[8] = k
    out[9] = nlog


@njit(cache=True, parallel=True)
def _ocncs_many(P, X0, n, dt, every, logs, outs):
    for i in prange(P.shape[0]):
        _ocncs_loop(P[i], X0[i], n, dt, every, logs[i], outs[i])


def run_hand_ocncs(P, X0, duration, dt, log_rate):
    """The hand OCNCS kernel (no observer); returns (log rows, final x (3,), steps, wall s)."""
    import time

    n = int(round(duration / dt))
    every = max(1, int(round(1.0 / (log_rate * dt))))
    log = np.zeros((n // every + 2, NH))
    out = np.zeros(11)
    t0 = time.perf_counter()
    _ocncs_loop(P, X0, n, dt, every, log, out)
    wall = time.perf_counter() - t0
    return log[: int(out[9])], out[:3].copy(), int(out[8]), wall


def run_hand_ocncs_many(P, X0, duration, dt, log_rate):
    """The hand OCNCS kernel over the rows of P, X0 in a prange; returns (steps, wall s)."""
    import time

    n = int(round(duration / dt))
    every = max(1, int(round(1.0 / (log_rate * dt))))
    logs = np.zeros((P.shape[0], n // every + 2, NH))
    outs = np.zeros((P.shape[0], 11))
    t0 = time.perf_counter()
    _ocncs_many(P, X0, n, dt, every, logs, outs)
    wall = time.perf_counter() - t0
    return int(outs[:, 8].sum()), wall


# ----------------------------------------------------------------------------- plain Python
def bc_constants():
    """Gains and thetas of the paper's BC scenario, from the library's packing."""
    P, _I, _S, X0 = ehss.paper_setup("BC").pack()
    return P, X0


def make_bc_rhs():
    """The BC closed loop (plant (5) with Q_L input + corrected BC, Sect. 4 i) as f(t, x) on
    x = [x1, x2, x3], in plain Python floats (the library's operations in the library's order)."""
    P, _X0 = bc_constants()
    th1, th2, th3, th4, th5 = (float(P[i]) for i in range(L.P_TH1, L.P_TH5 + 1))
    n1, n2, n3, n4, n5 = (float(P[i]) for i in range(L.P_M_TH1, L.P_M_TH5 + 1))
    k1, k2, k3 = float(P[OG.k1]), float(P[OG.k2]), float(P[OG.k3])
    w = 2.0 * math.pi
    sin, cos = math.sin, math.cos  # libm here (the library's sincos agrees to ~1 ulp)
    inv1 = 1.0 / n1

    def rhs(t, x):
        x1, x2, x3 = x[0], x[1], x[2]
        ph = w * t + 0.0
        s = sin(ph)
        c = cos(ph)
        yd = 0.01 * s
        dyd = 0.01 * w * c
        ddyd = -0.01 * w * w * s
        dddyd = -0.01 * w * w * w * c
        z1 = x1 - yd
        z1d = x2 - dyd
        x2d = n1 * x3 - n2 * x2
        z1dd = x2d - ddyd
        alpha1 = -k1 * z1 + dyd
        da1 = -k1 * z1d + ddyd
        dda1 = -k1 * z1dd + dddyd
        z2 = x2 - alpha1
        alpha2 = (n2 * x2 - k2 * z2 + da1 - z1) * inv1
        da2 = (n2 * x2d - k2 * (x2d - da1) + dda1 - z1d) * inv1
        z3 = x3 - alpha2
        Q = (n3 * x2 + n4 * x3 + da2 - k3 * z3 - n1 * z2) / n5
        return [x2, th1 * x3 - th2 * x2 + 2.0 * s, -th3 * x2 - th4 * x3 + th5 * Q + 2.0e9 * s]

    return rhs


def make_esmo_ocncs_rhs():
    """The ESMO-OCNCS closed loop (ESMO (29) + OCNCS (31) with Delta_hat, Sect. 4 iv) as
    f(t, x) on x = [x1, x2, x3, x_hat1, x_hat2, x_hat3, Delta_hat1, Delta_hat2], plain Python
    floats (the operations of :func:`_esmo_ocncs_rhs`)."""
    P, _X0 = paper_constants("ESMO-OCNCS")
    f = {k: float(P[getattr(L, k)]) for k in (
        "P_TH1", "P_TH2", "P_TH3", "P_TH4", "P_TH5", "P_M_TH1", "P_M_TH2", "P_M_TH3", "P_M_TH4",
        "P_M_TH5", "P_K1", "P_K2", "P_K3", "P_KB", "P_BARRIER_EPS", "P_L1", "P_L2", "P_L3",
        "P_L4", "P_L5", "P_D1", "P_D2", "P_D3")}
    args = tuple(f.values())
    fn = _esmo_ocncs_rhs.py_func
    w = 2.0 * math.pi
    sin, cos = math.sin, math.cos

    def rhs(t, x):
        ph = w * t + 0.0
        s = sin(ph)
        c = cos(ph)
        r = fn(x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], 0.01 * s, 0.01 * w * c,
               -0.01 * w * w * s, -0.01 * w * w * w * c, 2.0 * s, 2.0e9 * s, *args)
        return [r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7]]

    return rhs
