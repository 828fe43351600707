"""Studies (ehss.study, ``ehss study``): config errors before anything runs, the design and
its distributions, the table against simulate_batch, resume after SIGKILL, Ctrl-C, shards."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("SALib")
pytest.importorskip("tqdm")
pd = pytest.importorskip("pandas")

from _study_files import beta_e, comparison, study_head  # noqa: E402
from ehss.cli.main import main  # noqa: E402
from ehss.cli.study import load_study_config  # noqa: E402
from ehss.errors import ConfigError  # noqa: E402
from ehss.simulation import simulate_batch  # noqa: E402
from ehss.study import Parameter, load_study, merge_studies, run_study  # noqa: E402

SRC = Path(__file__).resolve().parents[1] / "src"

P_S = """[[study.parameters]]
path = "plant.params.p_s"
name = "p_s"
dist = "truncnormal"
mean = "8 MPa"
sd = "0.5 MPa"
low = "6 MPa"
high = "10 MPa"
"""
SCENARIO = comparison()

#: the [study] file of these tests: kind, n, chunk_draws and extra lines to fill in
STUDY = (study_head(kind="{kind}", n="{n}", chunk_draws="{chunk}") + beta_e(0.7, 1.3)
         + P_S + "{extra}\n")


def _files(tmp_path, *, kind="montecarlo", n=6, chunk=2, extra="", scenario=SCENARIO):
    (tmp_path / "scenario.toml").write_text(scenario)
    f = tmp_path / "study.toml"
    f.write_text(STUDY.format(kind=kind, n=n, chunk=chunk, extra=extra))
    return f


# ----------------------------------------------------------------------------- bad configs
@pytest.mark.parametrize("extra, n, fragment", [
    ('[[study.parameters]]\npath = "plant.params.beta_ee"\nlow = 1\nhigh = 2', 6,
     "unknown path 'plant.params.beta_ee'"),
    ('[[study.parameters]]\npath = "plant.params.V_t"\ndist = "uniform"\nlow = -1e-4\n'
     'high = 1e-3', 6, "outside the valid range of plant.params.V_t"),
    ('[[study.parameters]]\npath = "plant.params.m"\ndist = "normal"\nmean = 500\nsd = 200', 6,
     "reaches -700.0"),
    ("", 0, "study.n: the number of draws must be an integer >= 1"),
    ('[[study.parameters]]\npath = "plant.friction.coulomb"\nlow = 1\nhigh = 2', 6,
     "plant.friction is not set"),
    ('[[study.parameters]]\npath = "plant.params.m"\ndist = "gamma"\nlow = 1\nhigh = 2', 6,
     "dist: unknown 'gamma'"),
    ('[[study.parameters]]\npath = "plant.params.m"\nlow = "3 mm"\nhigh = 2', 6,
     "low: '3 mm' is a length, but low is a mass [kg]"),
])
def test_bad_study_configs_are_one_line_errors_before_anything_runs(tmp_path, capsys, extra,
                                                                    n, fragment):
    f = _files(tmp_path, n=n, extra=extra)
    out = tmp_path / "out"
    assert main(["study", str(f), "--out", str(out), "-q"]) == 2
    err = capsys.readouterr().err.strip()
    assert fragment in err and "\n" not in err
    assert not out.exists()


def test_unknown_controller_is_refused(tmp_path, capsys):
    f = _files(tmp_path)
    f.write_text(f.read_text().replace('chunk_draws', 'controllers = ["OCNCS", "PID9"]\n'
                                       'chunk_draws'))
    assert main(["study", str(f), "--out", str(tmp_path / "out"), "-q"]) == 2
    err = capsys.readouterr().err
    assert "unknown controller 'PID9'" in err and "has OCNCS, BC" in err


# ----------------------------------------------------------------------------- the design
def test_design_is_seeded_paired_and_follows_the_distributions(tmp_path):
    spec = load_study_config(_files(tmp_path, n=400))
    cols, seeds = spec.design()
    cols2, seeds2 = spec.design()
    assert cols == cols2 and np.array_equal(seeds, seeds2)
    b = np.asarray(cols["beta_e"])
    assert b.min() >= 0.7 and b.max() <= 1.3 and abs(b.mean() - 1.0) < 0.03
    p = np.asarray(cols["p_s"])  # quantities with units converted to SI
    assert p.min() >= 6e6 and p.max() <= 10e6 and abs(np.median(p) - 8e6) < 1e5
    # relative: factors on the nominal; choice: the values with their weights
    rel = Parameter("plant.params.m", "uniform", low=0.9, high=1.1, relative=True)
    v = rel.value(np.array([0.0, 0.5, 1.0]), 500.0)
    np.testing.assert_allclose(v, [450.0, 500.0, 550.0])
    ch = Parameter("plant.params.m", "choice", values=(1.0, 2.0), weights=(3.0, 1.0))
    got = ch.value(np.random.default_rng(0).random(4000), 500.0)
    assert abs(np.mean(np.asarray(got) == 1.0) - 0.75) < 0.03
    lu = Parameter("plant.params.m", "loguniform", low=1.0, high=100.0)
    np.testing.assert_allclose(lu.value(np.array([0.5]), 0.0), [10.0])


def test_lhs_sobol_and_sweep_designs(tmp_path):
    lhs = load_study_config(_files(tmp_path, kind="lhs", n=8))
    U = lhs.unit_design()
    for j in range(U.shape[1]):  # a Latin hypercube: one point per stratum in every column
        assert sorted(np.floor(U[:, j] * 8).astype(int)) == list(range(8))
    sob = load_study_config(_files(tmp_path, kind="sobol", n=8))
    assert sob.draws() == 8 * (2 + 2) == len(sob.design()[1])
    with pytest.raises(ConfigError, match="power of two"):
        load_study_config(_files(tmp_path, kind="sobol", n=6))
    sweep_extra = ""
    f = _files(tmp_path, kind="sweep", n=1, extra=sweep_extra)
    text = f.read_text().replace('dist = "uniform"\nlow = 0.7\nhigh = 1.3',
                                 "values = [0.8, 1.0, 1.2]")
    text = text.replace('dist = "truncnormal"\nmean = "8 MPa"\nsd = "0.5 MPa"\n'
                        'low = "6 MPa"\nhigh = "10 MPa"', 'low = "6 MPa"\nhigh = "8 MPa"\n'
                        'levels = 2')
    f.write_text(text)
    sw = load_study_config(f)
    cols, _ = sw.design()
    assert cols["beta_e"] == [0.8, 0.8, 1.0, 1.0, 1.2, 1.2]
    assert cols["p_s"] == [6e6, 8e6] * 3


# ----------------------------------------------------------------------------- execution
def _direct(spec):
    """The same runs through one plain simulate_batch call."""
    cols, seeds = spec.design()
    scs = [spec.scenario(lab, {k: v[d] for k, v in cols.items()}, int(seeds[d]))
           for d in range(len(seeds)) for lab in spec.labels]
    return pd.DataFrame(simulate_batch(scs, metrics_only=True, window=spec.window))


def test_table_equals_simulate_batch_and_worst_cases_run(tmp_path):
    spec = load_study_config(_files(tmp_path, n=5, chunk=2))
    out = run_study(spec, tmp_path / "out", report=False)
    df = load_study(out)
    ref = _direct(spec)
    assert list(df["run"]) == list(range(10))
    assert list(df["controller"]) == ["OCNCS", "BC"] * 5
    assert (df.groupby("draw")["beta_e"].nunique() == 1).all()  # paired: same draw, same values
    for c in ("status", "pe", "rmse", "max_abs_z1", "kb_violation_steps", "kurtosis"):
        assert df[c].tolist() == ref[c].tolist() or np.array_equal(df[c], ref[c],
                                                                  equal_nan=True)
    assert (df["kb_held"] == ((ref["status"] == "ok") & (ref["kb_violation_steps"] == 0))).all()
    from ehss.outputs import verify_output

    files = verify_output(out)["files"]
    assert "results.parquet" in files and not (out / "chunks").exists()
    worst = sorted(p for p in files if p.startswith("worst/"))
    assert len(worst) == 2  # one per controller
    from ehss.cli.config import load_scenario

    sc = load_scenario(out / worst[0]).scenario  # ready to run: the draw's scenario exactly
    row = df[(df["controller"] == sc.name.split(" ")[0])].sort_values("pe").iloc[-1]
    assert sc.plant.mismatch.beta_e == row["beta_e"] and sc.seed == row["seed"]


def test_shards_merge_to_the_whole_table(tmp_path):
    spec = load_study_config(_files(tmp_path, n=5, chunk=2))
    whole = load_study(run_study(spec, tmp_path / "whole", report=False))
    parts = [run_study(spec, tmp_path / f"s{k}", shard=(k, 2), report=False) for k in (1, 2)]
    assert len(load_study(parts[0])) == 6 and len(load_study(parts[1])) == 4
    with pytest.raises(ConfigError, match="shards 1..N"):
        merge_studies(parts[:1], tmp_path / "bad")
    merged = load_study(merge_studies(parts, tmp_path / "merged", report=False))
    pd.testing.assert_frame_equal(merged, whole)
    assert main(["study", "merge", *map(str, parts), "--out", str(tmp_path / "m2"), "-q",
                 "--no-report"]) == 0
    pd.testing.assert_frame_equal(load_study(tmp_path / "m2"), whole)


def _spawn(cfg: Path, out: Path, *extra: str) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(SRC)}
    return subprocess.Popen([sys.executable, "-m", "ehss", "study", str(cfg), "--out",
                             str(out), "-q", "--no-report", *extra], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def _wait_chunks(out: Path, k: int, proc, limit=120.0) -> int:
    t0 = time.monotonic()
    while time.monotonic() - t0 < limit:
        try:
            doc = json.loads((out / ".ehss-incomplete.json").read_text())
            n = len(doc.get("study", {}).get("chunks", {}))
            if n >= k:
                return n
        except (OSError, ValueError):
            pass
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.02)
    raise AssertionError("the study did not progress")


def test_sigkill_mid_run_then_resume_equals_an_uninterrupted_run(tmp_path):
    cfg = _files(tmp_path, n=24, chunk=1,
                 scenario=comparison(0.2))
    spec = load_study_config(cfg)
    out = tmp_path / "killed"
    proc = _spawn(cfg, out)
    _wait_chunks(out, 2, proc)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    partial = load_study(out, partial=True)
    assert 2 <= len(partial) // 2 < 24  # killed part way
    with pytest.raises(Exception, match="not finished"):
        load_study(out)
    assert main(["study", str(cfg), "--out", str(out), "--resume", "-q", "--no-report"]) == 0
    resumed = load_study(out)
    whole = load_study(run_study(spec, tmp_path / "whole", report=False))
    pd.testing.assert_frame_equal(resumed, whole)  # nothing lost, nothing duplicated
    assert main(["study", str(cfg), "--out", str(out), "--resume", "-q"]) == 0  # done already


def test_ctrl_c_stops_after_the_chunk_in_flight(tmp_path):
    cfg = _files(tmp_path, n=24, chunk=1,
                 scenario=comparison(0.2))
    out = tmp_path / "int"
    proc = _spawn(cfg, out)
    n = _wait_chunks(out, 1, proc)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert b"--resume" in err
    done = load_study(out, partial=True)
    assert n * 2 <= len(done) < 48 and len(done) % 2 == 0  # whole chunks only
    files = sorted(p.name for p in (out / "chunks").iterdir())
    assert len(files) == len(done) // 2  # no partial chunk file


# ----------------------------------------------------------------------------- the report
def test_proportion_intervals_match_their_closed_forms():
    from scipy.stats import beta

    from ehss.study.report import proportion_interval

    k, n, z = 8, 10, 1.959963984540054
    p = k / n
    c = (p + z * z / (2 * n)) / (1 + z * z / n)
    h = z / (1 + z * z / n) * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    np.testing.assert_allclose(proportion_interval(k, n), (c - h, c + h), rtol=1e-9)
    np.testing.assert_allclose(proportion_interval(k, n), (0.4902, 0.9433), atol=1e-4)
    np.testing.assert_allclose(proportion_interval(k, n, method="exact"),
                               (beta.ppf(0.025, k, n - k + 1), beta.ppf(0.975, k + 1, n - k)),
                               rtol=1e-9)
    assert proportion_interval(10, 10, method="exact")[1] == 1.0


def test_sobol_indices_of_a_known_function(tmp_path):
    """PE = beta_e^2 (p_s plays no part): S1 = ST = 1 for beta_e, 0 for p_s."""
    from ehss.study.report import sobol_indices

    spec = load_study_config(_files(tmp_path, kind="sobol", n=256))
    cols, _ = spec.design()
    df = pd.DataFrame({"controller": "OCNCS", "draw": np.arange(spec.draws()),
                       "pe": np.asarray(cols["beta_e"]) ** 2})
    s = sobol_indices(spec, df, "OCNCS")
    assert abs(s["beta_e"]["S1"] - 1) < 0.1 and abs(s["beta_e"]["ST"] - 1) < 0.1
    assert abs(s["p_s"]["S1"]) < 0.05 and abs(s["p_s"]["ST"]) < 0.05


def test_sobol_study_report(tmp_path):
    f = _files(tmp_path, kind="sobol", n=4, chunk=8)
    out = tmp_path / "out"
    assert main(["study", str(f), "--out", str(out), "-q", "--signals"]) == 0
    from ehss.outputs import verify_output

    files = verify_output(out)["files"]
    for name in ("report.html", "report.md", "pe_distribution.png", "pe_distribution.svg",
                 "paired.svg", "sobol.png", "robustness_map.svg"):
        assert f"report/{name}" in files, name
    assert sum(p.endswith(".parquet") and p.startswith("worst/") for p in files) == 2
    md = (out / "report" / "report.md").read_text()
    assert "95 % Wilson" in md and "| OCNCS | beta_e |" in md and "P(PE_A < PE_B)" in md
    df = load_study(out)
    assert len(df) == 4 * 4 * 2


def test_morris_design_and_indices_of_a_known_function(tmp_path):
    """PE = 3 beta_e, beta_e uniform on [0.7, 1.3]: the level coordinate X maps to the quantile
    u = (3 X + 1/2) / 4 (4 levels), so every elementary effect is 3 * 0.6 * 3/4 = 1.35 for
    beta_e (mu = mu* = 1.35, sigma = 0) and exactly 0 for p_s."""
    from ehss.study.report import morris_indices

    spec = load_study_config(_files(tmp_path, kind="morris", n=10))
    assert spec.draws() == 10 * 3
    cols, _ = spec.design()
    u = spec.unit_design()
    assert set(np.round(u.ravel() * 8).astype(int)) <= {1, 3, 5, 7}  # bin centres, finite
    ps = np.asarray(cols["p_s"])
    assert np.all((ps > 6e6) & (ps < 10e6))
    df = pd.DataFrame({"controller": "OCNCS", "draw": np.arange(spec.draws()),
                       "pe": 3.0 * np.asarray(cols["beta_e"])})
    m = morris_indices(spec, df, "OCNCS")
    np.testing.assert_allclose([m["beta_e"]["mu_star"], m["beta_e"]["mu"]], 1.35, rtol=1e-12)
    assert m["beta_e"]["sigma"] < 1e-12
    assert m["p_s"]["mu_star"] == 0.0 and m["p_s"]["sigma"] == 0.0
    assert morris_indices(load_study_config(_files(tmp_path, kind="lhs", n=4)), df,
                          "OCNCS") is None


def test_morris_study_report_and_levels_check(tmp_path, capsys):
    f = _files(tmp_path, kind="morris", n=2, chunk=6)
    out = tmp_path / "out"
    assert main(["study", str(f), "--out", str(out), "-q"]) == 0
    md = (out / "report" / "report.md").read_text()
    assert "Morris screening (2 trajectories, 4 levels)" in md and "| OCNCS | beta_e |" in md
    assert (out / "report" / "morris.svg").exists()
    assert len(load_study(out)) == 2 * 3 * 2
    bad = _files(tmp_path, kind="morris", n=2, extra="").read_text().replace(
        "worst = 1", "worst = 1\nmorris_levels = 3")
    (tmp_path / "study.toml").write_text(bad)
    assert main(["study", str(tmp_path / "study.toml"), "--out", str(tmp_path / "o2")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "study.morris_levels: an even integer >= 2, got 3" in err[0]


# ----------------------------------------------------------------------------- tuning
TUNE = """
[study]
kind = "tune"
scenario = "scenario.toml"
controllers = ["OCNCS"]
n = 2
seed = 3
[[study.parameters]]
path = "plant.mismatch.beta_e"
dist = "uniform"
low = 0.8
high = 1.2
[study.tune]
trials = 3
sampler = "{sampler}"
objective = {{ pe = 1.0, rmse = 1.0 }}
[[study.tune.gains]]
path = "controller.k1"
low = 20.0
high = 2000.0
log = true
"""


ON_TRAJECTORY = """
[initial]
x2 = 0.06283185307179587
x3 = 250655.81
"""


@pytest.mark.parametrize("sampler", ["tpe", "cmaes"])
def test_tuning_is_seeded_and_writes_a_runnable_preset(tmp_path, sampler):
    import tomllib

    from ehss.cli.config import load_scenario
    from ehss.simulation import Scenario

    # started on the trajectory (x2 = dy_d(0), x3 = B_p x2 / A_p): from rest the paper's
    # flow-input start asks for more than the valve can give, and no trial is feasible
    (tmp_path / "scenario.toml").write_text(SCENARIO + ON_TRAJECTORY)
    f = tmp_path / "tune.toml"
    f.write_text(TUNE.format(sampler=sampler))
    runs = []
    for k in (1, 2):
        assert main(["study", str(f), "--out", str(tmp_path / f"t{k}"), "-q"]) == 0
        runs.append(json.loads((tmp_path / f"t{k}" / "tune.json").read_text()))
    assert runs[0]["trials"] == runs[1]["trials"]  # reproducible
    best = runs[0]["best"]
    feas = [t for t in runs[0]["trials"] if t["feasible"]]
    assert best["objective"] == min(t["objective"] for t in feas)
    assert all(t["runs"] == 2 for t in runs[0]["trials"])
    preset = tmp_path / "t1" / "best.toml"
    sc = load_scenario(preset).scenario  # ehss simulate reads it ...
    assert sc.controller.k1 == best["gains"]["controller.k1"]
    with open(preset, "rb") as fh:  # ... and so does the Python API
        assert Scenario.from_dict(tomllib.load(fh)).controller.k1 == sc.controller.k1
    assert (tmp_path / "t1" / "history.svg").is_file()


def test_tuning_config_errors(tmp_path, capsys):
    (tmp_path / "scenario.toml").write_text(SCENARIO)
    f = tmp_path / "tune.toml"
    f.write_text(TUNE.format(sampler="tpe").replace("low = 20.0\nhigh = 2000.0\nlog = true",
                                                    "low = -5.0\nhigh = 2000.0"))
    assert main(["study", str(f), "--out", str(tmp_path / "t"), "-q"]) == 2
    assert "outside its valid range" in capsys.readouterr().err
    assert not (tmp_path / "t").exists()


# ----------------------------------------------------------------------------- dask
def test_dask_local_cluster_gives_the_identical_table(tmp_path):
    distributed = pytest.importorskip("distributed")
    spec = load_study_config(_files(tmp_path, n=5, chunk=2))
    local = load_study(run_study(spec, tmp_path / "local", report=False))
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  protocol="tcp://", dashboard_address=None,
                                  host="127.0.0.1") as cluster:  # a real tcp:// scheduler
        out = run_study(spec, tmp_path / "dask", dask=cluster.scheduler_address,
                        report=False)
    pd.testing.assert_frame_equal(load_study(out), local)


@pytest.mark.parametrize("name, kind, draws", [("montecarlo", "montecarlo", 1000),
                                               ("sobol", "sobol", 384), ("morris", "morris", 160),
                                               ("tune", "tune", 4)])
def test_example_studies_load(name, kind, draws):
    from ehss.study.tune import tune_problem

    spec = load_study_config(Path(__file__).parents[1] / "examples" / "studies" / f"{name}.toml")
    assert spec.kind == kind and spec.draws() == draws
    if kind == "tune":
        assert tune_problem(spec)["label"] == "OCNCS"
    else:
        assert len(spec.labels) == (4 if kind == "montecarlo" else 2)
