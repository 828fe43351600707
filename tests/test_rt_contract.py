"""``ehss rt run`` and ``ehss bench serve`` under bad input, faults and kills (issue 27): a
NaN injected by the UDP bench trips FAULT and the run's folder is whole; ``--inject`` specs
are refused up front; a busy port is one line naming it, exit 2, nothing written; a target
killed outright leaves a folder that ``--overwrite`` clears and ``--resume`` finishes from its
log; Ctrl-C (and SIGTERM) end the run at once with the ticks run written.

The kills run the command in a forked child (the compiled code is inherited, so the child
starts at once) and signal it once its log has chunks on disk."""

import json
import os
import signal
import socket
import time

import numpy as np
import pytest

from ehss.cli.main import main
from ehss.outputs import JOURNAL, verify_output
from ehss.realtime.runtime import load_rt_log

CONFIG = "examples/bench_rt.toml"


def _free_port(kind=socket.SOCK_DGRAM) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _one_line(err: str) -> str:
    lines = [ln for ln in err.strip().splitlines() if ln]
    assert len(lines) == 1 and lines[0].startswith("ehss: error: "), err
    assert "Traceback" not in err
    return lines[0]


# ----------------------------------------------------------------------------- --inject
BAD_SPECS = ["wire_break@300:7", "wire_break@300:p2", "nan@300:1", "stall@5:0", "boom@3",
             "nan@-1", "nan@x", "nan", "wire_break@300:"]


@pytest.mark.parametrize("spec", BAD_SPECS)
def test_a_bad_inject_spec_is_refused_up_front(spec, tmp_path, capsys):
    # (before, wire_break@300:7 served until its tick 300 and died there in an IndexError,
    # :p2 broke channel 0; --idle-timeout keeps a bench that is not refused from serving on)
    assert main(["bench", "serve", CONFIG, "--port", "0", "--idle-timeout", "0.3",
                 "--inject", spec]) == 2
    line = _one_line(capsys.readouterr().err)
    assert repr(spec) in line and "KIND@TICK[:CHANNEL]" in line
    out = tmp_path / "o"
    assert main(["rt", "run", CONFIG, "--backend", "mock", "--unpaced", "--duration", "0.05",
                 "--inject", spec, "--out", str(out), "-q"]) == 2
    assert repr(spec) in _one_line(capsys.readouterr().err)
    assert not out.exists()


def test_inject_channels_by_number_or_name():
    from ehss.errors import ParameterError
    from ehss.realtime.bench import Injection

    assert Injection.parse("wire_break@300:2") == Injection("wire_break", 300, 2)
    assert Injection.parse("over_range@7:pressure_1") == Injection("over_range", 7, 1)
    assert Injection.parse("nan@0") == Injection("nan", 0, 0)
    for bad in (("wire_break", 3, 7), ("wire_break", -1, 0), ("melt", 3, 0),
                ("nan", 3.0, 0), ("nan", 3, True)):
        with pytest.raises(ParameterError):
            Injection(*bad)


# ----------------------------------------------------------------------------- NaN over UDP
def test_a_nan_from_the_udp_bench_trips_fault_and_the_folder_is_whole(tmp_path, capsys):
    """``ehss bench serve --inject nan@300`` against ``ehss rt run --backend udp``: before, no
    FAULT (a bench with a sensor chain sends codes; the NaN was in its plant-state fields,
    which the target logged unchecked) and the run ended in a ValueError traceback from the
    metrics, with no metrics.json and no manifest."""
    from ehss.cli.config import load_scenario
    from ehss.realtime.bench import BenchCore, BenchServer, Injection

    sc = load_scenario(CONFIG).scenario
    # (no idle timeout: the target may compile its tick first, for a minute on a loaded VM)
    server = BenchServer(BenchCore(sc, (Injection.parse("nan@300"),)), port=0)
    th = server.start_thread()
    out = tmp_path / "nan"
    try:
        code = main(["rt", "run", CONFIG, "--backend", "udp", "--port", str(server.port),
                     "--unpaced", "--duration", "0.7", "--out", str(out), "-q"])
    finally:
        server.stop()
        th.join(5)
    assert code == 1  # ended in FAULT
    faults = json.loads((out / "faults.json").read_text())
    assert faults[0]["cause"] == "bad_reading" and faults[0]["tick"] == 300
    verify_output(out)  # the manifest, every file whole
    metrics = json.loads((out / "metrics.json").read_text())
    assert np.isfinite(metrics["rmse"]) and metrics["scored_ticks"] == [0, 299]
    res = load_rt_log(out)
    assert len(res) == 301 and res["u_cmd"][300] == 0.0 and res["state"][300] == 3


# ----------------------------------------------------------------------------- ports
def test_a_busy_bench_port_is_one_line_exit_2(capsys):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as held:
        held.bind(("127.0.0.1", 0))
        port = held.getsockname()[1]
        assert main(["bench", "serve", CONFIG, "--port", str(port), "--idle-timeout",
                     "0.3"]) == 2
    line = _one_line(capsys.readouterr().err)
    assert f"--port {port}" in line and f"127.0.0.1:{port}" in line and "in use" in line


def test_a_busy_host_link_port_is_one_line_exit_2_and_nothing_written(tmp_path, capsys):
    out = tmp_path / "hl"
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as held:
        held.bind(("127.0.0.1", 0))
        held.listen(1)
        port = held.getsockname()[1]
        assert main(["rt", "run", CONFIG, "--backend", "mock", "--host-link", str(port),
                     "--out", str(out), "-q"]) == 2
    line = _one_line(capsys.readouterr().err)
    assert f"--host-link {port}" in line and "in use" in line
    assert not out.exists()


# ----------------------------------------------------------------------------- kills
def _child(argv) -> int:
    """Run ``ehss`` with ``argv`` in a forked child; returns its pid."""
    pid = os.fork()
    if pid == 0:  # pragma: no cover (the child)
        code = 3
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, 1)
            os.dup2(devnull, 2)
            code = main(argv)
        finally:
            os._exit(code)
    return pid


def _wait_for(path, pid, limit=120.0):
    t = time.monotonic()
    while not path.exists():
        done, _ = os.waitpid(pid, os.WNOHANG)
        assert done == 0, "the target ended before its log had chunks"
        assert time.monotonic() - t < limit
        time.sleep(0.01)


def _exit_code(pid) -> tuple[int, float]:
    t = time.monotonic()
    _, status = os.waitpid(pid, 0)
    return os.waitstatus_to_exitcode(status), time.monotonic() - t


def _long_config(tmp_path) -> str:
    """The example with overruns that never trip FAULT: a paced run on this shared machine
    must still be running when the test signals it."""
    cfg = tmp_path / "long.toml"
    cfg.write_text(open(CONFIG).read().replace("overrun_limit = 10.0", "overrun_limit = 1e9"))
    return str(cfg)


def _killed_run(out):
    argv = ["rt", "run", _long_config(out.parent), "--backend", "mock", "--duration", "30",
            "--out", str(out), "-q"]
    pid = _child(argv)
    _wait_for(out / "log" / "chunk_000001.npy", pid)
    os.kill(pid, signal.SIGKILL)
    assert _exit_code(pid)[0] == -signal.SIGKILL
    journal = json.loads((out / JOURNAL).read_text())
    # every file the target wrote is in the journal, its meta and its log chunks included
    on_disk = {p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()} - {
        JOURNAL}
    assert {"rt_meta.json", "log/chunk_000000.npy", "log/chunk_000001.npy"} <= on_disk
    assert on_disk <= set(journal["files"]) | {p for p in on_disk if p.endswith(".tmp")}
    return argv, journal


def test_overwrite_clears_a_killed_targets_folder(tmp_path, capsys):
    out = tmp_path / "killed"
    _killed_run(out)  # (the journal's checks)
    # before, rt_meta.json and log/ were not in the journal: --overwrite refused them (exit 2)
    assert main(["rt", "run", CONFIG, "--backend", "mock", "--unpaced", "--duration", "0.2",
                 "--out", str(out), "--overwrite", "-q"]) == 0
    verify_output(out)
    assert len(load_rt_log(out)) == 201


def test_resume_finishes_a_killed_run_from_its_log(tmp_path, capsys):
    out = tmp_path / "killed"
    argv, journal = _killed_run(out)
    # the chunks the journal recorded whole (one renamed into place but not yet recorded when
    # the kill came is not trusted: --resume removes it)
    chunks = sum(1 for k, v in journal["files"].items() if k.startswith("log/") and v)
    assert main([*argv, "--resume"]) == 1  # finished from the log: the run did not end well
    doc = verify_output(out)
    assert {"result.npz", "rt_summary.json", "metrics.json", "faults.json"} <= set(doc["files"])
    res = load_rt_log(out)
    assert res.status == "interrupted" and len(res) == 500 * chunks
    assert (np.diff(res["tick"]) == 1).all()
    summary = json.loads((out / "rt_summary.json").read_text())
    assert summary["finished_from_log"] and summary["ticks"] == len(res)
    # complete now: nothing to do (said on stdout, which -q would silence)
    assert main([*(a for a in argv if a != "-q"), "--resume"]) == 0
    assert "nothing to resume" in capsys.readouterr().out


@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)],
                         ids=["SIGINT", "SIGTERM"])
def test_an_interrupt_ends_the_run_with_the_ticks_run_written(sig, code, tmp_path):
    """Before, Ctrl-C left neither result.npz nor rt_summary.json (and no manifest)."""
    out = tmp_path / "int"
    pid = _child(["rt", "run", _long_config(tmp_path), "--backend", "mock", "--duration", "30",
                  "--out", str(out), "-q"])
    _wait_for(out / "log" / "chunk_000000.npy", pid)
    os.kill(pid, sig)
    got, after = _exit_code(pid)
    assert got == code
    doc = verify_output(out)
    assert {"result.npz", "rt_summary.json", "metrics.json", "faults.json"} <= set(doc["files"])
    summary = json.loads((out / "rt_summary.json").read_text())
    assert summary["interrupted_by"] == signal.Signals(sig).name
    res = load_rt_log(out)
    assert res.status == "interrupted" and len(res) == summary["ticks"] >= 500
    assert res["u_cmd"][-1] == res["u_cmd"][-1]  # a whole last row
    from ehss.simulation.result import load_result

    saved = load_result(out / "result.npz")  # (stored uncompressed: written at once)
    assert saved.status == "interrupted" and len(saved) == len(res)
    np.testing.assert_array_equal(saved["u_cmd"], res["u_cmd"])
    print(f"exited {after:.3f} s after {signal.Signals(sig).name}")


def test_a_busy_host_page_port_is_one_line_exit_2(capsys):
    pytest.importorskip("uvicorn")
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as held:
        held.bind(("127.0.0.1", 0))
        held.listen(1)
        port = held.getsockname()[1]
        assert main(["host", "--port", str(port)]) == 2
    line = _one_line(capsys.readouterr().err)
    assert f"--port {port}" in line and "in use" in line
