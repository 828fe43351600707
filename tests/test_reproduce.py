"""The reproduction of Sect. 4 (ehss.paper.reproduce, ehss.paper.runs,
ehss.paper.unstated_choices, ehss.paper.reproduction_report): analytic checks first, then a
complete coarse run that must write every file, then the golden Table 2 at the default settings.

Budget: the coarse run (dt = 1e-5 s, 2 s, quick sensitivity, figures) and the default-settings
golden run (dt = 1e-6 s, 5 s, four runs) keep this file well under 90 s once numba has cached
the kernel.
"""

from __future__ import annotations

import csv
import json
import math
import re

import numpy as np
import pytest

import ehss
from ehss.errors import ConfigError
from ehss.metrics import METRIC_KEYS
from ehss.paper.published import CONTROLLERS, PAPER_TABLES
from ehss.paper.reproduce import reproduce
from ehss.paper.reproduction_outputs import FIGURE_NUMBERS, format_tables
from ehss.paper.runs import run_controller, run_many, score
from ehss.paper.settings import ReproduceSettings, parse_derivative, trajectory_initial_state
from ehss.paper.unstated_choices import (
    VARIANTS,
    conclusions,
    fit_phasor,
    has_paper_shape,
    linear_prediction,
    paper_consistency,
)
from ehss.paper.unstated_choices.variants import apply_changes

# ---------------------------------------------------------------------------- analytic checks


def test_paper_rows_imply_about_2000_samples_and_pure_sinusoids():
    """CI half-width = 1.96 sigma / sqrt(n) with sigma = |CV mean| gives n ~ 2000 in every row,
    and PE/RMSE = sqrt(2) (within the printed rounding and 0.1 %): a steady sinusoid."""
    cons = paper_consistency()
    for name in CONTROLLERS:
        c = cons[name]
        assert 1900 < c["implied_n"] < 2200, name
        lo, hi = c["pe_over_rmse_range"]
        assert lo / 1.001 <= math.sqrt(2) <= hi * 1.001, name
        assert c["kurtosis"] == pytest.approx(1.5, abs=1e-3)
        assert c["sigma_over_rmse"] == pytest.approx(1.0, abs=0.03)
    # the OCNCS row's NSE, RSR and R-squared contradict its own RMSE and PE; the others agree
    assert set(cons["OCNCS"]["inconsistent"]) == {"nse", "rsr", "r2"}
    for name in ("BC", "ESMO-RABC", "ESMO-OCNCS"):
        assert cons[name]["inconsistent"] == [], name


def test_linear_prediction_matches_the_quasi_static_formula():
    """At a low frequency the BC's error is (Delta_1 + theta_1 Delta_2 / k3) / (1 + k1 k2 +
    theta_1^2 k1 / k3) (exact derivatives), and the OCNCS's kb^2 (Delta_1 + theta_1 Delta_2/k3)
    to first order."""
    sc = ehss.paper_setup("BC", derivative="numeric")
    sc = sc.replace(reference=ehss.Sine(0.01, 1e-4),
                    uncertainty=ehss.Uncertainty(delta1=ehss.Sine(2.0, 1e-4),
                                                 delta2=ehss.Sine(2e9, 1e-4)))
    th1 = sc.plant.params.theta1
    c = sc.controller
    qs = (2.0 + th1 * 2e9 / c.k3) / (1 + c.k1 * c.k2 + th1**2 * c.k1 / c.k3)
    pred = linear_prediction(sc)
    assert pred["amplitude"] == pytest.approx(qs, rel=1e-6)
    assert pred["in_phase"] == pytest.approx(qs, rel=1e-6)

    oc = ehss.paper_setup("OCNCS", derivative="numeric")
    oc = oc.replace(reference=sc.reference, uncertainty=sc.uncertainty)
    kb2 = oc.controller.kb ** 2
    assert linear_prediction(oc)["amplitude"] == pytest.approx(
        kb2 * (2.0 + th1 * 2e9 / oc.controller.k3), rel=1e-3)
    # the printed signs and a sampled law are outside the model
    assert linear_prediction(ehss.paper_setup("BC", signs="paper")) is None


def test_fit_phasor_recovers_sine_and_cosine():
    t = np.linspace(0, 2, 2001)
    x = 3.0 * np.sin(2 * np.pi * t) - 0.5 * np.cos(2 * np.pi * t) + 0.1
    z = fit_phasor(t, x, 1.0)
    assert z.real == pytest.approx(3.0) and z.imag == pytest.approx(-0.5)


def test_has_paper_shape():
    assert has_paper_shape({"pe": math.sqrt(2), "rmse": 1.0})
    assert not has_paper_shape({"pe": 3.0, "rmse": 1.0})
    assert not has_paper_shape(None)


def test_trajectory_initial_state_starts_with_z_equal_to_zero():
    """On the trajectory x2(0) = y_d-dot(0) and x3(0) holds x2-dot = y_d-ddot: no transient."""
    s = ReproduceSettings(controllers=("OCNCS",), duration=0.3, dt=1e-5, initial="trajectory")
    sc = s.scenario("OCNCS")
    ini = trajectory_initial_state(sc)
    assert ini.x2 == pytest.approx(0.01 * 2 * np.pi)
    p = sc.plant.params
    assert ini.x3 == pytest.approx(p.theta2 * ini.x2 / p.theta1)
    rest = run_controller(s.replace(initial="rest"), "OCNCS").result
    traj = run_controller(s, "OCNCS").result
    # from rest the error peaks early (the start-up transient); on the trajectory it does not
    assert np.max(np.abs(rest["z1"][:100])) > 1.5 * np.max(np.abs(traj["z1"][:100]))


def test_settings_validation_and_derivative_parsing():
    assert parse_derivative("numeric") == "numeric"
    assert parse_derivative("BC=analytic, ESMO-OCNCS=filter") == {
        "BC": "analytic", "ESMO-OCNCS": "filter"}
    s = ReproduceSettings(derivative="BC=analytic")
    assert s.derivative_for("BC") == "analytic" and s.derivative_for("OCNCS") == "simulink"
    assert s.metric_window() == (3.0, 5.0)
    assert ReproduceSettings(duration=1.0).metric_window() == (0.0, 1.0)
    for bad in (dict(controllers=("LQR",)), dict(derivative="euler"),
                dict(derivative="XX=numeric"), dict(window=(6.0, 7.0)),
                dict(window=(2.0, 1.0)), dict(initial="moving"), dict(result_format="xls"),
                dict(dt=-1e-6), dict(controllers=("BC", "BC"))):
        with pytest.raises(ConfigError):
            ReproduceSettings(**bad)


def test_unknown_override_keys_name_the_key_and_the_valid_ones():
    for overrides, key, valid in (({"BC": {"k9": 1.0}}, "overrides.BC.k9", "k1"),
                                  ({"*": {"gain": 1.0}}, "overrides.*.gain", "feed"),
                                  ({"bc": {"k1": 1.0}}, "overrides.bc", "ESMO-OCNCS")):
        with pytest.raises(ConfigError, match=re.escape(key)) as info:
            ReproduceSettings(overrides=overrides)
        assert valid in str(info.value) and info.value.path == key
    # a known field is applied
    s = ReproduceSettings(overrides={"BC": {"k1": 130.0}})
    assert s.scenario("BC").controller.k1 == 130.0
    # the variants' changes: a field of the settings, or an error naming the valid ones
    with pytest.raises(ConfigError, match=r"changes\.dtt: unknown field; valid fields: .*\bdt\b"):
        apply_changes(ReproduceSettings(), {"dtt": 1e-5})
    merged = apply_changes(s, {"dt": 1e-5, "overrides": {"BC": {"k2": 125.0}}})
    assert merged.dt == 1e-5 and merged.overrides == {"BC": {"k1": 130.0, "k2": 125.0}}
    # the controller options of paper_setup
    with pytest.raises(ehss.ParameterError, match=r"controller\.feeed: unknown field"):
        ehss.paper_setup("BC", feeed="true")


def test_run_many_equals_run_controller():
    """The batch path of the sensitivity study gives the single-run result bit for bit, and
    a stopped run the same error and stop time."""
    s = ReproduceSettings(duration=0.2, dt=1e-5)
    stops = ReproduceSettings(controllers=("ESMO-OCNCS",), duration=1.0, dt=1e-3)
    jobs = [(s, "BC"), (s.replace(derivative="analytic"), "ESMO-OCNCS"), (stops, "ESMO-OCNCS")]
    seen, said = [], []
    batch = run_many(jobs, progress=lambda d, n: said.append((d, n)),
                     finished=lambda k, run: seen.append(k))
    assert sorted(seen) == [0, 1, 2] and said[-1] == (3, 3)  # each run as it completes
    assert all(run.wall_s > 0.0 for run in batch)  # its own kernel's time
    for (settings, name), run in zip(jobs, batch, strict=True):
        single = run_controller(settings, name)
        assert np.array_equal(single.result["z1"], run.result["z1"])
        assert single.ok == run.ok and single.stop_time == run.stop_time
        assert type(single.failure) is type(run.failure)
    assert batch[0].stop_time is None and batch[0].failure is None
    assert isinstance(batch[2].failure, ehss.ConstraintViolationError)
    assert 0 < batch[2].stop_time < 1.0
    assert f"stopped at t = {batch[2].stop_time:.9g} s" in batch[2].error


# ---------------------------------------------------------------------- a complete coarse run

COARSE = ReproduceSettings(duration=2.0, dt=1e-5, window=(1.0, 2.0))


@pytest.fixture(scope="module")
def coarse(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    lines: list[str] = []
    rep = reproduce(COARSE, out, sensitivity="quick", progress=lines.append,
                    command="ehss reproduce (test)")
    return rep, out, lines


def test_coarse_run_writes_every_file(coarse):
    rep, out, lines = coarse
    assert not rep.failed
    expected = ["results.json", "table2.csv", "table3.csv", "report.html", "report.md",
                "sensitivity.csv", "tracking-errors.png", "tracking-errors.svg",
                "fig7_esmo-estimates.png", "fig7_esmo-estimates.svg"]
    for name in CONTROLLERS:
        slug = name.lower().replace("-", "_")
        fig = f"fig{FIGURE_NUMBERS[name]}_{name.lower()}"  # e.g. fig5_esmo-rabc
        expected += [f"runs/{slug}.npz", f"{fig}.png", f"{fig}.svg"]
    for rel in expected:
        path = out / rel
        assert path.is_file() and path.stat().st_size > 0, rel
    assert set(rep.files) >= {out / rel for rel in expected}
    assert any("ESMO-OCNCS" in ln for ln in lines)  # progress reported
    # the saved runs load back and score to the same table
    res = ehss.load_result(out / "runs" / "esmo_ocncs.npz")
    m = score(res, rep.window, 1e-3)
    assert m["pe"] == rep.metrics["ESMO-OCNCS"]["pe"]


def test_results_json_layout(coarse):
    rep, out, _ = coarse
    data = json.loads((out / "results.json").read_text())
    assert data["version"] == ehss.__version__
    for name in CONTROLLERS:
        entry = data[name]
        assert set(entry["metrics"]) == set(METRIC_KEYS)
        assert set(entry["paper"]) == set(METRIC_KEYS)
        for k in METRIC_KEYS:
            assert entry["paper"][k] == PAPER_TABLES[name].get(k)
        assert entry["metrics"]["pe"] == pytest.approx(rep.metrics[name]["pe"])
        assert entry["ratio"]["pe"] == pytest.approx(
            entry["metrics"]["pe"] / entry["paper"]["pe"])
        assert entry["kb_held_whole_run"] is True
        assert entry["status"] == "ok"
    a = data["assumptions"]
    assert a["integration"]["dt_s"] == COARSE.dt
    assert set(a["derivative"]) == set(CONTROLLERS)
    assert set(a["signals_fed"]) == set(CONTROLLERS)
    assert "Delta_hat" in a["signals_fed"]["ESMO-OCNCS"]
    assert a["metric_window_s"] == [1.0, 2.0]
    assert a["sample_count"] == 1001
    assert a["valve"].startswith("off")
    assert "plant" in a["initial_state"]
    assert data["sensitivity"]["rows"]


def test_tables_csv_parse(coarse):
    rep, out, _ = coarse
    for fname, key in (("table2.csv", "pe"), ("table3.csv", "kurtosis")):
        with open(out / fname, newline="") as fh:
            rows = list(csv.DictReader(fh))
        assert [r["controller"] for r in rows] == list(CONTROLLERS)
        for r in rows:
            ours, paper, ratio = (float(r[key]), float(r[f"{key}_paper"]),
                                  float(r[f"{key}_ratio"]))
            assert ratio == pytest.approx(ours / paper)
            assert int(r["n"]) == 1001
    with open(out / "sensitivity.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert {r["controller"] for r in rows} == set(CONTROLLERS)
    assert {r["variant"] for r in rows} >= {"default", "analytic", "dt_1e-5", "sampled_1ms"}


def test_console_tables_hold_ours_paper_and_ratio(coarse):
    rep, _, _ = coarse
    text = format_tables(rep)
    assert "Table 2" in text and "Table 3" in text
    assert text.count("ours") == text.count("paper") == text.count("ratio") == 2 * 4
    assert "|z1| < k_b whole run" in text


def test_report_is_self_contained_and_generated_from_the_numbers(coarse):
    rep, out, _ = coarse
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") == len(rep.figures)
    assert not re.search(r'<img[^>]+src="(?!data:)', html)  # no external image
    for word in ("Table 2", "Table 3", "Sensitivity", "Conditions", "Why the default"):
        assert word in html
    md = (out / "report.md").read_text()
    for m in re.finditer(r"!\[[^\]]*\]\(([^)]+)\)", md):
        assert (out / m.group(1)).is_file()
    # the sentences quote the computed values
    for name in CONTROLLERS:
        d = rep.sensitivity.get("default", name)
        assert f"{name}: PE / paper = {d.ratio('pe'):.3g} by default" in md
    text = conclusions(rep.sensitivity)
    assert text["sample count"] and text["verdict per row"]


def test_sensitivity_rows_cover_the_variants(coarse):
    rep, _, _ = coarse
    st = rep.sensitivity
    quick = [v for v in VARIANTS if v.level == "quick"]
    for v in quick:
        for name in CONTROLLERS:
            if v.applies(name) and v.key != "report_window":
                assert st.get(v.key, name) is not None, (v.key, name)
    # a row that only rescores the default run reuses it: same PE on the same window
    assert (st.get("log_500hz", "BC").metrics["n"] - 1) * 2 == st.get(
        "default", "BC").metrics["n"] - 1
    # the printed BC diverges, the sampled OCNCS reaches k_b; both say when they stopped
    diverged = st.get("signs_paper", "BC")
    assert diverged.status == "diverged" and 0 < diverged.stop_time < st.base.duration
    sampled = st.get("sampled_1ms", "OCNCS")
    assert sampled.status != "ok" and sampled.stop_time is not None
    assert st.get("default", "BC").stop_time is None


def test_only_fixed_step_continuous_runs_without_filters_need_only_that_loop():
    from ehss.paper.unstated_choices.study import needs_only_the_continuous_loop as only

    s = ReproduceSettings(duration=0.01, dt=1e-5)
    assert only(s.scenario("ESMO-OCNCS"))
    assert not only(apply_changes(s, {"mode": "sampled", "Ts": 1e-3}).scenario("BC"))
    assert not only(apply_changes(s, {"derivative": "filter"}).scenario("OCNCS"))
    assert not only(s.replace(method="radau", derivative="analytic").scenario("BC"))


def test_a_cold_start_computes_what_a_warm_start_does(monkeypatch, tmp_path):
    """Cold cache: the sensitivity study's rows that need only the continuous-time loop run in
    a thread beside the figures, the others after the second process's ready line, the
    converged rows after it exits; the tables and results are a warm start's."""
    import subprocess
    import sys

    from ehss.core import cache as _cache
    from ehss.paper import warmup

    s = ReproduceSettings(controllers=("BC", "ESMO-OCNCS"), duration=0.4, dt=1e-5,
                          window=(0.2, 0.4))
    warm = tmp_path / "warm"
    reproduce(s, warm, sensitivity="quick", figures=False, report=False)
    started = []

    def second():  # says it is ready, then "compiles the integrator" a little longer
        started.append(subprocess.Popen(
            [sys.executable, "-c",
             f"import time; print({warmup.READY!r}, flush=True); time.sleep(1.0)"],
            stdout=subprocess.PIPE, text=True))
        return started[-1]

    monkeypatch.setattr(_cache, "is_cold", lambda: True)
    monkeypatch.setattr(warmup, "start", second)
    lines: list[str] = []
    cold = tmp_path / "cold"
    rep = reproduce(s, cold, sensitivity="quick", figures=True, report=False,
                    progress=lines.append)
    assert len(started) == 1 and started[0].poll() is not None  # waited for, exited
    assert (cold / "fig3_bc.png").exists() and rep.converged.keys() == {"BC", "ESMO-OCNCS"}
    for name in ("table2.csv", "table3.csv", "sensitivity.csv"):
        assert (cold / name).read_bytes() == (warm / name).read_bytes(), name
    strip = lambda d: {k: v for k, v in d.items()  # noqa: E731
                       if k not in ("wall_time_s", "timings_s", "assumptions")}
    a, b = (json.loads((d / "results.json").read_text()) for d in (cold, warm))
    for name in ("BC", "ESMO-OCNCS"):
        for part in ("metrics", "converged"):
            assert strip(a[name][part]) == strip(b[name][part]), (name, part)
    n = int(re.search(r"sensitivity: (\d+) runs", "\n".join(lines)).group(1))
    assert f"[sensitivity {n}/{n} runs]" in lines


# --------------------------------------------------------------------- failure handling

def test_a_failed_run_is_reported_and_the_others_are_written(tmp_path):
    """At dt = 1 ms the ESMO-OCNCS reaches k_b; the BC still runs and every file is written."""
    s = ReproduceSettings(controllers=("BC", "ESMO-OCNCS"), duration=1.0, dt=1e-3)
    rep = reproduce(s, tmp_path, sensitivity="none", figures=True)
    assert rep.failed == ["ESMO-OCNCS"]
    data = json.loads((tmp_path / "results.json").read_text())
    assert data["BC"]["status"] == "ok"
    assert data["ESMO-OCNCS"]["status"] == "constraint_violated"
    assert "k_b" in data["ESMO-OCNCS"]["message"]
    assert data["ESMO-OCNCS"]["kb_held_whole_run"] is False
    assert (tmp_path / "runs" / "bc.npz").is_file()
    assert (tmp_path / "runs" / "esmo_ocncs.npz").is_file()  # the partial result
    assert (tmp_path / "report.html").is_file()
    assert "did not finish" in format_tables(rep)


# ------------------------------------------------------------------------------ golden data

#: Table 2 at the default settings (dt = 1e-6 s, 5 s from rest, 'simulink' derivatives, window
#: 3-5 s, 2001 samples), computed once with this code. Tolerances: a 1e-15 m change of x1(0)
#: moves PE by at most 7e-5 (relative, ESMO-RABC, whose saturation widths are narrow); rtol =
#: 2e-3 leaves a 30x margin for platform floating point and still catches any change of the
#: model (the command filter instead of the numeric derivative moves PE by 0.6 %). Values near
#: 1 are pinned as their distance from 1.
GOLDEN_TABLE2 = {
    "BC": dict(pe=2.8268694755e-04, rmse=1.9984098814e-04, one_minus_nse=7.991277750e-04,
               rsr_minus_one=2.8219095372e-02),
    "OCNCS": dict(pe=3.9517103727e-05, rmse=2.7946784504e-05, one_minus_nse=1.562826551e-05,
                  rsr_minus_one=3.9497047633e-03),
    "ESMO-RABC": dict(pe=5.9900667427e-05, rmse=4.0311388056e-05,
                      one_minus_nse=3.251641022e-05, rsr_minus_one=1.5613993836e-03),
    "ESMO-OCNCS": dict(pe=1.2044659222e-06, rmse=8.508995692e-07,
                       one_minus_nse=1.44878418e-08, rsr_minus_one=8.8205264126e-06),
}


@pytest.mark.slow
def test_golden_table2_at_the_default_settings(tmp_path):
    rep = reproduce(ReproduceSettings(), tmp_path, sensitivity="none", figures=False,
                    report=False)
    assert not rep.failed
    for name, g in GOLDEN_TABLE2.items():
        m = rep.metrics[name]
        assert m["n"] == 2001
        assert m["pe"] == pytest.approx(g["pe"], rel=2e-3), name
        assert m["rmse"] == pytest.approx(g["rmse"], rel=2e-3), name
        assert 1 - m["nse"] == pytest.approx(g["one_minus_nse"], rel=1e-2), name
        assert m["rsr"] - 1 == pytest.approx(g["rsr_minus_one"], rel=1e-2), name
        assert rep.runs[name].kb_held


# ------------------------------------------------------------ converged rows (issue 12, item 4)
def test_converged_rows_beside_the_rk4_rows(coarse):
    """Every row carries the converged continuous-time value (Radau IIA, exact derivatives
    for the 'simulink' rows) and the difference RK4 - converged, in results.json, the CSV
    tables, the console tables and the report."""
    from ehss.paper.settings import CONVERGED_RTOL

    rep, out, _ = coarse
    data = json.loads((out / "results.json").read_text())
    assert "Radau" in data["assumptions"]["converged_rows"]
    for name in CONTROLLERS:
        conv = data[name]["converged"]
        assert conv["method"] == "radau" and conv["rtol"] == CONVERGED_RTOL
        assert conv["derivative"] == "analytic" and conv["status"] == "ok"
        assert conv["solver"]["accepted_steps"] > 0
        for k in ("pe", "rmse", "kurtosis"):
            assert conv["difference"][k] == pytest.approx(
                data[name]["metrics"][k] - conv["metrics"][k], rel=1e-12, abs=1e-300)
        # the converged run is the scenario under the stiff integrator, nothing else changed
        sc = ehss.Scenario.from_dict(data[name]["scenario"])
        assert rep.converged[name].run.scenario.replace(
            sim=sc.sim, controller=sc.controller) == sc
    with open(out / "table2.csv", newline="") as fh:
        rows = {r["controller"]: r for r in csv.DictReader(fh)}
    for name in CONTROLLERS:
        assert float(rows[name]["pe_converged"]) == pytest.approx(
            data[name]["converged"]["metrics"]["pe"], rel=1e-9)
        assert float(rows[name]["pe_minus_converged"]) == pytest.approx(
            data[name]["converged"]["difference"]["pe"], rel=1e-9)
    text = format_tables(rep)
    assert text.count("converged  ") >= 8 and text.count("difference") >= 8
    assert "Discretisation error" in (out / "report.md").read_text()


def test_converged_difference_is_the_discretisation_error():
    """Rows in a pure-ODE derivative mode keep it: the difference is then RK4's own error.
    OCNCS on the true states is smooth (RK4 at dt = 1e-5 s agrees to far below the PE); the
    ESMO's boundary layer makes ESMO-OCNCS first order in dt (issue 12): halving dt halves the
    difference."""
    from ehss.paper.reproduce import converged_runs
    from ehss.paper.settings import ReproduceSettings

    def diff(name, dt, duration):
        st = ReproduceSettings(controllers=(name,), duration=duration, dt=dt,
                               window=(duration / 2, duration), derivative="analytic")
        rk4 = score(run_controller(st, name).result, st.metric_window(), 0.001)
        conv = converged_runs(st, st.metric_window(), lambda _m: None)[name]
        assert conv.run.scenario.controller.derivative == "analytic"
        return abs(rk4["pe"] - conv.metrics["pe"]) / conv.metrics["pe"]

    assert diff("OCNCS", 1e-5, 0.6) < 1e-6
    coarse, fine = diff("ESMO-OCNCS", 2e-6, 0.1), diff("ESMO-OCNCS", 1e-6, 0.1)
    assert 1.6 < coarse / fine < 2.5, (coarse, fine)


def test_converged_rows_are_skipped_where_they_do_not_apply(tmp_path):
    from ehss.paper.settings import ReproduceSettings, converged_settings, converged_text

    st = ReproduceSettings(controllers=("OCNCS",), duration=0.02, dt=1e-5, window=(0.0, 0.02))
    assert converged_settings(st.replace(mode="sampled", Ts=1e-4)) is None
    assert converged_settings(st.replace(method="radau", derivative="analytic")) is None
    off = st.replace(converged=False)
    assert converged_text(off).startswith("off")
    rep = reproduce(off, tmp_path, sensitivity="none", figures=False, report=False)
    assert rep.converged == {} and "converged" not in rep.row("OCNCS")
    with open(tmp_path / "table2.csv", newline="") as fh:
        row = next(csv.DictReader(fh))
    assert row["pe_converged"] == "" and row["pe_minus_converged"] == ""
