"""The host application (ehss.host.app) against bad input, through starlette's TestClient and a
real target (the in-process mock bench, paced, behind its TCP host link on the loopback):
malformed WebSocket messages, a set of an unknown or structural parameter, out-of-range values,
a second page (read-only: its commands are refused), tokens, origins and hosts; a reset of a
FAULT needs the page's confirmation; a read-only page's polls are no heartbeat."""

import json
import threading
import time

import pytest

pytest.importorskip("starlette", reason="ehss host needs the host extra (starlette, uvicorn)")
pytest.importorskip("httpx", reason="starlette's TestClient needs httpx")

from starlette.testclient import TestClient  # noqa: E402
from starlette.websockets import WebSocketDisconnect  # noqa: E402

import ehss  # noqa: E402
from ehss.host.app import HostApp, TargetLink  # noqa: E402
from ehss.realtime.bench import BenchCore  # noqa: E402
from ehss.realtime.host import HostLink, request  # noqa: E402
from ehss.realtime.links import MockBackend  # noqa: E402
from ehss.realtime.runtime import RtSettings, Target  # noqa: E402

BASE = "http://127.0.0.1:8765"
ORIGIN = {"origin": BASE}
WS = "ws://127.0.0.1:8765/ws"


class Running:
    """A paced mock target in a thread with its host link (port 0), waiting in ARMED."""

    def __init__(self, **rt):
        sc = ehss.Scenario(
            controller=ehss.BC.paper_experiment(feed="measured"),
            plant=ehss.Plant(input="valve"),
            sim=ehss.SimSettings(duration=600.0, dt=1e-4, mode="sampled", Ts=1e-3), seed=3,
            bench=ehss.plant.Bench())
        rt.setdefault("overrun_limit", 1e9)  # (the shared VM stalls: not the point here)
        rt.setdefault("link_error_limit", 1e9)
        rt.setdefault("max_missed", 10**6)
        rt.setdefault("heartbeat_timeout", 600.0)
        self.target = tg = Target(sc, RtSettings.from_table(rt, sc),
                                  MockBackend(BenchCore(sc)))
        self.link = HostLink(tg, port=0).start()
        self.port = self.link.port
        self.thread = threading.Thread(
            target=lambda: tg.run(ticks=600000, start=False, stop_on_fault=False),
            daemon=True)
        self.thread.start()
        _wait(lambda: tg.ring is not None and tg.ring.count > 20, "the loop")

    def close(self):
        request(self.port, "quit", heartbeat=False)
        self.thread.join(30.0)
        self.link.close()


def _wait(pred, what, timeout=60.0):
    t0 = time.monotonic()
    while not pred():
        assert time.monotonic() - t0 < timeout, f"timed out waiting for {what}"
        time.sleep(0.01)


@pytest.fixture(scope="module")
def running():
    r = Running()
    yield r
    r.close()


def _client(running, client=("127.0.0.1", 50000), **kw):
    host = HostApp(TargetLink(running.port), **kw)
    return host, TestClient(host.app, base_url=BASE, client=client)


def _reply(ws, mid=None, limit=500):
    """The next reply (to message ``mid`` when given), skipping scope messages."""
    for _ in range(limit):
        m = ws.receive_json()
        if m["type"] == "reply" and (mid is None or m["id"] == mid):
            return m
    raise AssertionError("no reply")


def _next_scope(ws, limit=500):
    for _ in range(limit):
        m = ws.receive_json()
        if m["type"] == "scope":
            return m
    raise AssertionError("no scope message")


def test_malformed_messages_are_answered_and_the_page_stays(running):
    _, client = _client(running)
    with client, client.websocket_connect(WS, headers=ORIGIN) as ws:
        hello = ws.receive_json()
        assert hello["type"] == "hello" and hello["role"] == "control"
        bad = ["{not json", "[1, 2]", "42", '"arm"', json.dumps({"cmd": "launch"}),
               json.dumps({"id": 1}), json.dumps({"cmd": "set", "params": [1]}),
               json.dumps({"cmd": "set", "params": {}}),
               json.dumps({"cmd": "set", "params": "controller.k1=5"}),
               json.dumps({"cmd": "arm", "pad": "x" * 10000})]
        for text in bad:
            ws.send_text(text)
            r = _reply(ws)
            assert r["ok"] is False and r["error"], text
        ws.send_bytes(b"\x00\x01")
        assert "JSON text" in _reply(ws)["error"]
        # after all that the page still works: a read and the scopes
        ws.send_text(json.dumps({"id": 7, "cmd": "params"}))
        r = _reply(ws, 7)
        assert r["ok"] and any(p["name"] == "controller.k1" for p in r["params"]["params"])
        assert _next_scope(ws)["state"] == "ARMED"
    assert running.target.safety.state == 1  # ARMED: nothing was commanded


@pytest.mark.parametrize("params,match", [
    ({"controller.nope": 1.0}, "no such parameter"),
    ({"plant.m": 500.0}, "no such parameter"),
    ({"controller.feed": 1.0}, "read-only: not a number"),
    ({"controller.use_estimates": 1}, "read-only"),
    ({"controller.k1": True}, "a finite number"),
    ({"controller.k1": "150"}, "a finite number"),
    ({"controller.k1": None}, "a finite number"),
    ({"controller.k1": float("nan")}, "a finite number"),
    ({"controller.k1": float("inf")}, "a finite number"),
    ({"controller.k1": -5.0}, "k1"),  # the target's validation (positive)
    ({"controller.k1": 0.0}, "k1"),
    ({"controller.velocity_tau": -1e-3}, "velocity_tau"),
    ({"controller.k2": 100.0, "controller.feed": 2.0}, "read-only"),  # all or nothing
])
def test_bad_sets_are_refused_and_change_nothing(running, params, match):
    _, client = _client(running)
    epoch = running.target.epoch
    k2 = running.target.scenario.controller.k2
    with client, client.websocket_connect(WS, headers=ORIGIN) as ws:
        ws.receive_json()
        ws.send_text(json.dumps({"id": 3, "cmd": "set", "params": params}))
        r = _reply(ws, 3)
        assert r["ok"] is False and match in r["error"], r
    time.sleep(0.05)  # (a queued change would apply at the next tick: none was queued)
    assert running.target.epoch == epoch and running.target._pending_params is None
    assert running.target.scenario.controller.k2 == k2


def test_a_good_set_reports_its_epoch_and_tick(running):
    _, client = _client(running)
    epoch = running.target.epoch
    with client, client.websocket_connect(WS, headers=ORIGIN) as ws:
        ws.receive_json()
        ws.send_text(json.dumps({"id": 4, "cmd": "set", "params": {"controller.k3": 111.0}}))
        assert _reply(ws, 4)["queued"] == {"controller.k3": 111.0}
        for _ in range(500):
            m = _next_scope(ws)
            if m["epoch"] == epoch + 1:
                break
        change = m["param_log"][-1]
        assert change["epoch"] == epoch + 1 and change["changes"] == {"controller.k3": 111.0}
        assert change["tick"] == running.target.param_log[-1]["tick"]


def test_a_second_page_is_read_only(running):
    host, client = _client(running)
    with client:
        with client.websocket_connect(WS, headers=ORIGIN) as first:
            assert first.receive_json()["role"] == "control"
            with client.websocket_connect(WS, headers=ORIGIN) as second:
                hello = second.receive_json()
                assert hello["role"] == "view"
                for i, msg in enumerate([{"cmd": "arm"}, {"cmd": "start"}, {"cmd": "stop"},
                                         {"cmd": "reset", "confirm": True},
                                         {"cmd": "set", "params": {"controller.k1": 140.0}}]):
                    second.send_text(json.dumps({"id": 10 + i, **msg}))
                    r = _reply(second, 10 + i)
                    assert r["ok"] is False and "read-only" in r["error"]
                # it still reads: the scopes and the parameter table
                assert _next_scope(second)["state"] == "ARMED"
                second.send_text(json.dumps({"id": 20, "cmd": "params"}))
                assert _reply(second, 20)["ok"]
                # and the first page still commands (arm while ARMED: queued, a no-op)
                first.send_text(json.dumps({"id": 21, "cmd": "arm"}))
                assert _reply(first, 21) == {"type": "reply", "id": 21, "cmd": "arm",
                                             "ok": True, "queued": "arm"}
        # control is free again once the controlling page has gone
        with client.websocket_connect(WS, headers=ORIGIN) as third:
            assert third.receive_json()["role"] == "control"
    assert running.target.safety.state == 1


def test_other_origins_and_hosts_are_refused(running):
    _, client = _client(running)
    with client:
        for headers in ({}, {"origin": "http://evil.example"}, {"origin": "null"},
                        {"origin": "http://127.0.0.1:9999"}, {"origin": "https://127.0.0.1:8765"}):
            with pytest.raises(WebSocketDisconnect) as e:
                with client.websocket_connect(WS, headers=headers) as ws:
                    ws.receive_json()
            assert e.value.code == 4403, headers
        # a DNS-rebinding name: refused for the page and for the WebSocket
        assert client.get("/", headers={"host": "evil.example:8765"}).status_code == 400
        assert client.get("/").status_code == 200
        assert client.get("/static/uPlot.iife.min.js").status_code == 200


def test_a_client_off_the_loopback_needs_the_token(running):
    _, client = _client(running, client=("192.0.2.7", 40000))
    with client:  # a server without a token refuses it
        with pytest.raises(WebSocketDisconnect) as e:
            with client.websocket_connect(WS + "?token=x", headers=ORIGIN) as ws:
                ws.receive_json()
        assert e.value.code == 4401
    _, client = _client(running, client=("192.0.2.7", 40000), token="s3cret")
    with client:
        for url in (WS, WS + "?token=wrong", WS + "?token="):
            with pytest.raises(WebSocketDisconnect) as e:
                with client.websocket_connect(url, headers=ORIGIN) as ws:
                    ws.receive_json()
            assert e.value.code == 4401, url
        with client.websocket_connect(WS + "?token=s3cret", headers=ORIGIN) as ws:
            assert ws.receive_json()["role"] == "control"
            ws.send_text(json.dumps({"id": 1, "cmd": "stop"}))  # no token in the command
            assert _reply(ws, 1)["error"] == "bad or missing token"
            ws.send_text(json.dumps({"id": 2, "cmd": "params", "token": "wrong"}))
            assert _reply(ws, 2)["error"] == "bad or missing token"
            ws.send_text(json.dumps({"id": 3, "cmd": "params", "token": "s3cret"}))
            assert _reply(ws, 3)["ok"]
    assert running.target.safety.state == 1  # nothing commanded


def test_reset_of_a_fault_needs_confirmation_and_viewers_are_no_heartbeat():
    r = Running(heartbeat_timeout=0.3)
    try:
        _, client = _client(r)
        with client:
            with client.websocket_connect(WS, headers=ORIGIN) as ctl:
                ctl.receive_json()
                with client.websocket_connect(WS, headers=ORIGIN) as view:
                    assert view.receive_json()["role"] == "view"
                    ctl.close()
                    # the controlling page has gone: the viewer's polls keep coming, but the
                    # target's host is silent and its heartbeat trips
                    _wait(lambda: r.target.safety.state == 3, "the heartbeat FAULT")
                    assert r.target.safety.faults[0]["cause"] == "heartbeat"
                    for _ in range(500):  # (scopes queued before the fault come first)
                        if _next_scope(view)["cause"] == "heartbeat":
                            break
                    else:
                        raise AssertionError("the viewer never saw the heartbeat FAULT")
            with client.websocket_connect(WS, headers=ORIGIN) as ctl:
                assert ctl.receive_json()["role"] == "control"
                ctl.send_text(json.dumps({"id": 1, "cmd": "reset"}))
                assert "confirm" in _reply(ctl, 1)["error"]
                time.sleep(0.05)
                assert r.target.safety.state == 3  # still latched
                ctl.send_text(json.dumps({"id": 2, "cmd": "reset", "confirm": True}))
                assert _reply(ctl, 2)["ok"]
                _wait(lambda: r.target.safety.state == 1, "ARMED after the reset")
    finally:
        r.close()


def test_a_lost_target_link_is_reported_to_the_page():
    r = Running()
    _, client = _client(r)
    with client, client.websocket_connect(WS, headers=ORIGIN) as ws:
        ws.receive_json()
        r.close()  # the target ends and its link closes
        for _ in range(500):
            m = ws.receive_json()
            if m["type"] == "link":
                break
        assert m["ok"] is False and "target link" in m["error"]
        ws.send_text(json.dumps({"id": 1, "cmd": "start"}))
        assert "target link" in _reply(ws, 1)["error"]


def test_ehss_host_serves_the_loopback_unless_told_otherwise(capsys):
    from ehss.cli.main import main

    assert main(["host", "--address", "0.0.0.0", "--port", "0"]) == 2
    assert main(["host", "--address", "0.0.0.0", "--allow-remote", "--port", "0"]) == 2
    assert "--allow-remote and --token" in capsys.readouterr().err
    from pathlib import Path

    cfg = str(Path(__file__).resolve().parents[1] / "examples" / "bench_rt.toml")
    assert main(["rt", "run", cfg, "--backend", "udp",
                 "--allow-inject"]) == 2  # inject is the mock's
