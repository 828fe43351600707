"""Where the single-run time goes: the ESMO-OCNCS step of the library kernel taken apart, next to
the same parts of the hand-written baseline (``handloop.py``).

    python benchmarks/bench_profile.py [--steps 500000] [--repeat 5]

Each part is the library's own compiled function called in a compiled loop as often as one RK4
step calls it (signals twice, the closed loop four times, the laws four times), each call's
input perturbed by the previous output so that nothing is hoisted and the calls form the same
dependency chain as in the kernel. The closed loop is inlined into the loop exactly as the kernel
inlines it. "Kernel, no logging" and "kernel, no signal rows" run the real kernel with one
switch changed. The rest of the step (RK4 bookkeeping, post-step checks, memory updates) is the
total minus the parts. No hardware counters are available on this VM, so this is an ablation,
not a sampling profile. Nothing here is a copy of the library's maths.

Last line: library ns/step and hand ns/step.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import ehss
from _common import interleaved, machine
from ehss.controllers.base import COMMON_I, COMMON_P, FILTER_X, TERMS, Context, Estimates, Fed
from ehss.controllers.ocncs import GAINS as OCNCS_GAINS
from ehss.controllers.pid import STATES as PID_STATES
from ehss.controllers.rabc import STATES as RABC_STATES
from ehss.core import layout as L
from ehss.core.jit import law
from ehss.observers.base import COMMON_I as OBS_I
from ehss.observers.base import EST as EST_BLOCK
from ehss.observers.base import INJ as INJ_BLOCK
from ehss.observers.base import ObserverContext, Readings, observer_deriv
from ehss.observers.esmo import GAINS as ESMO_GAINS
from ehss.plant.dynamics import plant_deriv
from ehss.signals import eval_signals, eval_signals_pair
from ehss.simulation import kernel as K
from ehss.simulation.kernel import control_law, observer_injections
from handloop import _esmo_ocncs_rhs, _sources, paper_constants, run_hand

CI, CPA, TA, OI = COMMON_I.at, COMMON_P.at, TERMS.at, OBS_I.at
EST, INJ, FX = EST_BLOCK.at, INJ_BLOCK.at, FILTER_X.at
PID_S, RABC_S = PID_STATES.at, RABC_STATES.at
OG, EG = OCNCS_GAINS.at, ESMO_GAINS.at


# ----------------------------------------------------------------------------- library parts
@law
def _loop_signals(S, n, dt, W):
    sv = W[0]
    sv1 = W[1]
    acc = 0.0
    for k in range(n):
        t = k * dt + acc * 1e-300
        eval_signals_pair(S, t + 0.5 * dt, t + dt, sv, sv1)  # as the kernel does
        acc += sv[L.SV_YD] + sv1[L.SV_YD]
    return acc


@law
def _loop_rhs(X, S, P, I, n, W):
    sv = W[0]
    tmp = W[1]
    mem = W[2]
    dX = W[3]
    aux = W[4]
    inj = W[5]
    io = W[6]
    Xt = W[7]
    eval_signals(S, 0.1, sv, tmp)
    for i in range(L.NX):
        Xt[i] = X[i]
    x0 = X[L.X_X1]
    for _k in range(4 * n):
        Xt[L.X_X1] = x0 + 1e-30 * dX[L.X_X3]
        K.closed_loop_rhs(0.1, Xt, sv, dX, K.Loop(P, I, mem, aux, inj, io))
    return dX[L.X_X3]


@law
def _loop_observer(X, S, P, I, n, W):
    sv = W[0]
    tmp = W[1]
    dX = W[3]
    inj = W[5]
    Xt = W[7]
    eval_signals(S, 0.1, sv, tmp)
    for i in range(L.NX):
        Xt[i] = X[i]
    x0 = X[L.X_X1]
    for _k in range(4 * n):
        y1 = x0 + 1e-30 * dX[EST.x_hat3]
        o = ObserverContext(Xt, Readings(y1, Xt[L.X_X2], Xt[L.X_X3]), P, I, inj)
        observer_injections(I[OI.kind], o)
        observer_deriv(o, 1e-5, dX)
    return dX[EST.x_hat3]


@law
def _loop_control(X, S, P, I, n, W):
    sv = W[0]
    tmp = W[1]
    mem = W[2]
    dX = W[3]
    aux = W[4]
    eval_signals(S, 0.1, sv, tmp)
    q = 0.0
    for _k in range(4 * n):
        x1 = X[L.X_X1] + 1e-30 * q
        c = Context(Fed(x1, X[L.X_X2], X[L.X_X3]),
                    Estimates(X[EST.Delta_hat1], X[EST.Delta_hat2], 0.0), sv, X, dX, P, I, mem,
                    0.0, False, aux)
        q = control_law(I[CI.kind], c)
    return q


@law
def _loop_plant(X, S, P, I, n, W):
    sv = W[0]
    tmp = W[1]
    dX = W[3]
    Xt = W[7]
    eval_signals(S, 0.1, sv, tmp)
    for i in range(L.NX):
        Xt[i] = X[i]
    x0 = X[L.X_X2]
    for _k in range(4 * n):
        Xt[L.X_X2] = x0 + 1e-30 * dX[L.X_X3]
        plant_deriv(Xt, 1e-5, 0.0, sv, P, I, dX)
    return dX[L.X_X3]


# ----------------------------------------------------------------------------- hand parts
@law
def _hand_sources(n, dt):
    acc = 0.0
    for k in range(n):
        t = k * dt + acc * 1e-300
        a = _sources(t + 0.5 * dt)
        b = _sources(t + dt)
        acc += a[0] + b[0]
    return acc


@law
def _hand_rhs(P, X0, n):
    x1 = X0[L.X_X1]
    q = 0.0
    for _k in range(4 * n):
        r = _esmo_ocncs_rhs(
            x1 + 1e-30 * q, X0[L.X_X2], X0[L.X_X3], X0[EST.x_hat1], X0[EST.x_hat2], X0[EST.x_hat3],
            X0[EST.Delta_hat1], X0[EST.Delta_hat2], 1e-3, 1e-2, 0.1, 1.0, 1.0, 1e9,
            P[L.P_TH1], P[L.P_TH2], P[L.P_TH3], P[L.P_TH4], P[L.P_TH5],
            P[L.P_M_TH1], P[L.P_M_TH2], P[L.P_M_TH3], P[L.P_M_TH4], P[L.P_M_TH5],
            P[OG.k1], P[OG.k2], P[OG.k3], P[OG.kb], P[OG.barrier_eps],
            P[EG.L1], P[EG.L2], P[EG.L3], P[EG.L4], P[EG.L5], P[EG.delta1], P[EG.delta2],
            P[EG.delta3])
        q = r[8]
    return q


def _kernel_run(P, I, S, X0, log_every=None):
    I = I.copy()
    if log_every is not None:
        I[L.I_LOG_EVERY] = log_every
    n = int(I[L.I_NSTEPS])
    log = np.zeros((n // int(I[L.I_LOG_EVERY]) + 2, L.NL))
    stats = np.zeros(L.NS)
    X = X0.copy()
    t0 = time.perf_counter()
    K.simulate_into(0.0, X, S, P, I, log, stats, K.workspace())
    wall = time.perf_counter() - t0
    assert int(stats[L.S_STATUS]) == L.ST_OK, stats
    return wall


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=500_000)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    n = args.steps
    dt = 1e-6
    sc = ehss.paper_setup("ESMO-OCNCS", sim=ehss.SimSettings(duration=n * dt, dt=dt,
                                                            log_rate=1e4))
    P, I, S, X0 = sc.pack()
    W = K.workspace()
    Xm = X0.copy()
    Xm[L.X_X3] = 2e5  # a representative mid-run state
    Xm[EST.x_hat3] = 2e5 + 10.0
    Hp, HX = paper_constants("ESMO-OCNCS")
    S0 = np.zeros((0, L.SIG_COLS))

    def per_step(fn):
        def run():
            t0 = time.perf_counter()
            fn()
            return (time.perf_counter() - t0) / n * 1e9

        return run

    cases = {
        "kernel": per_step(lambda: _kernel_run(P, I, S, X0)),
        "kernel, no logging": per_step(lambda: _kernel_run(P, I, S, X0, log_every=10**12)),
        "kernel, no signal rows": per_step(lambda: _kernel_run(P, I, S0, X0)),
        "signals (eval_signals_pair)": per_step(lambda: _loop_signals(S, n, dt, W)),
        "closed loop (4 closed_loop_rhs)": per_step(lambda: _loop_rhs(Xm, S, P, I, n, W)),
        "  observer (4 injections + deriv)": per_step(lambda: _loop_observer(Xm, S, P, I, n, W)),
        "  controller (4 control_law)": per_step(lambda: _loop_control(Xm, S, P, I, n, W)),
        "  plant (4 plant_deriv)": per_step(lambda: _loop_plant(Xm, S, P, I, n, W)),
        "hand: whole step": per_step(lambda: run_hand(Hp, HX, n * dt, dt, 1e4)),
        "hand: signals (2 _sources)": per_step(lambda: _hand_sources(n, dt)),
        "hand: closed loop (4 rhs)": per_step(lambda: _hand_rhs(Hp, HX, n)),
    }
    for fn in cases.values():  # compile / load from cache
        fn()
    print(machine())
    print(f"ESMO-OCNCS, dt = {dt} s, {n} steps per figure, best of {args.repeat} interleaved")
    best = interleaved(cases, args.repeat)
    lib_rest = (best["kernel, no logging"] - best["signals (eval_signals_pair)"]
                - best["closed loop (4 closed_loop_rhs)"])
    hand_rest = (best["hand: whole step"] - best["hand: signals (2 _sources)"]
                 - best["hand: closed loop (4 rhs)"])
    parts = (best["  observer (4 injections + deriv)"] + best["  controller (4 control_law)"]
             + best["  plant (4 plant_deriv)"])
    for name, v in best.items():
        print(f"{name:40s} {v:8.1f} ns/step")
    print(f"{'logging at 10 kHz (kernel - no logging)':40s} "
          f"{best['kernel'] - best['kernel, no logging']:8.1f} ns/step")
    print(f"{'glue inside closed_loop_rhs':40s} "
          f"{best['closed loop (4 closed_loop_rhs)'] - parts:8.1f} ns/step "
          "(closed loop - observer - controller - plant)")
    print(f"{'RK4 bookkeeping + checks + memory':40s} {lib_rest:8.1f} ns/step "
          f"(hand: {hand_rest:.1f})")
    print(f"headline: library {best['kernel']:.1f} ns/step, hand {best['hand: whole step']:.1f}"
          f" ns/step, ratio {best['kernel'] / best['hand: whole step']:.2f}")


if __name__ == "__main__":
    main()
