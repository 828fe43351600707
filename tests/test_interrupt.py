"""Interrupts (issue 13): Ctrl-C or SIGTERM during a long run stops it within a logged sample
(the compiled loop runs in a worker thread and polls a stop request), the partial result is
saved with status 'interrupted', and the CLI exits 130 (143 for SIGTERM)."""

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

import ehss
from ehss.errors import RunInterrupted
from ehss.simulation.result import load_result

ROOT = Path(__file__).resolve().parents[1]
# 300 s simulated: about 30 s of wall time, stopped after about 1 s
LONG = ('[sim]\nduration = 300.0\ndt = 1e-6\nlog_rate = 1000\n'
        '[controller]\ntype = "OCNCS"\n')
CLI = [sys.executable, "-u", "-c", "import sys; from ehss.cli.main import main; sys.exit(main())"]


def test_api_interrupt_keeps_the_partial_result():
    """A KeyboardInterrupt raised in the main thread while the loop runs (what Ctrl-C does)."""
    import threading

    sc = ehss.paper_setup("OCNCS", sim=ehss.SimSettings(duration=30.0, dt=1e-6,
                                                         log_rate=1000.0))
    ehss.simulate(ehss.paper_setup("OCNCS", sim=ehss.SimSettings(duration=1e-3, dt=1e-6)))
    timer = threading.Timer(0.5, lambda: signal.raise_signal(signal.SIGINT))
    t0 = time.perf_counter()
    timer.start()
    with pytest.raises(RunInterrupted) as info:
        ehss.simulate(sc)
    elapsed = time.perf_counter() - t0
    assert isinstance(info.value, KeyboardInterrupt)
    r = info.value.result
    assert r.status == "interrupted" and 0.0 < r.t[-1] < 30.0 and len(r) > 10
    assert elapsed < 0.5 + 0.5  # the signal at 0.5 s, the stop within 0.5 s of it
    assert r.stats["steps"] == round(r.t[-1] / 1e-6)


@pytest.mark.parametrize("mode", ["continuous", "sampled"])
def test_a_sparse_log_does_not_delay_the_stop(mode):
    """log_rate = 0.01 Hz: the only logged samples of a 30 s run are t = 0 and its end. The
    loop looked for a stop request only at logged samples, so Ctrl-C went unseen until the run
    finished (status 'ok'); now it also looks every STOP_POLL + 1 steps and logs the step it
    stops at."""
    import threading

    from ehss.simulation.kernel import STOP_POLL

    extra = {"Ts": 1e-4} if mode == "sampled" else {}
    sim = ehss.SimSettings(duration=30.0, dt=1e-6, log_rate=0.01, mode=mode, **extra)
    sc = ehss.paper_setup("OCNCS", sim=sim)
    ehss.simulate(ehss.paper_setup("OCNCS", sim=ehss.SimSettings(
        duration=1e-3, dt=1e-6, mode=mode, **extra)))  # compiled before the clock starts
    timer = threading.Timer(0.2, lambda: signal.raise_signal(signal.SIGINT))
    timer.start()
    with pytest.raises(RunInterrupted) as info:
        ehss.simulate(sc)
    r = info.value.result
    assert r.status == "interrupted" and len(r) == 2 and r.t[0] == 0.0 and 0.0 < r.t[-1] < 30.0
    assert r.stats["steps"] == round(r.t[-1] / 1e-6)
    assert r.stats["steps"] % (STOP_POLL + 1) == 0  # stopped at a poll, not a logged sample


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_cli_stops_within_half_a_second_and_writes_the_partial_result(tmp_path, sig, code):
    cfg = tmp_path / "long.toml"
    cfg.write_text(LONG)
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    # warm the cache first, so the run is simulating (not compiling) when the signal comes
    subprocess.run(CLI + ["simulate", str(cfg), "--out", str(tmp_path / "warm"), "--duration",
                          "0.001", "-q", "--no-figures"], env=env, check=True, capture_output=True)
    p = subprocess.Popen(CLI + ["simulate", str(cfg), "--out", str(out), "--no-figures"],
                         env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    for line in p.stderr:  # the progress lines: wait until it is simulating
        if "simulating" in line:
            break
    t_line = time.perf_counter()  # the loop starts after this line is written
    time.sleep(1.0)
    t_sig = time.perf_counter()
    p.send_signal(sig)
    _, err = p.communicate(timeout=60)
    stopped = time.perf_counter() - t_sig
    assert p.returncode == code, err
    r = load_result(out / "result.npz")
    assert r.status == "interrupted" and 0.5 < r.t[-1] < 300.0
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["status"] == "interrupted" and doc["kb_held_whole_run"] is False
    assert (out / ".ehss-incomplete.json").exists() and not (out / "manifest.json").exists()
    # the loop stopped within 0.5 s of the signal (its wall time counts from its start, after
    # the line was written); writing the outputs and exiting take the rest
    assert r.stats["wall_time_s"] < (t_sig - t_line) + 0.5, (r.stats["wall_time_s"],
                                                              t_sig - t_line)
    assert stopped < 10.0


COMPARE = ('[sim]\nduration = 0.01\ndt = 1e-5\n'
           + "".join(f'[[controllers]]\nlabel = "{c}"\ncontroller = {{ type = "{c}" }}\n'
                     for c in ("BC", "OCNCS", "PID")))


def test_an_interrupted_compare_leaves_an_incomplete_folder_that_resume_completes(
        tmp_path, capsys, monkeypatch):
    """Ctrl-C in the second of three runs: before, the CLI wrote a manifest over the two runs
    it had, so the folder verified as complete and --resume answered 'nothing to resume'.
    Now the journal stays (incomplete), and --resume keeps the finished run, runs the
    interrupted and the skipped ones, and equals an uninterrupted run."""
    import ehss.simulation as sim_pkg
    from ehss.cli.main import main
    from ehss.errors import EhssError
    from ehss.outputs import JOURNAL, MANIFEST, verify_output
    from ehss.simulation.result import Result

    cfg = tmp_path / "c.toml"
    cfg.write_text(COMPARE)
    real = sim_pkg.simulate
    calls = []

    def interrupted_second(sc, **kw):  # what Ctrl-C during the second run gives
        calls.append(sc)
        r = real(sc, **kw)
        if len(calls) != 2:
            return r
        part = r.window(r.t[0], r.t[len(r) // 2])
        part = Result(signals=part.signals, units=part.units, config=part.config,
                      seed=part.seed, version=part.version, status="interrupted",
                      message="interrupted", stats=part.stats)
        raise RunInterrupted("interrupted", time=float(part.t[-1]), result=part)

    monkeypatch.setattr(sim_pkg, "simulate", interrupted_second)
    out = tmp_path / "o"
    argv = ["compare", str(cfg), "--out", str(out), "-q", "--no-figures"]
    assert main(argv) == 130
    assert "incomplete" in capsys.readouterr().err and len(calls) == 2
    assert (out / JOURNAL).exists() and not (out / MANIFEST).exists()
    assert load_result(out / "runs" / "OCNCS.npz").status == "interrupted"
    with pytest.raises(EhssError, match="incomplete"):
        verify_output(out)
    monkeypatch.setattr(sim_pkg, "simulate", real)
    assert main([*argv[:-2], "--no-figures", "--resume"]) == 0
    err = capsys.readouterr().err
    assert err.count("kept from the unfinished run") == 1 and "BC: kept" in err, err
    verify_output(out)
    ref = tmp_path / "ref"
    assert main(["compare", str(cfg), "--out", str(ref), "-q", "--no-figures"]) == 0
    for name in ("table2.csv", "table3.csv"):
        assert (out / name).read_bytes() == (ref / name).read_bytes(), name
    for label in ("BC", "OCNCS", "PID"):
        a, b = (load_result(d / "runs" / f"{label}.npz") for d in (out, ref))
        assert a.status == b.status == "ok"
        for k in b.signals:
            np.testing.assert_array_equal(a[k], b[k])
