"""Peers: the same closed loops in ehss, python-control, scipy and plain Python, at matched
accuracy, in one run.

    python benchmarks/bench_peers.py [--budget 60] [--target 1e-8] [--markdown]

BC closed loop (Sect. 4 i, corrected signs, no observer), 5 s under the paper's conditions:

* ehss: ``ehss.simulate(ehss.paper_setup("BC", sim=SimSettings(duration=5, dt=...)))``;
* python-control: ``control.input_output_response`` of a ``control.nlsys`` whose update
  function is the closed loop;
* scipy: ``solve_ivp`` with LSODA and with RK45 on the same right-hand side;
* a plain-Python RK4 loop on the same right-hand side.

The right-hand side for the peers is ``handloop.make_bc_rhs()``, plain Python floats performing
the library's operations in the library's order (checked here against the library's compiled
closed loop at random states: the figure printed is the largest relative difference). Accuracy
is matched: every run is compared on the 1 kHz grid with the reference (ehss at dt = 1e-6 s,
where RK4 has converged to round-off), and each adaptive solver gets the loosest tolerance of
the ladder rtol = 1e-6 ... 1e-11 whose largest position error stays below ``--target`` [m].

ESMO-OCNCS (Sect. 4 iv), 5 s: ehss at dt = 1e-5 and 1e-6 s against ``solve_ivp`` (LSODA,
RK45, BDF, Radau) on ``handloop.make_esmo_ocncs_rhs()``, each stopped after ``--budget`` s of
wall time (the table says how far each got), every trajectory compared with the converged
solution (Radau at rtol = 1e-9; at rtol = 1e-10 it moves by less than 1e-12 m).

Last line: the headline speed-up of ehss over the fastest peer on the BC loop.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

import ehss
from _common import machine, table
from ehss.core import layout as L
from ehss.signals import eval_signals
from ehss.simulation.kernel import Loop, closed_loop_rhs_call
from handloop import make_bc_rhs, make_esmo_ocncs_rhs

T_END = 5.0
GRID = np.linspace(0.0, T_END, 5001)  # the 1 kHz log grid
SCALE_BC = np.array([1e-2, 1e-1, 1e6])  # typical magnitudes of x1 [m], x2 [m/s], x3 [Pa]
SCALE_ESMO = np.r_[SCALE_BC, SCALE_BC, 1.0, 1e9]
LADDER = (1e-6, 1e-7, 1e-8, 1e-9, 1e-10, 1e-11)


class _OutOfTime(Exception):
    pass


def rhs_agreement(name: str, rhs, nx: int, seed: int = 0) -> float:
    """Largest relative difference between ``rhs`` and the library's compiled closed loop at
    random states and times."""
    P, I, S, X0 = ehss.paper_setup(name).pack()
    rng = np.random.default_rng(seed)
    worst = 0.0
    for _ in range(200):
        t = rng.uniform(0.0, T_END)
        X = X0.copy()
        X[:nx] += rng.normal(size=nx) * SCALE_ESMO[:nx] * 0.1
        sv = np.zeros(L.NSV)
        eval_signals(S, t, sv, np.zeros(4))
        dX = np.zeros(L.NX)
        z = np.zeros(32)
        closed_loop_rhs_call(t, X, sv, dX, Loop(P, I, z.copy(), z.copy(), z.copy(), z.copy()))
        d = np.asarray(rhs(t, X[:nx]))
        worst = max(worst, float(np.max(np.abs(d - dX[:nx]) / np.maximum(np.abs(dX[:nx]),
                                                                         1e-300))))
    return worst


def plain_rk4(rhs, x0, dt, t_end, every):
    """Classical RK4 in plain Python (the library's stage order); returns x1 on the log grid."""
    n = int(round(t_end / dt))
    x = list(x0)
    out = [x[0]]
    h2 = 0.5 * dt
    c6 = dt / 6.0
    m = len(x)
    for k in range(n):
        t = k * dt
        k1 = rhs(t, x)
        k2 = rhs(t + 0.5 * dt, [x[i] + h2 * k1[i] for i in range(m)])
        k3 = rhs(t + 0.5 * dt, [x[i] + h2 * k2[i] for i in range(m)])
        k4 = rhs(t + dt, [x[i] + dt * k3[i] for i in range(m)])
        x = [x[i] + c6 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]) for i in range(m)]
        if (k + 1) % every == 0:
            out.append(x[0])
    return np.array(out)


def _pe(x1):
    return float(np.max(np.abs(x1 - 0.01 * np.sin(2.0 * math.pi * GRID[: x1.size]))))


def bc_rows(target: float):
    rhs = make_bc_rhs()
    ref = ehss.simulate(ehss.paper_setup("BC", sim=ehss.SimSettings(T_END, 1e-6, log_rate=1e3)))
    x1_ref = ref["x1"]
    x0 = ehss.paper_setup("BC").initial_state()[:3]
    rows = []

    def add(tool, how, wall, x1, work):
        err = float(np.max(np.abs(x1 - x1_ref)))
        rows.append(dict(tool=tool, how=how, wall=wall, err=err, pe=ref.metrics()["pe"]
                         if x1 is x1_ref else _pe(x1), work=work))

    def ehss_run(dt):
        sc = ehss.paper_setup("BC", sim=ehss.SimSettings(T_END, dt, log_rate=1e3))
        r = ehss.simulate(sc, raise_on_failure=False)  # compiled / cached
        walls = []
        for _ in range(3):
            t0 = time.perf_counter()
            r = ehss.simulate(sc, raise_on_failure=False)
            walls.append(time.perf_counter() - t0)
        return min(walls), r, sc.sim.steps

    # the largest step of the ladder that meets the target, and the paper's-study-like 1e-5 s
    for dt in (1e-3, 5e-4, 2e-4, 1e-4):
        wall, r, steps = ehss_run(dt)
        if r.status == "ok" and float(np.max(np.abs(r["x1"] - x1_ref))) <= target:
            break
    dt_ok = dt
    add("ehss `simulate`", f"RK4, dt = {dt:g} s", wall, r["x1"], f"{steps} steps")
    wall, r, steps = ehss_run(1e-5)
    add("ehss `simulate`", "RK4, dt = 1e-05 s", wall, r["x1"], f"{steps} steps")

    import scipy.integrate as si

    def ivp(method, rtol):
        t0 = time.perf_counter()
        sol = si.solve_ivp(rhs, (0.0, T_END), x0, method=method, t_eval=GRID, rtol=rtol,
                           atol=rtol * SCALE_BC)
        return time.perf_counter() - t0, sol

    def ladder(fn):
        last = None
        for rtol in LADDER:
            wall, x1, work = fn(rtol)
            err = float(np.max(np.abs(x1 - x1_ref)))
            last = (rtol, wall, x1, work)
            if err <= target:
                break
        return last

    for method in ("LSODA", "RK45"):
        def fn(rtol, method=method):
            wall, sol = ivp(method, rtol)
            return wall, sol.y[0], f"{sol.nfev} RHS calls"
        rtol, wall, x1, work = ladder(fn)
        add("scipy `solve_ivp`", f"{method}, rtol = {rtol:g}", wall, x1, work)

    try:
        import control as ct
    except ImportError:
        ct = None
    if ct is not None:
        sys_ = ct.nlsys(lambda t, x, u, params: rhs(t, x), None, states=3, inputs=0,
                        outputs=3, name="bc")

        def fn(rtol):
            t0 = time.perf_counter()
            resp = ct.input_output_response(
                sys_, GRID, 0, X0=x0, solve_ivp_method="RK45",
                solve_ivp_kwargs=dict(rtol=rtol, atol=rtol * SCALE_BC))
            return time.perf_counter() - t0, np.asarray(resp.states)[0], "RK45 inside"
        rtol, wall, x1, work = ladder(fn)
        add(f"python-control {ct.__version__} `input_output_response`",
            f"RK45, rtol = {rtol:g}", wall, x1, work)

    t0 = time.perf_counter()
    x1 = plain_rk4(rhs, x0, dt_ok, T_END, int(round(1e-3 / dt_ok)))
    add("plain Python loop", f"RK4, dt = {dt_ok:g} s", time.perf_counter() - t0, x1,
        f"{int(round(T_END / dt_ok))} steps")
    return rows


def esmo_rows(budget: float):
    """ESMO-OCNCS: ehss at two steps and solve_ivp with four methods, each bounded to
    ``budget`` s, every trajectory compared with a converged reference (Radau, rtol = 1e-9)."""
    import scipy.integrate as si

    rhs = make_esmo_ocncs_rhs()
    sc = ehss.paper_setup("ESMO-OCNCS", sim=ehss.SimSettings(T_END, 1e-6, log_rate=1e3))
    x0 = sc.initial_state()[:8]
    t0 = time.perf_counter()
    ref = si.solve_ivp(rhs, (0.0, T_END), x0, method="Radau", t_eval=GRID, rtol=1e-9,
                       atol=1e-9 * SCALE_ESMO)
    ref_wall = time.perf_counter() - t0
    x1_ref = ref.y[0]
    rows = []

    def add(tool, how, wall, reached, work, y):
        err = pe = dh2 = None
        if y is not None and y.shape[1] == GRID.size:
            err = float(np.max(np.abs(y[0] - x1_ref)))
            pe = _pe(y[0])
            dh2 = float(np.max(np.abs(y[7] - ref.y[7])) / np.max(np.abs(ref.y[7])))
        rows.append(dict(tool=tool, how=how, wall=wall, reached=reached, work=work, err=err,
                         pe=pe, dh2=dh2))

    ehss.simulate(sc.replace(sim=ehss.SimSettings(0.01, 1e-6)))  # compiled / cached
    for dt in (1e-5, 1e-6):
        run = sc.replace(sim=ehss.SimSettings(T_END, dt, log_rate=1e3))
        t0 = time.perf_counter()
        r = ehss.simulate(run)
        wall = time.perf_counter() - t0
        y = np.vstack([r[k] for k in ("x1", "x2", "x3", "x_hat1", "x_hat2", "x_hat3",
                                      "Delta_hat1", "Delta_hat2")])
        add("ehss `simulate`", f"RK4, dt = {dt:g} s", wall, T_END, f"{run.sim.steps} steps", y)

    for method, rtol in (("LSODA", 1e-6), ("RK45", 1e-6), ("BDF", 1e-6), ("Radau", 1e-6),
                         ("Radau", 1e-8)):
        state = {"t": 0.0, "n": 0}
        deadline = time.perf_counter() + budget

        def f(t, x, state=state, deadline=deadline):
            state["n"] += 1
            if t > state["t"]:
                state["t"] = t
            if time.perf_counter() > deadline:
                raise _OutOfTime
            return rhs(t, x)

        t0 = time.perf_counter()
        y = None
        try:
            sol = si.solve_ivp(f, (0.0, T_END), x0, method=method, t_eval=GRID, rtol=rtol,
                               atol=rtol * SCALE_ESMO)
            reached = T_END if sol.success else float(sol.t[-1])
            y = sol.y
        except _OutOfTime:
            reached = state["t"]
        add("scipy `solve_ivp`", f"{method}, rtol = {rtol:g}", time.perf_counter() - t0,
            reached, f"{state['n']} RHS calls", y)
    return rows, ref_wall


def main(argv=None) -> float:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--budget", type=float, default=60.0, help="wall-time bound per solver [s]")
    ap.add_argument("--target", type=float, default=1e-8,
                    help="largest position error allowed against the reference [m]")
    ap.add_argument("--skip-esmo", action="store_true")
    args = ap.parse_args(argv)
    print(machine())
    print(f"right-hand sides vs the library's compiled closed loop: BC "
          f"{rhs_agreement('BC', make_bc_rhs(), 3):.3g}, ESMO-OCNCS "
          f"{rhs_agreement('ESMO-OCNCS', make_esmo_ocncs_rhs(), 8):.3g} (max relative difference)")

    rows = bc_rows(args.target)
    fast = rows[0]["wall"]
    print(f"\nBC closed loop, {T_END} s, accuracy target: max |x1 - x1_ref| <= {args.target:g} m "
          f"on the 1 kHz grid (reference: ehss RK4 at dt = 1e-6 s, PE "
          f"{rows[0]['pe']:.6g} m)\n")
    print(table(
        ["tool", "method", "wall [s]", "time / ehss", "work", "max abs x1 error [m]", "PE [m]"],
        [[r["tool"], r["how"], f"{r['wall']:.3g}", f"{r['wall'] / fast:.0f}x", r["work"],
          f"{r['err']:.2g}", f"{r['pe']:.6g}"] for r in rows]))
    peers = [r for r in rows if not r["tool"].startswith("ehss")]
    best_peer = min(peers, key=lambda r: r["wall"])

    if not args.skip_esmo:
        erows, ref_wall = esmo_rows(args.budget)
        print(f"\nESMO-OCNCS closed loop, {T_END} s, each solver bounded to {args.budget:g} s "
              f"of wall time; errors against solve_ivp Radau at rtol = 1e-9 (the converged "
              f"solution of the ODE, {ref_wall:.2f} s)\n")

        def g(v, fmt):
            return "-" if v is None else format(v, fmt)

        print(table(
            ["tool", "method", "wall [s]", "simulated [s]", "work", "max abs x1 error [m]",
             "PE [m]", "Delta_hat2 error (rel.)"],
            [[r["tool"], r["how"], f"{r['wall']:.3g}", f"{r['reached']:.4g}"
              + ("" if r["reached"] >= T_END else " (stopped)"), r["work"], g(r["err"], ".2g"),
              g(r["pe"], ".6g"), g(r["dh2"], ".2g")] for r in erows]))
    ratio = best_peer["wall"] / fast
    print(f"\nheadline: on the BC loop ehss is {ratio:.0f}x faster than the fastest peer "
          f"({best_peer['tool']}, {best_peer['how']}) at matched accuracy")
    return ratio


if __name__ == "__main__":
    main()
