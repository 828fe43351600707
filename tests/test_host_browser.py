"""The bench host in headless Chromium (issue: the browser host): a paced ``ehss rt run
--backend mock`` with a host link, ``ehss host`` on the loopback, and Debian's chromium driven
over CDP (:mod:`ehss.host.browser`) clicking the page as a user does.

The page opens, arms and starts the loop, sees the scope data advance, changes
``controller.k1`` (the saved log has the new epoch from the tick the page reported on, and
the run's summary the new value for that epoch), a NaN reading injected into the mock bench
latches FAULT with its cause and 0 V, the page resets it (after its confirmation), and closing
the page trips the target's heartbeat FAULT. Screenshots of the page in RUN and in FAULT are
taken (``EHSS_HOST_SCREENSHOTS=docs/img`` refreshes the docs' images).

Skipped when chromium or the host extra is missing. No timed assertion: every wait is for a
condition, with a generous bound that only turns a hang into a failure.
"""

import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("starlette", reason="ehss host needs the host extra (starlette, uvicorn)")
pytest.importorskip("uvicorn", reason="ehss host needs the host extra (starlette, uvicorn)")
pytest.importorskip("websockets", reason="the CDP driver needs websockets")

from ehss.host.browser import Browser, find_chromium  # noqa: E402
from ehss.realtime.host import request  # noqa: E402

pytestmark = pytest.mark.skipif(
    find_chromium() is None,
    reason="no chromium on this machine (Debian: apt-get install chromium)")

ROOT = Path(__file__).resolve().parents[1]
#: where the RUN and FAULT screenshots go: the test's folder, or (to refresh the docs' images)
#: the folder this names, e.g. EHSS_HOST_SCREENSHOTS=docs/img
SHOTS = os.environ.get("EHSS_HOST_SCREENSHOTS")
WAIT = 60.0  # a bound on each wait: only a hang reaches it


def _scenario(tmp_path) -> Path:
    """examples/bench.toml (its plant and ESMO at T_s = 1 ms) read ideally (no sensor chain:
    the mock's NaN injection then reaches the readings), for 10 minutes, on the mock."""
    import tomllib

    tomli_w = pytest.importorskip("tomli_w")
    d = tomllib.loads((ROOT / "examples" / "bench.toml").read_text())
    d.pop("bench", None)
    # the paper's BC (experiment gains) with the ESMO's estimates: it tracks from whatever
    # instant the page starts it (the OCNCS needs |z1| < k_b at its start)
    d["controller"] = {"type": "BC", "k1": 130.0, "k2": 125.0, "k3": 110.0, "kb": 0.001,
                       "feed": "measured", "use_estimates": True}
    d["sim"]["duration"] = 600.0
    # the shared 2-core VM stalls: overruns and lost replies are counted, not faults here
    d["rt"] = {"backend": "mock", "overrun_limit": 1e9, "link_error_limit": 1e9,
               "max_missed": 10**6, "heartbeat_timeout": 0.5}
    p = tmp_path / "e2e.toml"
    p.write_text(tomli_w.dumps(d))
    return p


def _spawn(args, pattern: str, log: Path):
    """Start ``ehss ARGS`` and wait for the line matching ``pattern``; returns (proc, match)."""
    fh = open(log, "w+")
    proc = subprocess.Popen([sys.executable, "-m", "ehss.cli.main", *args], stdout=fh,
                            stderr=subprocess.STDOUT, text=True, cwd=log.parent,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})
    t0 = time.monotonic()
    while True:
        text = log.read_text()
        m = re.search(pattern, text)
        if m:
            return proc, m
        if proc.poll() is not None or time.monotonic() - t0 > 300:
            proc.kill()
            raise AssertionError(f"ehss {' '.join(args)} did not start:\n{text}")
        time.sleep(0.1)


def _stop(proc) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)


def test_the_page_drives_a_paced_mock_target(tmp_path):
    cfg = _scenario(tmp_path)
    out = tmp_path / "run"
    img = Path(SHOTS) if SHOTS else tmp_path
    if not img.is_absolute():
        img = ROOT / img
    img.mkdir(parents=True, exist_ok=True)
    target, m = _spawn(["rt", "run", str(cfg), "--backend", "mock", "--host-link", "0",
                        "--out", str(out), "--allow-inject", "-q"],
                       r"host link on 127\.0\.0\.1:(\d+)", tmp_path / "target.log")
    link = int(m.group(1))
    host = None
    try:
        host, m = _spawn(["host", "--link-port", str(link), "--port", "0"],
                         r"ehss host on (http://127\.0\.0\.1:\d+/)", tmp_path / "host.log")
        url = m.group(1)
        with Browser(height=1400) as b:
            b.open(url)
            b.wait_for("window.ehssHost && ehssHost.role === 'control' && "
                       "ehssHost.state === 'ARMED' && ehssHost.bins > 0", WAIT, "the page")
            # the page arms and starts only on a click (the target waits in ARMED)
            assert b.evaluate("document.getElementById('btn-arm').disabled")
            b.click("btn-start")
            b.wait_for("ehssHost.state === 'RUN'", WAIT, "RUN")
            n0 = b.evaluate("ehssHost.bins")
            tick0 = b.evaluate("ehssHost.lastBinTick")
            b.wait_for(f"ehssHost.bins > {n0} + 50 && ehssHost.lastBinTick > {tick0}", WAIT,
                       "the scopes advancing")
            # k1 from the parameter table
            k1 = b.evaluate("ehssHost.params.params.find(r => r.name === 'controller.k1')")
            assert k1["tunable"] and k1["unit"] and k1["range"] == "> 0"
            feed = b.evaluate("ehssHost.params.params.find(r => r.name === "
                              "'controller.feed')")
            assert not feed["tunable"] and "structure" in feed["reason"]
            new_k1 = float(k1["value"]) * 1.25
            b.type_into("in-controller-k1", repr(new_k1))
            b.click("set-controller-k1")
            change = b.wait_for("ehssHost.paramLog.length === 1 && ehssHost.paramLog[0]",
                                WAIT, "the gain change taking effect")
            assert change["changes"] == {"controller.k1": new_k1}
            b.wait_for("document.getElementById('changes').textContent.includes("
                       f"'from tick {change['tick']}')", WAIT, "the change shown")
            b.wait_for(f"ehssHost.lastBinTick > {change['tick']} + 500", WAIT,
                       "half a second after the change")
            b.wait_for("ehssHost.params.epoch === 1 && ehssHost.params.params.find("
                       f"r => r.name === 'controller.k1').value === {new_k1}", WAIT,
                       "the table's new value")
            # the run's log folder and the summary of what it holds so far (a loaded Result)
            b.click("btn-summary")
            summ = b.wait_for("ehssHost.summary", WAIT, "the run summary")
            assert Path(summ["folder"]) == out.resolve() and summ["rows"] > 1000
            assert np.isfinite(summ["metrics"]["rmse"]) and "pe" in summ["metrics"]
            b.screenshot(img / "host_run.png")
            # a NaN reading from the mock bench's next tick: FAULT, its cause, 0 V
            rep = request(link, "inject", kind="nan", heartbeat=False)
            assert rep["ok"], rep
            b.wait_for("ehssHost.state === 'FAULT' && ehssHost.faults.length === 1", WAIT,
                       "FAULT")
            fault = b.evaluate("ehssHost.faults[0]")
            assert fault["cause"] == "bad_reading" and fault["tick"] >= rep["from_bench_tick"]
            assert "bad_reading" in b.evaluate("document.getElementById('cause').textContent")
            b.wait_for(f"ehssHost.lastBinTick > {fault['tick']} + 300", WAIT,
                       "bins after the fault")
            b.screenshot(img / "host_fault.png")
            # reset asks first; the target stays in FAULT until the confirmation
            b.click("btn-reset")
            assert b.evaluate("!document.getElementById('confirm').hidden")
            assert b.evaluate("ehssHost.state") == "FAULT"
            assert request(link, "inject", kind="clear", heartbeat=False)["ok"]
            b.click("btn-confirm-reset")
            b.wait_for("ehssHost.state === 'ARMED'", WAIT, "ARMED after the reset")
            assert not b.console or not any("exception" in c for c in b.console), b.console
            # the page closes: its host goes silent and the target trips FAULT heartbeat
            b.close_page()
            t0 = time.monotonic()
            while request(link, "status", heartbeat=False)["state"] != "FAULT":
                assert time.monotonic() - t0 < WAIT, "no heartbeat FAULT"
                time.sleep(0.1)
        st = request(link, "status", heartbeat=False)
        assert [f["cause"] for f in st["faults"]] == ["bad_reading", "heartbeat"]
        assert request(link, "quit", heartbeat=False)["ok"]
        assert target.wait(60) == 1  # the run ends in FAULT
    finally:
        if host is not None:
            _stop(host)
        _stop(target)
    # the saved log: epoch 1 from the tick the page reported, with the new k1; 0 V in FAULT
    from ehss.realtime.runtime import load_rt_log

    res = load_rt_log(out)
    tick = res["tick"].astype(int)
    ep = res["param_epoch"]
    assert (ep[tick < change["tick"]] == 0).all() and (ep[tick >= change["tick"]] == 1).all()
    summ = json.loads((out / "rt_summary.json").read_text())
    assert summ["param_changes"] == [{"tick": change["tick"], "epoch": 1,
                                      "changes": {"controller.k1": new_k1}}]
    fault_rows = res["state"] == 3
    assert fault_rows.any() and (res["u_cmd"][fault_rows] == 0.0).all()
    first = int(np.argmax(tick == fault["tick"]))
    assert res["state"][first] == 3 and res["u_cmd"][first] == 0.0
