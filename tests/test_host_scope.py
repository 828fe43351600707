"""The target's side of the browser host (ehss.realtime.host): ``scope`` decimates the log ring
into min/max bins that agree with the saved log (a one-tick spike still shows), ``params``
lists the law's parameters with units, ranges and the read-only reason, ``inject`` is refused
unless allowed on the mock, and a request with ``"heartbeat": false`` attaches no host."""

import numpy as np

import ehss
from ehss.realtime.bench import BenchCore
from ehss.realtime.host import (
    FIRST_TICKS,
    MAX_BINS,
    HostLink,
    inject,
    parameter_table,
    request,
    scope,
)
from ehss.realtime.links import MockBackend
from ehss.realtime.runtime import RtSettings, Target


def _target():
    sc = ehss.Scenario(
        controller=ehss.BC.paper_experiment(feed="measured"), plant=ehss.Plant(input="valve"),
        sim=ehss.SimSettings(duration=2.0, dt=1e-4, mode="sampled", Ts=1e-3), seed=3,
        bench=ehss.plant.Bench())
    rt = {"paced": False, "overrun_limit": 1e9, "link_error_limit": 1e9}
    return Target(sc, RtSettings.from_table(rt, sc), MockBackend(BenchCore(sc)))


def test_scope_bins_are_the_logs_min_and_max():
    tg = _target()
    assert scope(tg, 0, 10)["bins"]["t"] == []  # before the run: nothing, no error
    res = tg.run(ticks=1234)
    s = scope(tg, 0, 10)
    assert s["next"] == 1230 and len(s["bins"]["t"]) == 123  # whole bins only
    assert s["state"] == "STOPPED" and s["tick"] == 1233
    u = res["u_cmd"][:1230].reshape(123, 10)
    np.testing.assert_array_equal(s["min"]["u"], u.min(axis=1))
    np.testing.assert_array_equal(s["max"]["u"], u.max(axis=1))
    z1 = (res["y_measured"] - res["y_d"])[:1230].reshape(123, 10)
    np.testing.assert_allclose(s["max"]["z1"], z1.max(axis=1), rtol=0, atol=1e-15)
    assert s["bins"]["tick"][:3] == [0, 10, 20] and s["limits"]["u_max"] == 10.0
    # from a row on: the rest, in bins; the incomplete bin waits for the next request
    s2 = scope(tg, 1200, 7)
    assert s2["bins"]["tick"] == [1200, 1207, 1214, 1221] and s2["next"] == 1228
    # a one-tick spike is never hidden by the decimation
    row = tg.ring.buf[505]
    from ehss.core import layout as L
    from ehss.realtime.tick import E_LATE

    row[L.NL + E_LATE] = 0.123
    assert max(scope(tg, 0, 100)["max"]["lateness"]) == 0.123
    # bins of one tick are the log itself; a host that lagged gets the newest MAX_BINS bins
    # and is told what it skipped
    s3 = scope(tg, 0, 1)
    assert len(s3["bins"]["t"]) == MAX_BINS and s3["skipped"] == 1234 - MAX_BINS
    np.testing.assert_array_equal(s3["max"]["u"], res["u_cmd"][-MAX_BINS:])
    # a new host (since past the end) starts FIRST_TICKS back
    s4 = scope(tg, 2**62, 10)
    assert s4["bins"]["tick"][0] == 1234 - FIRST_TICKS and s4["next"] == 1234


def test_parameter_table_and_inject_rules():
    tg = _target()
    rows = {r["name"]: r for r in parameter_table(tg)["params"]}
    assert rows["controller.k1"]["tunable"] and rows["controller.k1"]["range"] == "> 0"
    assert rows["controller.k1"]["unit"] == "1/s"
    assert rows["controller.velocity_tau"]["range"] == ">= 0"
    assert not rows["controller.feed"]["tunable"] and "structure" in rows["controller.feed"][
        "reason"]
    assert "allow-inject" in inject(tg, "nan")["error"]
    tg.allow_inject = True
    assert not inject(tg, "melt")["ok"] and not inject(tg, "wire_break", 7)["ok"]
    assert inject(tg, "wire_break", 1)["ok"] and len(tg.backend.core.injections) == 1
    assert inject(tg, "clear")["ok"] and tg.backend.core.injections == ()


def test_a_request_without_heartbeat_attaches_no_host():
    tg = _target()
    link = HostLink(tg, port=0).start()
    try:
        assert request(link.port, "scope", since=0, bin=5, heartbeat=False)["ok"]
        assert not tg.safety.host_attached
        assert not request(link.port, "scope", since=-1, heartbeat=False)["ok"]
        assert not request(link.port, "scope", bin="x", heartbeat=False)["ok"]
        assert request(link.port, "params")["ok"] and tg.safety.host_attached
    finally:
        link.close()
