"""The rt and bench commands: usage errors, the loopback default, rt check, and a run's
output folder (a transaction, with a log that loads and scores)."""

import json

import pytest

from ehss.cli.main import main
from ehss.outputs import verify_output
from ehss.realtime.runtime import load_rt_log

CONFIG = "examples/bench_rt.toml"


def test_bench_refuses_a_remote_address_without_the_option(capsys):
    assert main(["bench", "serve", CONFIG, "--host", "0.0.0.0"]) == 2
    assert "--allow-remote" in capsys.readouterr().err


def test_bad_rt_table_is_one_line(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text(open(CONFIG).read().replace("max_missed = 3", "max_missd = 3"))
    assert main(["rt", "run", str(cfg), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "rt.max_missd" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()


def test_rt_run_mock_writes_a_complete_folder(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["rt", "run", CONFIG, "--backend", "mock", "--unpaced", "--duration", "0.5",
                 "--out", str(out), "-q"]) == 0
    doc = verify_output(out)
    assert "log/chunk_000000.npy" in doc["files"] and "result.npz" in doc["files"]
    res = load_rt_log(out)
    assert len(res) == 501 and res.status == "ok"
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["rmse"] == pytest.approx(res.metrics()["rmse"])
    assert json.loads((out / "faults.json").read_text()) == []
    # the same folder again needs --overwrite
    assert main(["rt", "run", CONFIG, "--backend", "mock", "--unpaced", "--duration", "0.1",
                 "--out", str(out), "-q"]) == 2


def test_rt_check_prints_the_figures(capsys):
    assert main(["rt", "check", CONFIG, "--backend", "mock", "--seconds", "0.3",
                 "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    for key in ("lateness_p99_s", "lateness_p999_s", "compute_p50_s", "compute_p99_s",
                "overruns", "round_trip_p50_s", "ticks"):
        assert key in doc
    assert doc["ticks"] == 301 and doc["state"] == "STOPPED"


def test_rt_run_with_a_host_link_and_rt_monitor(tmp_path, capsys):
    import threading

    from ehss.realtime.host import request

    out = tmp_path / "hl"
    port = 47311
    th = threading.Thread(target=lambda: main(
        ["rt", "run", CONFIG, "--backend", "mock", "--duration", "20", "--out", str(out),
         "--host-link", str(port), "-q"]), daemon=True)
    th.start()
    import time

    t = time.monotonic()
    while True:
        try:
            if request(port, "status")["state"] == "ARMED":
                break
        except OSError:
            pass
        assert time.monotonic() - t < 20
        time.sleep(0.05)
    request(port, "start")
    time.sleep(0.3)
    capsys.readouterr()  # (the run's 'host link on ...' line)
    assert main(["rt", "monitor", "--port", str(port), "--count", "2", "--rate", "20"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split()[:2] == ["tick", "state"] and len(lines) == 3
    # RUN, or FAULT overrun when this shared VM stalls (the [rt] limits hold here)
    assert all(ln.split()[1] in ("RUN", "FAULT") and int(ln.split()[0]) > 0
               for ln in lines[1:]), lines
    request(port, "quit")
    th.join(20)
    assert not th.is_alive()
    verify_output(out)
    assert 2 in load_rt_log(out)["state"]  # it ran (RUN = 2) after the host's start
