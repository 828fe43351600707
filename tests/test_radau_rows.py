"""The rows of X the integrators integrate on the two-chamber plant (with a spool): the
leading rows [0, I[I_LIVE_FRONT]) and the plant's extra rows [X_PLANT_EXTRA, I[I_NXA]), not
the unused component capacity between them (ehss.simulation.radau, module docstring; the RK4
loop's ``_stage_input``).

"Before" is the same scenario with I[I_LIVE_FRONT] = X_PLANT_EXTRA: every row of X integrated,
the formulation of the branch point (the Radau norms over all NX rows), run here beside it.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ehss.core import layout as L
from ehss.core.slots import region
from ehss.paper.bench_setup import experiment_setup
from ehss.simulation import SimSettings
from ehss.simulation import radau as R
from ehss.simulation.family import family, loop_key
from ehss.simulation.kernel import workspace

DURATION = 0.01
RTOL = 1e-9


def _two_chamber(method: str):
    ex = experiment_setup("BC", duration=DURATION)
    sim = SimSettings(duration=DURATION, dt=1e-6, log_rate=1000.0, method=method,
                      **({"rtol": RTOL} if method == "radau" else {}))
    return ex.replace(bench=None, sim=sim,
                      controller=dataclasses.replace(ex.controller, feed="true"))


def _run(sc, every_row: bool):
    """(log, stats, solver stats) of ``sc``; every_row: all NX rows integrated (before)."""
    fam = family(loop_key(sc))
    P, I, S, X = sc.pack()
    if every_row:
        I[L.I_LIVE_FRONT] = L.X_PLANT_EXTRA  # [0, X_PLANT_EXTRA) and the extras: all of X
    log = np.zeros((int(sc.sim.steps // sc.sim.log_every) + 2, L.NL))
    stats = np.zeros(L.NS)
    if sc.sim.method == "rk4":
        fam.simulate_into(0.0, X, S, P, I, log, stats, workspace())
        rs = None
    else:
        run = R.RadauRun(fam, sc)
        if every_row:  # the atol of every row of X, as the branch point passed it
            run.run_atol = run.atol
            run.rows = L.NX
        run.simulate_into(0.0, X, S, P, I, log, stats, workspace())
        rs = run.stats()
    assert stats[L.S_STATUS] == L.ST_OK
    return log[: int(stats[L.S_NLOG])], X, rs


def test_two_chamber_live_rows_leave_out_the_unused_capacity():
    sc = _two_chamber("radau")
    rows = sc.live_rows()
    extra = list(range(L.X_PLANT_EXTRA, L.NX))
    assert sc.active_rows() == L.NX and rows[-len(extra):] == extra
    front = sc.live_front()
    assert rows[:front] == list(range(front))
    ctrl_base, ctrl_cap = region("X", "controller")
    obs_base, obs_cap = region("X", "observer")
    unused = set(range(ctrl_base, obs_base + obs_cap)) - set(sc.controller.state_rows())
    assert unused and not unused & set(rows)
    I = sc.pack()[1]
    assert I[L.I_LIVE_FRONT] == front and I[L.I_NXA] == L.NX


def test_two_chamber_radau_integrates_the_live_rows_and_keeps_its_trajectory():
    sc = _two_chamber("radau")
    log, X, rs = _run(sc, every_row=False)
    log0, X0, rs0 = _run(sc, every_row=True)
    n_live = len(sc.live_rows())
    assert rs["integrated_rows"] == n_live < L.NX and rs0["integrated_rows"] == L.NX
    assert log.shape == log0.shape
    # the same trajectory to the tolerance: the norm now divides by n_live, not NX
    # (sqrt(NX / n_live) ~ 1.5 times stricter), so the steps differ, the solution does not
    # beyond the error allowed: |dx1| <= 10 atol_x1, |dx3| <= 10 (atol_x3 + rtol |x3|)
    atol = R.default_atol(sc, RTOL)
    assert np.max(np.abs(log[:, L.L_X1] - log0[:, L.L_X1])) <= 10 * atol[L.X_X1]
    assert np.all(np.abs(log[:, L.L_X3] - log0[:, L.L_X3])
                  <= 10 * (atol[L.X_X3] + RTOL * np.abs(log0[:, L.L_X3])))
    # the first row logs the start (the plant's extra rows too: not a Jacobian's difference
    # point), as the RK4 loop logs it
    X_start = sc.initial_state()
    cols = {name: col for name, _unit, col in sc.log_columns()}
    for name, row in (("p1", L.X_P1), ("p2", L.X_P2), ("V_cav1", L.X_VC1), ("V_cav2", L.X_VC2)):
        assert log[0, cols[name]] == X_start[row], name
    # the rows not integrated keep their start values
    unused = [i for i in range(L.NX) if i not in sc.live_rows()]
    assert np.array_equal(X[unused], sc.initial_state()[unused])


def test_two_chamber_rk4_over_the_live_rows_is_bit_identical():
    sc = _two_chamber("rk4").replace(sim=SimSettings(duration=2e-3, dt=1e-6, log_rate=1e4))
    log, X, _ = _run(sc, every_row=False)
    log0, X0, _ = _run(sc, every_row=True)
    assert np.array_equal(log, log0) and np.array_equal(X, X0)
