"""The stiff integrator (``SimSettings(method='radau')``) against scipy's Radau on the same
compiled closed loop and against ehss's own fixed-step RK4, in one run.

    python benchmarks/bench_stiff.py [--duration 5] [--target 1e-10] [--repeat 3]

For each loop (ESMO-OCNCS of Sect. 4 iv, BC of Sect. 4 i, and the BC on the two-chamber plant
with the valve and a second-order spool, continuous mode, true states fed):

* the converged reference: ``scipy.integrate.solve_ivp(method='Radau', rtol=1e-10)`` on the
  scenario's compiled right-hand side (``ehss.simulation.family.closed_loop_function``, the
  function the ehss integrator integrates), evaluated on the log grid (1 kHz);
* ehss Radau at the loosest rtol of 1e-8 ... 1e-12 whose largest |x1 error| on the grid is at
  most ``--target`` [m] (default 1e-10);
* scipy ``solve_ivp(Radau, rtol=1e-8)`` on the same right-hand side (the issue's baseline);
* ehss RK4 at dt = 1 us (the default integrator), and its error against the reference.

Tolerances: atol = rtol times the typical magnitude of each state's unit
(``ehss.simulation.radau.default_atol``) for ehss and scipy alike. Wall times are the best of
``--repeat`` interleaved repeats (scipy's once per repeat too). Last line: the ESMO-OCNCS ratio
ehss Radau / scipy Radau (rtol 1e-8) (target <= 1/20).
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np
import scipy.integrate as si

import ehss
from _common import interleaved, machine, table, timed
from ehss import SimSettings
from ehss.simulation.family import closed_loop_function
from ehss.simulation.radau import default_atol

LADDER = (1e-8, 1e-9, 1e-10, 1e-11, 1e-12)


def scenarios(duration: float) -> dict:
    sim = SimSettings(duration=duration, dt=1e-6, log_rate=1000.0)
    out = {
        "ESMO-OCNCS": ehss.paper_setup("ESMO-OCNCS", sim=sim, derivative="analytic"),
        "BC": ehss.paper_setup("BC", sim=sim, derivative="analytic"),
    }
    from ehss.paper.bench_setup import experiment_setup

    ex = experiment_setup("BC", duration=duration)
    out["BC two-chamber + valve + spool"] = ex.replace(
        bench=None, sim=sim, controller=dataclasses.replace(ex.controller, feed="true"))
    return out


def scipy_run(sc, rtol, grid):
    f, x0, n = closed_loop_function(sc)
    t0 = time.perf_counter()
    sol = si.solve_ivp(f, (0.0, sc.sim.duration), x0, method="Radau", rtol=rtol,
                       atol=default_atol(sc, rtol)[:n], t_eval=grid)
    return sol, time.perf_counter() - t0


def with_method(sc, **kw):
    return sc.replace(sim=dataclasses.replace(sc.sim, **kw))


def rows_for(name, sc, target, repeat):
    grid = np.linspace(0.0, sc.sim.duration, int(round(sc.sim.duration * 1000)) + 1)
    ref, ref_wall = scipy_run(sc, 1e-10, grid)
    assert ref.success, ref.message
    print(f"  {name}: reference done ({ref_wall:.3g} s, {ref.nfev} RHS)", flush=True)
    x1 = ref.y[0]
    ehss.simulate(with_method(sc, duration=0.01, method="radau"))  # compiled / cached
    ehss.simulate(with_method(sc, duration=0.01))
    chosen = None
    for rtol in LADDER:
        r = ehss.simulate(with_method(sc, method="radau", rtol=rtol))
        err = float(np.max(np.abs(r["x1"] - x1)))
        print(f"  ehss Radau rtol {rtol:g}: max |x1 error| {err:.3g} m", flush=True)
        if err <= target:
            chosen = (rtol, r, err)
            break
    if chosen is None:
        chosen = (rtol, r, err)
    rtol, r, err = chosen
    rk = ehss.simulate(sc)
    rk_err = float(np.max(np.abs(rk["x1"] - x1)))
    sp, _ = scipy_run(sc, 1e-8, grid)
    sp_err = float(np.max(np.abs(sp.y[0] - x1)))
    radau_sc = with_method(sc, method="radau", rtol=rtol)
    best = interleaved({
        "radau": timed(lambda: ehss.simulate(radau_sc)),
        "scipy": lambda: scipy_run(sc, 1e-8, grid)[1],
        "rk4": timed(lambda: ehss.simulate(sc)),
    }, repeat)
    st = r.stats
    rows = [
        dict(loop=name, tool="ehss Radau IIA(5)", how=f"rtol = {rtol:g}", wall=best["radau"],
             err=err, work=(f"{st['accepted_steps']} steps, {st['rejected_steps']} rejected, "
                            f"{st['jacobian_evaluations']} Jacobians, "
                            f"{st['lu_factorizations']} LU, {st['rhs_evaluations']} RHS")),
        dict(loop=name, tool="scipy solve_ivp Radau", how="rtol = 1e-08", wall=best["scipy"],
             err=sp_err, work=f"{sp.nfev} RHS, {sp.njev} Jacobians, {sp.nlu} LU"),
        dict(loop=name, tool="ehss RK4", how="dt = 1e-06 s", wall=best["rk4"], err=rk_err,
             work=f"{sc.sim.steps} steps"),
    ]
    return rows, ref_wall, best


def main(argv=None) -> float:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=5.0)
    ap.add_argument("--target", type=float, default=1e-10)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    print(machine())
    out = []
    head = None
    for name, sc in scenarios(args.duration).items():
        rows, ref_wall, best = rows_for(name, sc, args.target, args.repeat)
        out += rows
        print(f"{name}: reference scipy Radau rtol 1e-10 took {ref_wall:.3g} s; "
              f"ehss Radau / scipy Radau(1e-8) = {best['radau'] / best['scipy']:.4f}, "
              f"ehss Radau / ehss RK4(1 us) = {best['radau'] / best['rk4']:.4f}", flush=True)
        if head is None:
            head = best["radau"] / best["scipy"]
    print(table(["loop", "tool", "setting", "wall [s]", "max |x1 error| [m]", "work"],
                [[r["loop"], r["tool"], r["how"], f"{r['wall']:.4g}", f"{r['err']:.2g}",
                  r["work"]] for r in out]))
    print(f"ESMO-OCNCS {args.duration:g} s: ehss Radau / scipy Radau(rtol 1e-8) wall = "
          f"{head:.4f} (target <= 0.05)")
    return head


if __name__ == "__main__":
    main()
