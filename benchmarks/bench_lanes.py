"""What interleaving scenarios buys: the hand-written OCNCS kernel advancing W scenarios per loop
iteration (``lanes``) against one scenario per loop (``handloop._ocncs_loop``).

    python benchmarks/bench_lanes.py [--steps 100000] [--repeat 3]

One scenario's RK4 step is a chain of dependent divisions and multiplications, so a single
scenario keeps a core waiting on latencies; W independent scenarios in one loop give the core
independent work to overlap. Both kernels are scalar code performing the library's operations in
the library's order (the final states are checked bit for bit). A measurement for the kernel's
design, not part of the product.

Last line: scenario-steps per second of the lanes kernel on all threads.
"""

from __future__ import annotations

import argparse
import time

import numba
import numpy as np
from numba import njit, prange

import ehss
from _common import interleaved, machine
from ehss.controllers.base import COMMON_I, COMMON_P, FILTER_X, TERMS
from ehss.controllers.ocncs import GAINS as OCNCS_GAINS
from ehss.controllers.pid import STATES as PID_STATES
from ehss.controllers.rabc import STATES as RABC_STATES
from ehss.core import layout as L
from ehss.observers.base import COMMON_I as OBS_I
from ehss.observers.base import EST as EST_BLOCK
from ehss.observers.base import INJ as INJ_BLOCK
from ehss.observers.esmo import GAINS as ESMO_GAINS
from handloop import _sources, run_hand_ocncs

CI, CPA, TA, OI = COMMON_I.at, COMMON_P.at, TERMS.at, OBS_I.at
EST, INJ, FX = EST_BLOCK.at, INJ_BLOCK.at, FILTER_X.at
PID_S, RABC_S = PID_STATES.at, RABC_STATES.at
OG, EG = OCNCS_GAINS.at, ESMO_GAINS.at

W = 8  # scenarios per loop iteration
_ROWS = (L.P_TH1, L.P_TH2, L.P_TH3, L.P_TH4, L.P_TH5, L.P_M_TH1, L.P_M_TH2, L.P_M_TH3,
         L.P_M_TH4, L.P_M_TH5, OG.k1, OG.k2, OG.k3, OG.kb, OG.barrier_eps)


@njit(cache=True, error_model="numpy", inline="always")
def _rhs_lanes(x1, x2, x3, yd, dyd, ddyd, dddyd, D1, D2, C, o1, o2, o3):
    for j in range(W):
        th1, th2, th3, th4, th5 = C[0, j], C[1, j], C[2, j], C[3, j], C[4, j]
        n1, n2, n3, n4, n5 = C[5, j], C[6, j], C[7, j], C[8, j], C[9, j]
        k1, k2, k3, kb, eps = C[10, j], C[11, j], C[12, j], C[13, j], C[14, j]
        X1 = x1[j]
        X2 = x2[j]
        X3 = x3[j]
        z1 = X1 - yd
        z1d = X2 - dyd
        x2d = n1 * X3 - n2 * X2 + 0.0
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
        z2 = X2 - alpha1
        inv1 = 1.0 / n1
        alpha2 = (n2 * X2 - k2 * z2 + da1 - bar - 0.0) * inv1
        da2 = (n2 * x2d - k2 * (x2d - da1) + dda1 - dbar - 0.0) * inv1
        z3 = X3 - alpha2
        Q = (n3 * X2 + n4 * X3 - 0.0 + da2 - k3 * z3 - n1 * z2) / n5
        o1[j] = X2
        o2[j] = th1 * X3 - th2 * X2 + D1
        o3[j] = -th3 * X2 - th4 * X3 + th5 * Q + D2


@njit(cache=True, error_model="numpy")
def lanes_loop(C, X0, n, dt, out):
    """RK4 of W OCNCS scenarios (parameters C[:, j], state X0[:, j]) for n steps."""
    x1 = X0[0].copy()
    x2 = X0[1].copy()
    x3 = X0[2].copy()
    K = np.zeros((12, W))
    T = np.zeros((3, W))
    h2 = 0.5 * dt
    c6 = dt / 6.0
    yd0, dyd0, ddyd0, dddyd0, D10, D20 = _sources(0.0)
    for k in range(n):
        t = k * dt
        _rhs_lanes(x1, x2, x3, yd0, dyd0, ddyd0, dddyd0, D10, D20, C, K[0], K[1], K[2])
        ydh, dydh, ddydh, dddydh, D1h, D2h = _sources(t + 0.5 * dt)
        yd1, dyd1, ddyd1, dddyd1, D11, D21 = _sources(t + dt)
        for j in range(W):
            T[0, j] = x1[j] + h2 * K[0, j]
            T[1, j] = x2[j] + h2 * K[1, j]
            T[2, j] = x3[j] + h2 * K[2, j]
        _rhs_lanes(T[0], T[1], T[2], ydh, dydh, ddydh, dddydh, D1h, D2h, C, K[3], K[4], K[5])
        for j in range(W):
            T[0, j] = x1[j] + h2 * K[3, j]
            T[1, j] = x2[j] + h2 * K[4, j]
            T[2, j] = x3[j] + h2 * K[5, j]
        _rhs_lanes(T[0], T[1], T[2], ydh, dydh, ddydh, dddydh, D1h, D2h, C, K[6], K[7], K[8])
        for j in range(W):
            T[0, j] = x1[j] + dt * K[6, j]
            T[1, j] = x2[j] + dt * K[7, j]
            T[2, j] = x3[j] + dt * K[8, j]
        _rhs_lanes(T[0], T[1], T[2], yd1, dyd1, ddyd1, dddyd1, D11, D21, C, K[9], K[10], K[11])
        for j in range(W):
            x1[j] += c6 * (K[0, j] + 2.0 * K[3, j] + 2.0 * K[6, j] + K[9, j])
            x2[j] += c6 * (K[1, j] + 2.0 * K[4, j] + 2.0 * K[7, j] + K[10, j])
            x3[j] += c6 * (K[2, j] + 2.0 * K[5, j] + 2.0 * K[8, j] + K[11, j])
        yd0, dyd0, ddyd0, dddyd0, D10, D20 = yd1, dyd1, ddyd1, dddyd1, D11, D21
    out[0] = x1
    out[1] = x2
    out[2] = x3


@njit(cache=True, parallel=True, error_model="numpy")
def lanes_many(C, X0, n, dt, out):
    for g in prange(C.shape[0]):
        lanes_loop(C[g], X0[g], n, dt, out[g])


def main(argv=None) -> float:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=100_000)
    ap.add_argument("--groups", type=int, default=16, help="groups of W scenarios (threads)")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    dt = 1e-5
    n = args.steps
    P, _I, _S, X = ehss.paper_setup("OCNCS").pack()
    C = np.repeat(P[list(_ROWS)][:, None], W, axis=1).copy()
    X0 = np.repeat(X[:3][:, None], W, axis=1).copy()
    out = np.zeros((3, W))
    G = args.groups
    CC = np.repeat(C[None], G, 0).copy()
    XX = np.repeat(X0[None], G, 0).copy()
    OO = np.zeros((G, 3, W))
    lanes_loop(C, X0, 10, dt, out)
    lanes_many(CC[:2], XX[:2], 10, dt, OO[:2])
    run_hand_ocncs(P, X, 1e-3, dt, 1e3)
    top = numba.config.NUMBA_NUM_THREADS

    def one():
        t0 = time.perf_counter()
        lanes_loop(C, X0, n, dt, out)
        return (time.perf_counter() - t0) / (n * W) * 1e9

    def scalar():
        _log, _xf, steps, wall = run_hand_ocncs(P, X, n * dt, dt, 1e3)
        return wall / steps * 1e9

    def many():
        t0 = time.perf_counter()
        lanes_many(CC, XX, n, dt, OO)
        return (time.perf_counter() - t0) / (n * W * G) * 1e9

    print(machine())
    best = interleaved({"scalar": scalar, "lanes": one, "lanes_all": many}, args.repeat)
    _log, xf, _steps, _wall = run_hand_ocncs(P, X, n * dt, dt, 1e3)
    same = all(np.array_equal(out[:, j], xf) for j in range(W))
    print(f"OCNCS, dt = {dt} s, {n} steps; final states of all lanes bit-identical to the "
          f"one-scenario kernel: {same}")
    print(f"one scenario per loop, 1 thread      {best['scalar']:6.1f} ns per scenario-step")
    print(f"{W} scenarios per loop, 1 thread       {best['lanes']:6.1f} ns per scenario-step")
    print(f"{W} scenarios per loop, {top} threads      {best['lanes_all']:6.1f} ns per "
          "scenario-step")
    rate = 1e9 / best["lanes_all"]
    print(f"headline: lanes kernel {rate / 1e6:.1f} M scenario-steps/s on {top} threads "
          f"(one scenario per loop: {2e9 / best['scalar'] / 1e6:.1f} M at perfect scaling)")
    return rate


if __name__ == "__main__":
    main()
