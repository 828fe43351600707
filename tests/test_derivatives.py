"""The virtual-control derivative modes (issue 12): 'numeric' converges to the true alpha-dot
as O(dt), 'simulink' (the chained Simulink Derivative blocks, the old 'numeric') does not, and
the first instant is analytic by default or zero when selected.

The exact derivative: the BC on the nominal plant without uncertainty, where the design model
(5) is the plant, so mode 'analytic' (the chain rule on it) is the exact time derivative of
alpha_1, alpha_2 along the trajectory; this is checked independently against a central
difference of the finely logged alpha_1, alpha_2. Against that run at the same dt (RK4: its own
error is O(dt^4), far below what is measured here), the 'numeric' run's alpha-dots and position
must differ by O(dt): halving dt halves the difference.
"""

from __future__ import annotations

import numpy as np
import pytest

import ehss
from ehss import SimSettings
from ehss.errors import ConfigError, ParameterError

DTS = (4e-6, 2e-6, 1e-6)
DURATION = 0.06  # [s]
TAIL = 0.03  # [s]: after the start-up transient


def _run(mode, dt, *, start="analytic", log_rate=1000.0, duration=DURATION):
    sc = ehss.paper_setup("BC", derivative=mode, numeric_start=start,
                          sim=SimSettings(duration=duration, dt=dt, log_rate=log_rate))
    # a fast reference (20 Hz, 10 mm) makes alpha_1-ddot, hence the 'simulink' bias, large
    sc = sc.replace(uncertainty=ehss.Uncertainty(), reference=ehss.Sine(0.01, 20.0))
    return ehss.simulate(sc)


def _max(a):
    return float(np.max(np.abs(a)))


def test_the_analytic_mode_is_the_exact_derivative_here():
    dt = 1e-6
    r = _run("analytic", dt, log_rate=1.0 / dt, duration=0.002)
    t = r["t"]
    for name in ("alpha1", "alpha2"):
        fd = (r[name][2:] - r[name][:-2]) / (t[2:] - t[:-2])  # central difference, O(dt^2)
        exact = r["d" + name][1:-1]
        assert _max(fd - exact) < 1e-5 * _max(exact), name


def test_numeric_converges_like_dt_and_simulink_does_not():
    err = {"numeric": [], "simulink": []}
    for dt in DTS:
        ref = _run("analytic", dt)
        tail = ref["t"] >= TAIL
        for mode in err:
            r = _run(mode, dt)
            err[mode].append({
                "x1": _max(r["x1"] - ref["x1"]),  # the whole run, start included
                "x1_tail": _max((r["x1"] - ref["x1"])[tail]),
                "da1": _max(r["dalpha1"] - ref["dalpha1"]),
                "da2": _max(r["dalpha2"] - ref["dalpha2"]),
            })
    num, sim = err["numeric"], err["simulink"]
    # measured: x1 4.38e-6, 2.19e-6, 1.10e-6 m: first order
    for key in ("x1", "x1_tail", "da1", "da2"):
        for a, b in zip(num, num[1:], strict=False):
            assert 1.8 < a[key] / b[key] < 2.2, (key, a[key], b[key])
    assert num[-1]["x1"] < 2e-6
    # 'simulink': the stage bias alpha_1-ddot/(3 theta_1) moves the steady tracking by a fixed
    # amount (measured 2.09e-4 m at every dt), 800 times the 'numeric' difference at 1 us
    tails = [e["x1_tail"] for e in sim]
    assert max(tails) / min(tails) < 1.01
    assert min(tails) > 100 * num[-1]["x1_tail"]


def test_the_first_instant_is_analytic_by_default_and_zero_when_selected():
    dt = 2e-6
    ref = _run("analytic", dt, log_rate=1.0 / dt, duration=1e-4)
    r = _run("numeric", dt, log_rate=1.0 / dt, duration=1e-4)
    assert r["dalpha1"][0] == ref["dalpha1"][0] != 0.0
    assert r["dalpha2"][0] == ref["dalpha2"][0] != 0.0
    # the second instant: alpha_1-dot a difference, alpha_2-dot still analytic (a difference
    # would pair an alpha_2 built on the analytic alpha_1-dot with one built on a difference)
    assert r["dalpha1"][1] != ref["dalpha1"][1]
    assert abs(r["dalpha1"][1] / ref["dalpha1"][1] - 1.0) < 1e-3
    assert abs(r["dalpha2"][1] / ref["dalpha2"][1] - 1.0) < 1e-3
    for zero in (_run("numeric", dt, start="zero", log_rate=1.0 / dt, duration=1e-4),
                 _run("simulink", dt, log_rate=1.0 / dt, duration=1e-4)):
        assert zero["dalpha1"][0] == 0.0 and zero["dalpha2"][0] == 0.0
        assert abs(zero["dalpha1"][1] / ref["dalpha1"][1] - 1.0) < 1e-3
    # the zero start turns the alpha_2 jump into an impulse that does not shrink with dt
    # (measured 1.15e-3 m against 2.2e-6 m with the analytic start)
    full = _run("analytic", dt)
    assert _max(_run("numeric", dt, start="zero")["x1"] - full["x1"]) > 100 * _max(
        _run("numeric", dt)["x1"] - full["x1"])


def test_every_mode_name_is_accepted_where_modes_are_parsed(tmp_path):
    from ehss.cli.config import load_scenario
    from ehss.cli.main import _derivative
    from ehss.paper.settings import DERIVATIVE_MODES, ReproduceSettings, parse_derivative

    assert DERIVATIVE_MODES == ("analytic", "numeric", "filter", "simulink")
    assert ReproduceSettings().derivative == "simulink"  # the published numbers' mode
    for mode in DERIVATIVE_MODES:
        assert ehss.BC(derivative=mode).derivative == mode
        assert parse_derivative(mode) == mode
        assert _derivative(mode) == mode
        assert ReproduceSettings(derivative=mode, controllers=("BC",)).derivative_for(
            "BC") == mode
    assert parse_derivative("BC=simulink,OCNCS=numeric") == {"BC": "simulink",
                                                             "OCNCS": "numeric"}
    cfg = tmp_path / "s.toml"
    head = '[sim]\nduration = 0.01\n[controller]\ntype = "OCNCS"\n'
    cfg.write_text(head + 'derivative = "numeric"\nnumeric_start = "zero"\n')
    c = load_scenario(cfg).scenario.controller
    assert (c.derivative, c.numeric_start) == ("numeric", "zero")
    cfg.write_text(head + 'derivative = "simulink"\n')
    assert load_scenario(cfg).scenario.controller.derivative == "simulink"
    with pytest.raises(ParameterError, match="numeric_start"):
        ehss.BC(numeric_start="linear")
    with pytest.raises(ConfigError):
        parse_derivative("spline")
