"""Hardware-in-the-loop rehearsal: `ehss rt run` against `ehss bench serve` in two processes,
over UDP on the loopback. Unpaced with no packet lost it equals `ehss simulate` of the same
sampled scenario sample for sample; paced it scores within 5 % in PE and RMSE; a killed or
stalled bench latches FAULT within 3 ticks with the log on disk intact."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

import ehss
from ehss.cli.config import load_scenario
from ehss.cli.main import main
from ehss.realtime.links import UdpBackend
from ehss.realtime.runtime import RtSettings, Target, load_rt_log
from ehss.simulation.result import load_result

CONFIG = Path(__file__).parents[1] / "examples" / "bench_rt.toml"


def _bench(*extra):
    env = dict(os.environ)
    src = str(Path(ehss.__file__).parents[1])
    env["PYTHONPATH"] = src + os.pathsep + env.get("PYTHONPATH", "")
    proc = subprocess.Popen(
        [sys.executable, "-m", "ehss", "bench", "serve", str(CONFIG), "--port", "0",
         "--idle-timeout", "120", *extra],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    line = proc.stdout.readline()
    if "listening" not in line:
        proc.kill()
        raise RuntimeError(f"bench did not start: {line!r} {proc.stderr.read()}")
    return proc, int(line.rsplit(":", 1)[1])


@pytest.fixture(scope="module")
def bench():
    proc, port = _bench()
    yield port
    proc.kill()
    proc.wait()


def _scenario(duration):
    return load_scenario(CONFIG, {"duration": duration}).scenario


def test_unpaced_run_equals_simulate_sample_for_sample(bench, tmp_path, capsys):
    out = tmp_path / "rt"
    rc = main(["rt", "run", str(CONFIG), "--backend", "udp", "--port", str(bench),
               "--unpaced", "--duration", "1.0", "--out", str(out), "-q"])
    assert rc == 0, capsys.readouterr().err
    sim = ehss.simulate(_scenario(1.0))
    for res in (load_result(out / "result.npz"), load_rt_log(out)):
        assert len(res) == len(sim) == 1001 and res.status == "ok"
        assert res.stats["target"]["missed_replies"] == 0
        for name in ("t", "y", "y_measured", "p_L_measured", "u", "x2", "x3"):
            np.testing.assert_array_equal(res[name], sim[name], err_msg=name)
        # y_d: the law's signals at t0 + k T_s, the simulator's carried over from t + dt
        np.testing.assert_allclose(res["y_d"], sim["y_d"], rtol=0, atol=1e-17)
    ehss.outputs.verify_output(out)


def test_a_spinning_pinned_bench_answers_the_same(tmp_path, capsys):
    """``bench serve --spin --cpu 0`` (polling, not sleeping, on a core of its own) serves the
    same plant: the unpaced run still equals simulate sample for sample."""
    proc, port = _bench("--spin", "--cpu", "0")
    try:
        out = tmp_path / "rt"
        rc = main(["rt", "run", str(CONFIG), "--backend", "udp", "--port", str(port),
                   "--unpaced", "--duration", "0.2", "--out", str(out), "-q"])
        assert rc == 0, capsys.readouterr().err
    finally:
        proc.kill()
        err = proc.communicate()[1]
    assert "bench affinity: pinned to CPU 0" in err
    sim = ehss.simulate(_scenario(0.2))
    res = load_result(out / "result.npz")
    assert len(res) == len(sim) == 201 and res.stats["target"]["missed_replies"] == 0
    for name in ("t", "y", "y_measured", "p_L_measured", "u", "x2", "x3"):
        np.testing.assert_array_equal(res[name], sim[name], err_msg=name)


def test_paced_run_scores_within_five_percent(bench):
    """The issue's 10 s hardware-in-the-loop run: rt against bench serve, two processes,
    paced at 1 kHz (10 s of wall time, the longest test here)."""
    sc = _scenario(10.0)
    # the timing of this shared VM is not the point here (benchmarks/README.md): its stalls
    # are counted, not held against the run, and the bench process, often scheduled late on
    # its two cores, is given 0.9 T_s past each deadline to answer
    st = RtSettings.from_table({"backend": "udp", "port": bench, "overrun_limit": 1e9,
                                "link_error_limit": 1e9, "max_missed": 50,
                                "reply_wait": 0.9e-3}, sc)
    res = Target(sc, st, UdpBackend(port=bench)).run()
    sim = ehss.simulate(sc)
    assert res.status == "ok" and len(res) == len(sim)
    m, ms = res.metrics(), sim.metrics()
    assert m["pe"] == pytest.approx(ms["pe"], rel=0.05)
    assert m["rmse"] == pytest.approx(ms["rmse"], rel=0.05)
    assert res.stats["target"]["paced"] is True
    assert res.stats["target"]["lateness_p99_s"] is not None


def _first_missed(res):
    miss = np.flatnonzero(res["reply_missed"] > 0)
    return int(miss[0])


def test_bench_process_killed(tmp_path):
    proc, port = _bench()
    sc = _scenario(30.0)
    st = RtSettings.from_table({"backend": "udp", "port": port, "paced": False,
                                "reply_timeout": 0.05}, sc)
    tg = Target(sc, st, UdpBackend(port=port), tmp_path)
    killer = threading.Timer(0.5, proc.kill)
    killer.start()
    try:
        res = tg.run()
    finally:
        killer.cancel()
        proc.kill()
        proc.wait()
    f = res.stats["faults"][0]
    assert f["cause"] in ("link_timeout", "link_errors")
    assert f["tick"] - _first_missed(res) <= 2
    assert res["u_cmd"][-1] == 0.0 and res["state"][-1] == 3
    disk = load_rt_log(tmp_path)
    assert len(disk) == len(res) == f["tick"] + 1
    np.testing.assert_array_equal(disk["y"], res["y"])


def test_bench_stalls(tmp_path):
    proc, port = _bench("--inject", "stall@300")
    try:
        sc = _scenario(3.0)
        st = RtSettings.from_table({"backend": "udp", "port": port, "paced": False,
                                    "reply_timeout": 0.05}, sc)
        res = Target(sc, st, UdpBackend(port=port), tmp_path).run()
    finally:
        proc.kill()
        proc.wait()
    f = res.stats["faults"][0]
    assert f["cause"] == "link_timeout" and 300 <= f["tick"] <= 302
    assert _first_missed(res) == 300
    assert len(load_rt_log(tmp_path)) == f["tick"] + 1


@pytest.mark.parametrize("rule,cause", [
    (("reply", "corrupt", 200, 10**9), "link_errors"),
    (("reply", "duplicate", 199, 10**9), "link_errors"),
    (("request", "drop", 199, 10**9), "link_timeout"),
], ids=["corrupt", "duplicate", "drop"])
def test_datagrams_mangled_on_the_wire(bench, tmp_path, rule, cause):
    from ehss.realtime.links import LinkFaults, UdpFaultProxy

    proxy = UdpFaultProxy(bench, LinkFaults([rule])).start()
    try:
        sc = _scenario(3.0)
        st = RtSettings.from_table({"backend": "udp", "port": proxy.port, "paced": False,
                                    "reply_timeout": 0.05}, sc)
        res = Target(sc, st, UdpBackend(port=proxy.port), tmp_path).run()
    finally:
        proxy.close()
    f = res.stats["faults"][0]
    assert f["cause"] == cause and 200 <= f["tick"] <= 202, f
    assert res["u_cmd"][-1] == 0.0
    assert len(load_rt_log(tmp_path)) == f["tick"] + 1
