"""Sampled mode with the plant integrated by the stiff integrator between the samples
(``SimSettings(mode='sampled', method='radau')``, :func:`ehss.simulation.radau.radau_sampled_run`):
the same sampled controller as the RK4 loop, the plant converged; and the bench study's
converged rows built on it (:func:`ehss.paper.bench_study.converged_rows`)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

import ehss
from ehss.controllers import PID
from ehss.paper.bench_setup import experiment_setup
from ehss.plant import Uncertainty
from ehss.signals import Sine
from ehss.simulation import InitialState, Scenario, SimSettings


def _radau(sc, rtol=1e-10):
    return sc.replace(sim=dataclasses.replace(sc.sim, method="radau", rtol=rtol))


def test_sampled_radau_is_what_sampled_rk4_converges_to():
    """The bench's BC (two-chamber plant through the valve and spool, sensors with seeded
    noise, 16-bit A/D, 12-bit D/A, 0.2 ms delay) over 20 samples: RK4 at dt = 1e-4 s (the
    study's step) is within 1e-9 m and 100 Pa of the Radau run, RK4 at 1e-5 s within 1e-12 m
    and 0.1 Pa (measured 2.7e-10 m, 27 Pa and 4.3e-14 m, 2.3e-3 Pa: fourth order), and the
    sampled signals the controller saw (readings, command) are the same."""
    sc = experiment_setup("BC", duration=0.02)
    ra = ehss.simulate(_radau(sc))
    assert ra.status == "ok" and ra.stats["method"] == "radau"
    assert ra.stats["accepted_steps"] > 0
    errs = []
    for dt, ex1, ex3 in ((1e-4, 1e-9, 100.0), (1e-5, 1e-12, 0.1)):
        rk = ehss.simulate(sc.replace(sim=dataclasses.replace(sc.sim, dt=dt)))
        assert len(rk) == len(ra)
        np.testing.assert_allclose(rk["t"], ra["t"], rtol=0, atol=1e-15)
        e1 = np.max(np.abs(rk["x1"] - ra["x1"]))
        e3 = np.max(np.abs(rk["x3"] - ra["x3"]))
        assert e1 < ex1 and e3 < ex3, (dt, e1, e3)
        np.testing.assert_array_equal(rk["u"], ra["u"])
        np.testing.assert_array_equal(rk["y_measured"], ra["y_measured"])
        errs.append(e1)
    assert errs[1] < 1e-2 * errs[0]  # it converges (fourth order: 1e-4 for a tenth of dt)


def _constant_command(mode: str) -> Scenario:
    """The plant (5) under a constant command: a PID without gains (Q_L = 0 at every sample
    and every stage), the plant driven by the disturbances Delta_1, Delta_2 and its start."""
    kw = dict(duration=0.05, dt=1e-4, log_rate=1e4, method="radau", rtol=1e-11)
    sim = (SimSettings(mode="sampled", Ts=1e-3, **kw) if mode == "sampled" else
           SimSettings(**kw))
    return Scenario(controller=PID(kp=0.0, ki=0.0, kd=0.0, kff=0.0),
                    uncertainty=Uncertainty(delta1=Sine(2.0, 20.0), delta2=Sine(1e9, 30.0)),
                    initial=InitialState(x1=1e-3, x2=0.01, x3=1e6), sim=sim)


def test_a_constant_command_sampled_is_the_continuous_plant():
    """With a command that does not change, holding it between samples changes nothing: the
    sampled Radau run is the continuous Radau run of the same plant to the tolerance."""
    s = ehss.simulate(_constant_command("sampled"))
    c = ehss.simulate(_constant_command("continuous"))
    assert s.status == c.status == "ok"
    np.testing.assert_array_equal(s["t"], c["t"])
    for k, scale in (("x1", 1e-3), ("x2", 1e-2), ("x3", 1e6)):
        assert np.max(np.abs(c[k])) > 1e-3 * scale  # the plant moves
        assert np.max(np.abs(s[k] - c[k])) < 1e-8 * scale, k


def test_sampled_mode_runs_numeric_derivatives_and_the_measured_feed_by_radau():
    """What mode 'continuous' refuses for 'radau' (a difference against the last fixed step)
    is a difference of samples in mode 'sampled', so it runs."""
    sc = experiment_setup("OCNCS", duration=0.01, derivative="numeric")
    assert sc.controller.feed == "measured"
    r = ehss.simulate(_radau(sc, 1e-8))
    assert r.status == "ok" and r.stats["accepted_steps"] > 0


def test_converged_rows_of_the_bench_study(tmp_path):
    """The report shows each row's converged counterpart with the difference beside it;
    results.json and the CSV tables carry them; the same seeds as the RK4 rows."""
    from ehss.paper.bench_study import run_experiment_study

    data = run_experiment_study(tmp_path, controllers=("BC", "ESMO-OCNCS"), duration=0.6,
                                window=(0.1, None), seeds=2, figures=False,
                                observer_check=False)
    js = json.loads((tmp_path / "results.json").read_text())
    for name in ("BC", "ESMO-OCNCS"):
        conv = js[name]["converged"]
        assert conv["method"] == "radau" and conv["seeds"] == [0, 1]
        assert conv["status"] == ["ok", "ok"] and min(conv["steps"]) > 0
        pe_rk, pe_c = js[name]["metrics"]["pe"], conv["metrics"]["pe"]
        assert pe_c > 0 and conv["difference"]["pe"] == pytest.approx(pe_rk - pe_c)
        assert abs(conv["relative_difference"]["pe"]) < 0.5  # the same loop, converged
    assert "Radau" in js["assumptions"]["converged_rows"]
    md = (tmp_path / "report.md").read_text()
    assert "## Converged rows: the plant by Radau between the samples" in md
    assert "RK4 - converged" in md
    head = (tmp_path / "table4.csv").read_text().splitlines()
    cols = head[0].split(",")
    i = cols.index("pe_converged")
    assert float(head[1].split(",")[i]) == pytest.approx(js["BC"]["converged"]["metrics"]["pe"])
    assert data["timing_s"]["converged"] > 0


def test_no_converged_skips_the_bench_rows(tmp_path):
    from ehss.cli.main import main

    out = tmp_path / "exp"
    rc = main(["reproduce", "--experiment", "--out", str(out), "--duration", "0.6",
               "--controllers", "BC", "--seeds", "1", "--sensitivity", "none",
               "--no-converged", "--no-figures", "-q"])
    assert rc == 0
    js = json.loads((out / "results.json").read_text())
    assert "converged" not in js["BC"]
    assert js["assumptions"]["converged_rows"] == "off (--no-converged)"
    assert "Converged rows" not in (out / "report.md").read_text()


def test_a_plugin_law_samples_through_its_own_family():
    """The sampled Radau run of a plug-in law calls its family's control_sample (the plug-in's
    law), not the built-in one: the plug-in PID gives the built-in PID's numbers."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent / "plugins"))
    from pid_plugin import PIDPlugin

    base = ehss.paper_setup("OCNCS", derivative="analytic", sim=SimSettings(
        duration=0.02, dt=1e-5, mode="sampled", Ts=1e-4, method="radau", rtol=1e-9))
    gains = dict(kp=2.0, ki=10.0, kd=0.01, kff=1.0)
    a = ehss.simulate(base.replace(controller=PID(**gains)))
    b = ehss.simulate(base.replace(controller=PIDPlugin(**gains)))
    assert a.status == b.status == "ok" and a.stats["accepted_steps"] > 0
    np.testing.assert_allclose(b["x1"], a["x1"], rtol=0, atol=1e-15)
    assert np.max(np.abs(a["u"])) > 0
