"""The host link (ehss.realtime.host): a TCP control port on the loopback that arms, starts,
stops, resets, reports, changes gains at one tick boundary and feeds telemetry; its silence
trips FAULT heartbeat; another address needs a token."""

import threading
import time

import numpy as np
import pytest

import ehss
from ehss.realtime.bench import BenchCore
from ehss.realtime.host import HostLink, request
from ehss.realtime.links import MockBackend
from ehss.realtime.runtime import RtSettings, Target


def _target(**rt):
    sc = ehss.Scenario(
        controller=ehss.BC.paper_experiment(feed="measured"), plant=ehss.Plant(input="valve"),
        sim=ehss.SimSettings(duration=20.0, dt=1e-4, mode="sampled", Ts=1e-3), seed=3,
        bench=ehss.plant.Bench())
    rt.setdefault("overrun_limit", 1e9)  # (the shared VM stalls: not the point here)
    rt.setdefault("link_error_limit", 1e9)
    return Target(sc, RtSettings.from_table(rt, sc), MockBackend(BenchCore(sc)))


def _run_in_thread(tg, **kw):
    out = {}
    th = threading.Thread(target=lambda: out.setdefault("res", tg.run(**kw)), daemon=True)
    th.start()
    return th, out


def _wait(pred, timeout=10.0):
    t = time.monotonic()
    while not pred():
        assert time.monotonic() - t < timeout, "timed out"
        time.sleep(0.01)


def test_host_drives_the_target_and_changes_a_gain_at_one_tick():
    tg = _target(heartbeat_timeout=5.0)
    link = HostLink(tg, port=0).start()
    try:
        th, out = _run_in_thread(tg, ticks=20000, start=False, stop_on_fault=False)
        _wait(lambda: tg.ring is not None and tg.ring.count > 20)
        assert request(link.port, "status")["state"] == "ARMED"
        assert request(link.port, "start") == {"ok": True, "queued": "start"}
        _wait(lambda: request(link.port, "telemetry")["state"] == "RUN")
        bad = request(link.port, "set", params={"controller.feed": "true"})
        assert not bad["ok"] and "structure" in bad["error"]
        assert not request(link.port, "set", params={"controller.k1": -5.0})["ok"]
        ok = request(link.port, "set", params={"controller.k1": 2 * tg.scenario.controller.k1})
        assert ok["ok"]
        _wait(lambda: tg.epoch == 1)
        tel = request(link.port, "telemetry")
        assert tel["state"] == "RUN" and np.isfinite(tel["z1"]) and tel["tick"] > 0
        assert request(link.port, "stop")["ok"]
        th.join(10.0)
    finally:
        link.close()
    res = out["res"]
    tick = tg.param_log[0]["tick"]
    ep = res["param_epoch"]
    assert (ep[:tick] == 0).all() and (ep[tick:] == 1).all()  # exactly one tick boundary
    assert res["state"][-1] == 2 and tg.safety.state == 4  # stopped by the host


def test_host_silence_trips_heartbeat_and_reset_rearms():
    tg = _target(heartbeat_timeout=0.2)
    link = HostLink(tg, port=0).start()
    try:
        th, out = _run_in_thread(tg, ticks=20000, stop_on_fault=False)
        _wait(lambda: tg.ring is not None and tg.ring.count > 20)
        assert request(link.port, "status")["state"] == "RUN"  # attached
        _wait(lambda: tg.safety.state == 3)
        f = tg.safety.faults[0]
        assert f["cause"] == "heartbeat" and f["values"]["silent_s"] > 0.2
        assert request(link.port, "start")["ok"]  # queued, but a latched FAULT ignores it
        time.sleep(0.05)
        assert request(link.port, "status")["state"] == "FAULT"
        request(link.port, "reset")
        _wait(lambda: request(link.port, "status")["state"] == "ARMED")
        request(link.port, "quit")
        th.join(10.0)
    finally:
        link.close()
    assert out["res"]["u_cmd"][-1] == 0.0


def test_other_addresses_need_a_token():
    tg = _target()
    with pytest.raises(ehss.ParameterError, match="token"):
        HostLink(tg, address="0.0.0.0", port=0)
    link = HostLink(tg, port=0, token="s3cret").start()
    try:
        assert request(link.port, "status") == {"ok": False, "error": "bad or missing token"}
        assert request(link.port, "status", token="s3cret")["ok"]
    finally:
        link.close()
