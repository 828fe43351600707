import json
import tomllib
from pathlib import Path

import numpy as np
import pytest

import ehss
from ehss.paper.bench_setup import BENCH_UNCERTAINTIES, experiment_setup
from ehss.paper.bench_study import median_ci, run_experiment_study, run_metrics, summarise
from ehss.paper.published import CONTROLLERS, PAPER_TABLES, PAPER_TABLES_EXPERIMENT

ROOT = Path(__file__).resolve().parents[1]


def test_paper_tables_keys():
    assert set(PAPER_TABLES_EXPERIMENT) == set(CONTROLLERS)
    for name in CONTROLLERS:
        assert set(PAPER_TABLES_EXPERIMENT[name]) == set(PAPER_TABLES[name])
    assert PAPER_TABLES_EXPERIMENT["ESMO-OCNCS"]["pe"] == 9.6837e-5
    assert PAPER_TABLES_EXPERIMENT["BC"]["ci_low"] == -3.3831e-4


def test_setup_unknown_name():
    with pytest.raises(ehss.ParameterError):
        experiment_setup("PID")
    with pytest.raises(ehss.ParameterError, match=r"scenario\.plnt: unknown field; valid "
                                                  r"fields: .*\bplant\b"):
        experiment_setup("BC", plnt=None)


def test_study_writes_everything(tmp_path):
    # (the converged rows, 64 more runs: tests/test_radau_sampled.py)
    data = run_experiment_study(tmp_path, duration=1.0, window=(0.5, None), converged=False)
    for f in ("results.json", "table4.csv", "table5.csv", "report.md", "report.html",
              "fig13_esmo.png", "fig13_esmo.svg"):
        assert (tmp_path / f).is_file(), f
    for stem in ("fig9_bc", "fig10_ocncs", "fig11_esmo-rabc", "fig12_esmo-ocncs"):
        assert (tmp_path / f"{stem}.png").is_file() and (tmp_path / f"{stem}.svg").is_file()
    js = json.loads((tmp_path / "results.json").read_text())
    assert js["version"] == ehss.__version__
    for name in CONTROLLERS:
        assert set(js[name]) >= {"metrics", "paper"}
        for k in ("pe", "rmse", "r2", "nse", "rsr", "mean", "median", "skewness", "kurtosis",
                  "cv", "ci_low", "ci_high"):
            assert isinstance(js[name]["metrics"][k], float)
            assert k in js[name]["paper"]
    a = js["assumptions"]
    for k in ("integration_step_s", "Ts_s", "derivative", "feed", "initial_state", "window_s",
              "samples", "valve", "uncertainties"):
        assert k in a, k
    assert a["samples"] == 501 and a["valve"] is True
    assert "sensitivity" not in js  # sensitivity=False (the CLI's --sensitivity none)
    # the ESMO rows' observer at T_s against 1000 sub-steps, stated beside the rows
    oe = js["observer_error"]
    assert set(oe) == {"ESMO-OCNCS", "ESMO-RABC"}
    for r in oe.values():
        assert r["substeps"] == 1000 and r["seeds"] == [0]
        p1, pn = r["pe"][0]
        assert p1 > 0 and pn > 0 and p1 != pn  # the sub-stepped observer is another run
        assert r["pe_rel"][0] == pytest.approx((p1 - pn) / pn)
        assert r["delta_hat2_diff_rms"][0] > 0
    assert "Observer discretisation error at T_s" in (tmp_path / "report.md").read_text()
    assert set(a["uncertainties"]) == set(BENCH_UNCERTAINTIES)
    html = (tmp_path / "report.html").read_text()
    assert "SIMULATED" in html and "<svg" in html and "<img" not in html
    assert "SIMULATED" in (tmp_path / "report.md").read_text()
    head = (tmp_path / "table4.csv").read_text().splitlines()[0]
    assert head.startswith("controller,pe,pe_paper,pe_ratio")
    assert data["BC"]["metrics"]["pe"] == js["BC"]["metrics"]["pe"]
    # 16 noise seeds per controller: per-seed values, their summary, saturation and chatter
    for name in CONTROLLERS:
        r = js[name]
        assert r["seeds"] == list(range(16))
        for k in ("pe", "rmse", "r2", "mean", "ci_high", "saturation_share", "reversals_per_s"):
            assert len(r["per_seed"][k]) == 16
            assert r["summary"][k]["n"] == 16
            assert r["summary"][k]["median"] == pytest.approx(np.median(r["per_seed"][k]))
        assert r["metrics"]["pe"] == r["summary"]["pe"]["median"]
        sm = r["summary"]["pe"]
        assert sm["paper"] == PAPER_TABLES_EXPERIMENT[name]["pe"]
        assert sm["paper_share_below"] == np.mean(np.array(r["per_seed"]["pe"]) < sm["paper"])
        assert sm["min"] <= sm["ci_median_low"] <= sm["median"] <= sm["ci_median_high"]
        assert r["saturation_share"]["per_seed"] == r["per_seed"]["saturation_share"]
        assert set(r["numerical_scatter"]["metrics"]["pe"]) >= {"values", "relative_spread"}
        assert len(r["numerical_scatter"]["metrics"]["pe"]["values"]) == 4
    md = (tmp_path / "report.md").read_text()
    for title in ("Table 4: performance indicators", "Spread over the seeds",
                  "Command saturation and chatter", "Numerical scatter"):
        assert title in md and title in html
    assert "RMSE [m]" in md and "CI high [m]" in md  # Tables 2-3 layout: the column labels
    # the report shows the per-seed values, not only their summary (issue 15, "Must hold")
    from ehss.reports.tables import fmt

    assert "Per-seed values" in md and "Per-seed values" in html
    per_seed = md.split("## Per-seed values")[1].split("\n## ")[0]
    for name in CONTROLLERS:
        ps = js[name]["per_seed"]
        for i in (0, 15):
            row = (f"| {name} | {i} | {ps['status'][i]} | {fmt(ps['pe'][i], 'pe')} | "
                   f"{fmt(ps['rmse'][i], 'rmse')} |")
            assert row in per_seed, row
            assert per_seed.split(row)[1].split("\n")[0].endswith(
                f"| {fmt(ps['saturation_share'][i])} | {fmt(ps['reversals_per_s'][i])} |")


def test_median_ci_is_the_order_statistic_interval():
    lo, hi, cov = median_ci(np.arange(1.0, 17.0))  # n = 16: x_(4), x_(13)
    assert (lo, hi) == (4.0, 13.0) and cov == pytest.approx(0.97873, abs=1e-5)
    lo, hi, cov = median_ci(np.arange(5.0))  # too few samples for 95 %
    assert lo is None and cov == 0.0
    s = summarise([3.0, 1.0, 2.0, 4.0], paper=2.5)
    assert s["median"] == 2.5 and s["paper_share_below"] == 0.5 and s["paper_in_range"]
    assert not summarise([1.0, 2.0], paper=5.0)["paper_in_range"]


def test_saturation_share_and_chatter_of_a_run():
    """The bang-bang OCNCS sits on the valve limits; the BC does not."""
    sat, rev = {}, {}
    for name in ("BC", "OCNCS"):
        m = run_metrics(ehss.simulate(experiment_setup(name, duration=1.0)), (0.5, None))
        sat[name], rev[name] = m["saturation_share"], m["reversals_per_s"]
        r = ehss.simulate(experiment_setup(name, duration=1.0))
        w = r["t"] >= 0.5
        assert sat[name] == np.mean(np.abs(r["u"][w]) >= 0.999 * 10.0)
    assert sat["BC"] == 0.0 and sat["OCNCS"] > 0.5
    assert rev["OCNCS"] > rev["BC"] > 0.0


def test_example_loads_and_runs():
    with open(ROOT / "examples" / "bench.toml", "rb") as f:
        sc = ehss.Scenario.from_dict(tomllib.load(f))
    assert sc.to_dict() == experiment_setup("ESMO-OCNCS", duration=2.0).to_dict()
    r = ehss.simulate(sc.replace(sim=sc.sim.__class__(**{**sc.to_dict()["sim"],
                                                         "duration": 0.3})))
    assert r.status == "ok" and np.all(np.isfinite(r["x1"]))


def test_noise_reproducible_by_seed():
    def run(seed):
        return ehss.simulate(experiment_setup("BC", duration=0.3, seed=seed))

    a, b, c = run(1), run(1), run(2)
    for k in ("x1", "x3", "u"):
        np.testing.assert_array_equal(a[k], b[k])
    assert not np.array_equal(a["u"], c["u"])


def test_cli_reproduce_experiment_writes_the_study(tmp_path, capsys):
    from ehss.cli.main import main

    out = tmp_path / "exp"
    rc = main(["reproduce", "--experiment", "--out", str(out), "--duration", "1.0",
               "--no-figures", "--no-converged"])  # no -q: it would silence the tables read
    # here; the converged rows: tests/test_radau_sampled.py
    assert rc == 0
    text = capsys.readouterr().out
    assert "Table 4 (simulated bench)" in text and "Table 5 (simulated bench)" in text
    data = json.loads((out / "results.json").read_text())
    for name in ("BC", "OCNCS", "ESMO-RABC", "ESMO-OCNCS"):
        assert set(data[name]) >= {"metrics", "paper"}
        assert data[name]["metrics"]["status"] == "ok"
        # scored on the sensor reading, the true position beside it
        assert data[name]["metrics"]["pe_true_x1"] > 0
    assert "sensor" in data["assumptions"]["metrics_on"]
    assert (out / "table4.csv").exists() and (out / "table5.csv").exists()
    # the sensitivity section runs by default (every variant, half the seeds) and is reported
    from ehss.paper.bench_study import SENSITIVITY_VARIANTS

    assert list(data["sensitivity"]["variants"]) == list(SENSITIVITY_VARIANTS)
    assert data["sensitivity"]["seeds"] == list(range(8))
    assert "## Sensitivity to the unstated choices" in (out / "report.md").read_text()


def test_sensitivity_variants_change_what_they_name():
    """Each variant of the sensitivity section changes only its own choice: the feed of the
    ESMO-based laws (Remark 6) leaves the BC and the OCNCS bit for bit alone, the fluid moves
    every row; the ranking verdict is the paper's order on the medians."""
    from ehss.paper.bench_report import _sensitivity_text
    from ehss.paper.bench_study import (
        SENSITIVITY_VARIANTS,
        _pairs_holding,
        _ranking_holds,
        sensitivity_study,
    )
    from ehss.paper.published import PAPER_RANKING

    assert _ranking_holds({"ESMO-OCNCS": 1.0, "ESMO-RABC": 2.0, "OCNCS": 3.0, "BC": 4.0})
    assert not _ranking_holds({"ESMO-OCNCS": 2.0, "ESMO-RABC": 1.0, "OCNCS": 3.0, "BC": 4.0})
    assert _ranking_holds({"ESMO-OCNCS": 1.0, "ESMO-RABC": 2.0, "OCNCS": None, "BC": 4.0}) is None
    names = ["default", "esmo_feed=observer", "fluid=constant"]
    s = sensitivity_study(seeds=range(2), duration=0.8, window=(0.5, None), variants=names)
    v = s["variants"]
    assert list(v) == names and s["seeds"] == [0, 1]
    pe = {n: {c: v[n]["controllers"][c]["pe_median"] for c in CONTROLLERS} for n in names}
    for c in ("BC", "OCNCS"):
        assert pe["esmo_feed=observer"][c] == pe["default"][c]
    for c in ("ESMO-RABC", "ESMO-OCNCS"):
        assert pe["esmo_feed=observer"][c] != pe["default"][c]
    for c in CONTROLLERS:
        assert pe["fluid=constant"][c] != pe["default"][c]
    for n in names:
        assert v[n]["what"] == SENSITIVITY_VARIANTS[n][0]
        assert v[n]["ranking"] == sorted(CONTROLLERS, key=pe[n].get)
        assert v[n]["ranking_holds_on_medians"] == (v[n]["ranking"] == list(PAPER_RANKING))
        assert 0.0 <= v[n]["ranking_share_of_seeds"] <= 1.0
        pairs = v[n]["paper_pairs_on_medians"]
        assert len(pairs) == 6 and pairs["OCNCS < BC"] == (pe[n]["OCNCS"] < pe[n]["BC"])
        assert all(pairs.values()) == v[n]["ranking_holds_on_medians"]
    assert _pairs_holding({"ESMO-OCNCS": 1.0, "ESMO-RABC": 2.0, "OCNCS": 5.0, "BC": 4.0}) == {
        "ESMO-OCNCS < ESMO-RABC": True, "ESMO-OCNCS < OCNCS": True, "ESMO-OCNCS < BC": True,
        "ESMO-RABC < OCNCS": True, "ESMO-RABC < BC": True, "OCNCS < BC": False}
    text = _sensitivity_text(s)
    held = [n for n in names if v[n]["ranking_holds_on_medians"]]
    assert ("No variant restores" in text) == (not held)
    never = [q for q in pairs if not any(v[n]["paper_pairs_on_medians"][q] for n in names)]
    assert f"these in none: {', '.join(never) or 'none'}." in text
