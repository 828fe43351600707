"""The stiff integrator (``SimSettings(method='radau')``, ehss.simulation.radau): its order on a
problem with a closed-form solution, its error against the tolerance, the barrier crossing
located as an event, agreement with scipy's Radau on the same compiled closed loop, and the
refusals of what is not an ODE.

Analytic first: the open-loop plant (5) with Q_L = 0 driven by sines is linear, and its exact
solution is the matrix exponential of tests/test_kernel.py's ``_exact``.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import scipy.integrate as si

import ehss
from ehss.controllers import PID
from ehss.controllers.base import COMMON_I
from ehss.core import layout as L
from ehss.errors import ParameterError
from ehss.plant import Uncertainty
from ehss.signals import Sine
from ehss.simulation import InitialState, Scenario, SimSettings
from ehss.simulation import radau as R
from ehss.simulation.family import closed_loop_function
from ehss.simulation.kernel import workspace
from test_kernel import A1, A2, T_END, X0, F, _exact

CI = COMMON_I.at


def _open_loop_radau(h=None, rtol=1e-10):
    """x(T_END) of the open-loop linear plant by radau_run: fixed steps h, or adaptive."""
    sc = Scenario(
        controller=PID(kp=0.0, ki=0.0, kd=0.0, kff=0.0),
        uncertainty=Uncertainty(delta1=Sine(A1, F), delta2=Sine(A2, F)),
        initial=InitialState(x1=X0[0], x2=X0[1], x3=X0[2]),
        sim=SimSettings(duration=T_END, dt=T_END / 50, log_rate=None, method="radau",
                        rtol=rtol),
    )
    P, I, S, X = sc.pack()
    I[CI.kind] = 0  # no control law: Q_L = 0
    log = np.zeros((60, L.NL))
    stats = np.zeros(L.NS)
    opts = np.zeros(R.NRO)
    opts[R.RO.rtol] = 1e-13 if h else rtol
    opts[R.RO.hmax] = T_END
    opts[R.RO.max_steps] = 1e6
    if h:
        opts[R.RO.h0] = h
        opts[R.RO.fixed] = 1.0
    atol = R.default_atol(sc, opts[R.RO.rtol])
    rs = np.zeros(R.NRS)
    R.radau_run(0.0, X, log, stats, R.RadauLoop(S, P, I, workspace()), R.work_arrays(),
                R.RadauControl(opts, atol, rs))
    assert stats[L.S_STATUS] == L.ST_OK
    assert rs[R.RS.t_stop] == T_END
    return X[:3].copy(), log[: int(stats[L.S_NLOG])], rs


def _rel_err(x):
    xe = _exact(T_END)
    return float(np.linalg.norm((x - xe) / np.abs(xe)))


def test_radau_fixed_steps_are_fifth_order():
    hs = (T_END / 25, T_END / 50, T_END / 100)
    errs = [_rel_err(_open_loop_radau(h)[0]) for h in hs]
    ratios = [errs[i] / errs[i + 1] for i in range(2)]
    # Radau IIA (3 stages): halving h divides the global error by 2^5 = 32
    assert all(26.0 < r < 38.0 for r in ratios), (errs, ratios)
    assert errs[-1] > 1e-13  # above round-off, so the ratios measure the method


def test_radau_adaptive_error_follows_the_tolerance_and_logs_on_the_grid():
    errs = []
    for rtol in (1e-5, 1e-7, 1e-9):
        x, log, rs = _open_loop_radau(rtol=rtol)
        errs.append(_rel_err(x))
        assert errs[-1] < 50 * rtol
        # the log is on the fixed grid (every dt), from the dense output, and agrees with the
        # exact solution there too
        assert log[:, L.L_T] == pytest.approx(np.linspace(0.0, T_END, 51), abs=1e-15)
        xe = np.array([_exact(t) for t in log[:, L.L_T]])
        assert np.max(np.abs(log[:, L.L_X1] - xe[:, 0])) < 50 * rtol * np.max(np.abs(xe[:, 0]))
        assert rs[R.RS.accepted] < 1000
    assert errs[0] > errs[1] > errs[2]
    # tighter tolerance: more steps, but the error per decade of rtol shrinks (order 5 steps)
    assert errs[0] / errs[2] > 100


def _scipy_reference(sc, t_end, rtol, events=None, t_eval=None):
    f, x0, n = closed_loop_function(sc)
    return si.solve_ivp(f, (sc.sim.t0, t_end), x0, method="Radau", rtol=rtol,
                        atol=R.default_atol(sc, rtol)[:n], events=events, t_eval=t_eval,
                        dense_output=True)


@pytest.mark.parametrize("derivative", ["analytic", "filter"])
def test_esmo_ocncs_agrees_with_scipy_radau_on_the_same_loop(derivative):
    sim = SimSettings(duration=0.02, dt=1e-6, log_rate=2000.0, method="radau", rtol=1e-10)
    sc = ehss.paper_setup("ESMO-OCNCS", sim=sim, derivative=derivative)
    r = ehss.simulate(sc)
    ref = _scipy_reference(sc, 0.02, 1e-10, t_eval=r.t)
    assert ref.success
    assert np.max(np.abs(r["x1"] - ref.y[0])) < 1e-11  # [m]; PE about 1e-4 m
    assert np.max(np.abs(r["x_hat3"] - ref.y[5])) < 1e-3  # [Pa]
    s = r.stats
    assert s["method"] == "radau" and s["accepted_steps"] > 0
    assert s["jacobian_evaluations"] >= 1 and s["lu_factorizations"] >= 1
    assert s["rhs_evaluations"] > s["accepted_steps"]
    assert len(r) == 41 and r.t[-1] == pytest.approx(0.02, abs=1e-15)


def test_rk4_converges_towards_the_radau_solution_only_slowly():
    # the stiffness the method is for: RK4 at dt = 1 us is still 1e-8 m away (first order)
    sim = SimSettings(duration=0.05, dt=1e-6, log_rate=2000.0)
    sc = ehss.paper_setup("ESMO-OCNCS", sim=sim, derivative="analytic")
    rk = ehss.simulate(sc)
    ra = ehss.simulate(sc.replace(sim=dataclasses.replace(sim, method="radau", rtol=1e-10)))
    assert np.max(np.abs(rk["x1"] - ra["x1"])) > 1e-9


def _bc_with_violations():
    """BC (no barrier: violations are counted, not stopped at) with k_b below its error."""
    sim = SimSettings(duration=0.3, dt=1e-5, log_rate=1000.0, method="radau", rtol=1e-10)
    sc = ehss.paper_setup("BC", sim=sim, derivative="analytic")
    return sc.replace(controller=dataclasses.replace(sc.controller, kb=2e-5))


def test_the_barrier_crossing_is_located_as_an_event():
    sc = _bc_with_violations()
    r = ehss.simulate(sc)
    t_hit = r.stats["kb_first_violation"]
    assert t_hit is not None and r.stats["barrier_event_time"] == t_hit
    # the same crossing located independently: scipy's event finder on the same loop
    kb = sc.controller.kb

    def enter(t, x):
        return kb - abs(x[0] - float(sc.reference(t)))

    def leave(t, x):
        return kb - abs(x[0] - float(sc.reference(t)))

    enter.direction = -1
    leave.direction = 1
    ref = _scipy_reference(sc, 0.3, 1e-12, events=[enter, leave])
    t_ref = ref.t_events[0][0]
    assert t_hit == pytest.approx(t_ref, abs=1e-9)
    # on the crossing, |z1| = k_b to the solver's accuracy, and before it |z1| < k_b
    x_hit = ref.sol(t_hit)[0]
    assert abs(abs(x_hit - float(sc.reference(t_hit))) - kb) < 1e-12
    # the time spent beyond k_b: the sum of the located intervals, against scipy's
    ex, out = ref.t_events
    inside = sum(b - a for a, b in zip(ex, out, strict=False))
    if len(ex) > len(out):
        inside += 0.3 - ex[-1]
    assert r.stats["kb_violation_time"] == pytest.approx(inside, abs=1e-8)


def test_a_raise_mode_barrier_law_stops_on_the_crossing():
    """OCNCS with on_violation='raise', started at rest on a fast reference it cannot follow
    (through the valve): the run stops at the root of k_b - |z1| on the collocation polynomial,
    not at the end of the step that overshot it; the final state and the largest |z1|
    reported are those at the crossing."""
    sim = SimSettings(duration=0.01, dt=1e-5, log_rate=1e3, method="radau", rtol=1e-9)
    sc = ehss.paper_setup("OCNCS", sim=sim, derivative="analytic")
    sc = sc.replace(controller=dataclasses.replace(sc.controller, kb=2e-4, on_violation="raise"),
                    reference=ehss.Sine(0.02, 20.0),
                    plant=dataclasses.replace(sc.plant, input="valve"))
    with pytest.raises(ehss.ConstraintViolationError) as info:
        ehss.simulate(sc)
    err = info.value
    t_hit = err.result.stats["barrier_event_time"]
    assert err.time == t_hit == err.result.stats["kb_first_violation"]
    z1 = err.state["x1"] - float(sc.reference(t_hit))
    assert abs(abs(z1) - 2e-4) < 1e-12
    assert err.result.stats["max_abs_z1"] == pytest.approx(2e-4, rel=1e-9)
    assert err.result.stats["accepted_steps"] >= 1 and t_hit < 1e-3


@pytest.mark.parametrize("change, words", [
    (dict(derivative="numeric"), "fixed-step solver"),
    (dict(derivative="simulink"), "fixed-step solver"),
    (dict(feed="measured"), "fixed step"),
])
def test_what_is_not_an_ode_is_refused_with_the_reason(change, words):
    sc = ehss.paper_setup("OCNCS", derivative="analytic")
    with pytest.raises(ParameterError, match=words):
        sc.replace(controller=dataclasses.replace(sc.controller, **change),
                   sim=SimSettings(duration=0.01, method="radau"))


def test_sampled_mode_takes_radau_and_rtol_is_checked():  # (tests/test_radau_sampled.py)
    s = SimSettings(duration=0.01, mode="sampled", Ts=1e-3, dt=1e-5, method="radau")
    assert s.method == "radau"
    with pytest.raises(ParameterError, match="rtol"):
        SimSettings(rtol=1.0)


def test_radau_in_toml_and_a_plugin_law(tmp_path):
    import sys
    from pathlib import Path

    from ehss.cli.config import load_scenario

    sys.path.insert(0, str(Path(__file__).parent / "plugins"))
    from pid_plugin import PIDPlugin

    toml = tmp_path / "s.toml"
    toml.write_text('[sim]\nduration = 0.02\ndt = 1e-5\nmethod = "radau"\nrtol = 1e-9\n'
                    '[controller]\ntype = "BC"\nderivative = "analytic"\n')
    sc = load_scenario(toml).scenario
    assert sc.sim.method == "radau" and sc.sim.rtol == 1e-9
    assert ehss.simulate(sc).stats["method"] == "radau"
    # a plug-in law runs through its own compiled copy of the integrator: the built-in PID's
    # numbers to round-off (the same arithmetic, one compiled family each)
    base = ehss.paper_setup("OCNCS", sim=SimSettings(duration=0.02, dt=1e-5, method="radau"),
                            derivative="analytic")
    gains = dict(kp=2.0, ki=10.0, kd=0.01, kff=1.0)
    a = ehss.simulate(base.replace(controller=PID(**gains)))
    b = ehss.simulate(base.replace(controller=PIDPlugin(**gains)))
    assert np.array_equal(a["x1"], b["x1"])
    assert math.isfinite(a["x1"][-1]) and a.stats["accepted_steps"] > 0


SHORT = """
[sim]
duration = 0.05
dt = 1e-5
[controller]
type = "OCNCS"
derivative = "{deriv}"
"""


def test_cli_method_option(tmp_path, capsys):
    from ehss.cli.main import main

    cfg = tmp_path / "s.toml"
    cfg.write_text(SHORT.format(deriv="analytic"))
    rc = main(["simulate", str(cfg), "--method", "radau", "--rtol", "1e-9", "--out",
               str(tmp_path / "o"), "-q", "--no-figures"])
    assert rc == 0, capsys.readouterr().err
    res = ehss.load_result(tmp_path / "o" / "result.npz")
    assert res.stats["method"] == "radau" and res.stats["rtol"] == 1e-9
    cfg.write_text(SHORT.format(deriv="numeric"))
    rc = main(["simulate", str(cfg), "--method", "radau", "--out", str(tmp_path / "p"), "-q"])
    assert rc == 2 and "fixed-step solver" in capsys.readouterr().err
    # the reproduction's default derivative mode is 'simulink': refused before anything runs
    rc = main(["reproduce", "--method", "radau", "--out", str(tmp_path / "r"), "-q"])
    assert rc == 2 and "--derivative analytic" in capsys.readouterr().err
    rc = main(["reproduce", "--method", "radau", "--derivative", "analytic", "--controllers",
               "BC,ESMO-OCNCS", "--duration", "0.2", "--window", "0.1,0.2", "--sensitivity",
               "none", "--no-figures", "--out", str(tmp_path / "r"), "-q"])
    assert rc == 0, capsys.readouterr().err
    st = ehss.load_result(tmp_path / "r" / "runs" / "esmo_ocncs.npz").stats
    assert st["method"] == "radau"


def test_a_tolerance_looser_than_the_sliding_layer_is_warned_about():
    """The ESMO's x_hat3 layer is delta3 = 0.05 Pa wide against |x3| ~ 1e7 Pa: at rtol 1e-6 a
    step may leave it and the steps can collapse (the ESMO-RABC's, 5e-4 Pa wide: 309,000
    steps for 5 s at 1e-6 against 3,467 at 1e-9, measured), so the run says so before it
    starts; the paper's rtol of 1e-8 holds the layer."""
    from ehss.simulation.family import kernels_for
    from ehss.simulation.radau import RadauRun, ToleranceWarning

    def scenario(rtol):
        return ehss.paper_setup("ESMO-OCNCS", derivative="analytic",
                                sim=SimSettings(duration=0.001, method="radau", rtol=rtol))

    loose = scenario(1e-6)
    with pytest.warns(ToleranceWarning, match=r"delta3 = 0\.05 Pa.*Tighten rtol"):
        RadauRun(kernels_for(loose), loose)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", ToleranceWarning)
        tight = scenario(1e-8)
        RadauRun(kernels_for(tight), tight)
        bc = ehss.paper_setup("BC", derivative="analytic",  # no observer: no layer
                              sim=SimSettings(duration=0.001, method="radau", rtol=1e-4))
        RadauRun(kernels_for(bc), bc)
