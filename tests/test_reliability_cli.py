"""One contract for every command (issue 27): bad input is one line, exit 2, nothing written;
an internal error is one line naming a saved traceback report, exit 3; and the smaller
defects: ``validate`` passing a seed ``simulate`` refuses, ``EHSS_MAX_LOG_BYTES=lots``, the
experiment's window on a short ``--duration``."""

from __future__ import annotations

from pathlib import Path

import pytest

from ehss.cli.main import EXIT_INTERNAL, main

GOOD = '[sim]\nduration = 0.01\ndt = 2e-5\n[controller]\ntype = "BC"\n'


def _one_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err, err
    lines = [ln for ln in err.splitlines() if ln.startswith("ehss: error")]
    assert len(lines) == 1, err
    return lines[0]


def test_the_internal_error_code_is_3_and_documented():
    import importlib

    cli = importlib.import_module("ehss.cli.main")

    assert EXIT_INTERNAL == 3
    assert "3 an internal error" in cli.__doc__ and "study" in cli.__doc__


@pytest.mark.parametrize("seed", [-1, 2**64])
def test_validate_refuses_the_seed_simulate_refuses(tmp_path, capsys, seed):
    cfg = tmp_path / "s.toml"
    cfg.write_text(f"seed = {seed}\n" + GOOD)
    assert main(["validate", str(cfg)]) == 2
    assert "seed" in _one_line(capsys)
    assert main(["simulate", str(cfg), "--out", str(tmp_path / "o"), "-q"]) == 2
    assert "seed" in _one_line(capsys)
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("var", ["EHSS_MAX_LOG_BYTES", "EHSS_MAX_RUN_SECONDS"])
@pytest.mark.parametrize("value", ["lots", "-1", "nan", "0"])
def test_a_limit_that_is_not_a_number_is_one_line(tmp_path, capsys, monkeypatch, var, value):
    cfg = tmp_path / "s.toml"
    cfg.write_text(GOOD)
    monkeypatch.setenv(var, value)
    assert main(["simulate", str(cfg), "--out", str(tmp_path / "o"), "-q"]) == 2
    assert var in _one_line(capsys)
    assert not (tmp_path / "o").exists()


def test_an_internal_error_is_one_line_with_a_saved_report(tmp_path, capsys, monkeypatch):
    import ehss.core.cache as cache

    def broken():
        raise RuntimeError("a bug in ehss")

    monkeypatch.setenv("EHSS_REPORT_DIR", str(tmp_path / "reports"))
    monkeypatch.setattr(cache, "cache_info", broken)
    assert main(["cache", "info"]) == EXIT_INTERNAL
    line = _one_line(capsys)
    assert "internal error" in line and "RuntimeError" in line and "a bug in ehss" in line
    (report,) = (tmp_path / "reports").glob("ehss-error-*.txt")
    assert str(report) in line
    text = report.read_text()
    assert "Traceback" in text and "broken" in text and "ehss cache info" in text


def test_an_internal_error_during_a_study_leaves_it_visibly_incomplete(tmp_path, capsys,
                                                                        monkeypatch):
    pytest.importorskip("SALib")
    pytest.importorskip("tqdm")
    import ehss.study.run as run

    (tmp_path / "scenario.toml").write_text(GOOD)
    (tmp_path / "study.toml").write_text(
        '[study]\nkind = "montecarlo"\nscenario = "scenario.toml"\nn = 2\n'
        '[[study.parameters]]\npath = "plant.mismatch.beta_e"\nlow = 0.9\nhigh = 1.1\n')

    def broken(*a, **k):
        raise RuntimeError("chunk failed")

    monkeypatch.setenv("EHSS_REPORT_DIR", str(tmp_path / "reports"))
    monkeypatch.setattr(run, "run_chunk", broken)
    out = tmp_path / "out"
    assert main(["study", str(tmp_path / "study.toml"), "--out", str(out), "-q"]) == 3
    assert "chunk failed" in _one_line(capsys)
    from ehss.outputs import JOURNAL, MANIFEST

    assert (out / JOURNAL).is_file() and not (out / MANIFEST).exists()


def test_the_experiment_window_is_checked_before_anything_is_written(tmp_path, capsys):
    out = tmp_path / "exp"
    code = main(["reproduce", "--experiment", "--duration", "0.05", "--window", "1,2",
                 "--out", str(out), "-q"])
    assert code == 2 and "--window" in _one_line(capsys)
    assert not out.exists()
    code = main(["reproduce", "--experiment", "--duration", "0.001", "--out", str(out), "-q"])
    assert code == 2 and "3 control samples" in _one_line(capsys)
    assert not out.exists()


def test_a_short_experiment_scores_the_whole_run(tmp_path, capsys):
    out = tmp_path / "exp"
    code = main(["reproduce", "--experiment", "--duration", "0.05", "--controllers", "BC",
                 "--seeds", "1", "--sensitivity", "none", "--no-figures", "--out", str(out),
                 "-q"])
    err = capsys.readouterr().err
    assert "Traceback" not in err and code in (0, 1), err
    assert "scoring the whole run" in err
    assert (Path(out) / "manifest.json").is_file()


# ----------------------------------------------------------------------------- Ctrl-C
def _spawn(args, out: Path):
    import os
    import subprocess
    import sys

    src = str(Path(__file__).resolve().parents[1] / "src")
    env = {**os.environ, "PYTHONPATH": src + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return subprocess.Popen([sys.executable, "-m", "ehss", *args, "--out", str(out)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def _wait_for(pred, proc, limit=300.0):
    import time

    t0 = time.time()
    while not pred():
        assert proc.poll() is None, proc.communicate()[1][-2000:]
        assert time.time() - t0 < limit
        time.sleep(0.02)


def test_ctrl_c_of_simulate_writes_the_partial_result_at_once(tmp_path):
    """The partial result and metrics.json are written; the figures are not drawn (they kept
    a Ctrl-C waiting a second or more; --resume draws them)."""
    import signal

    from ehss.outputs import JOURNAL
    from ehss.simulation.result import load_result

    cfg = tmp_path / "long.toml"
    cfg.write_text('[sim]\nduration = 30.0\ndt = 1e-6\n[controller]\ntype = "OCNCS"\n')
    out = tmp_path / "out"
    proc = _spawn(["simulate", str(cfg)], out)
    _wait_for(lambda: (out / JOURNAL).exists(), proc)
    import time

    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert b"Traceback" not in err and b"figures skipped" in err, err
    assert load_result(out / "result.npz", partial=True).status == "interrupted"
    assert (out / "metrics.json").is_file() and not list(out.glob("*.png"))
    assert (out / JOURNAL).is_file()


def test_ctrl_c_of_a_study_drops_the_chunk_in_flight_instead_of_waiting(tmp_path):
    import signal

    pytest.importorskip("SALib")
    pytest.importorskip("tqdm")
    from ehss.study import load_study

    (tmp_path / "scenario.toml").write_text(
        '[sim]\nduration = 3.0\ndt = 1e-6\nlog_rate = 100.0\n[controller]\ntype = "OCNCS"\n')
    (tmp_path / "study.toml").write_text(
        '[study]\nkind = "montecarlo"\nscenario = "scenario.toml"\nn = 12\nchunk_draws = 4\n'
        '[[study.parameters]]\npath = "plant.mismatch.beta_e"\nlow = 0.9\nhigh = 1.1\n')
    out = tmp_path / "out"
    proc = _spawn(["study", str(tmp_path / "study.toml"), "-q"], out)
    _wait_for(lambda: (out / "chunks").is_dir() and any((out / "chunks").glob("chunk-*")),
              proc)
    import time

    time.sleep(0.3)  # the second chunk (seconds of work) is in flight
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert b"dropped" in err and b"--resume" in err, err
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        done = load_study(out, partial=True)
    assert len(done) == 4  # the first chunk only: the one in flight was not waited for
