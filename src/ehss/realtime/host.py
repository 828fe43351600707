"""The host link: a TCP control port of the target (what xPC Target's host PC does over TCP/IP).

One JSON object per line each way. Requests (``"cmd"``):

``status``            the state, the faults, the counters
``arm``, ``start``, ``stop``, ``reset``
                      state requests, applied by the loop at its next tick boundary
``set``               ``{"cmd": "set", "params": {"controller.k1": 150.0}}``: validated like a
                      config (:meth:`ehss.realtime.runtime.Target.set_parameters`), refused
                      when it would change the law's structure, applied atomically at the next
                      tick boundary
``telemetry``         the latest logged tick: t, y_d, y, z1, u, state, lateness, compute time
                      (the host polls at the rate it wants: decimation is the host's)
``quit``              end the run at the next tick boundary (0 V is written)

Every request is a heartbeat: once a host has spoken, a silence longer than
``heartbeat_timeout`` trips FAULT ``heartbeat``. The port binds the loopback by default; any
other address needs a shared token, which every request then carries (``"token"``).
Replies: ``{"ok": true, ...}`` or ``{"ok": false, "error": "..."}``.
"""

from __future__ import annotations

import json
import socket
import threading
import time

from ehss import _layout as L
from ehss.errors import EhssError, ParameterError
from ehss.realtime.safety import STATE_NAMES

DEFAULT_PORT = 47011
LOOPBACK = ("127.0.0.1", "localhost", "::1")


class HostLink:
    """Serve ``target``'s control port on ``address:port`` (``port=0``: any free port)."""

    def __init__(self, target, address: str = "127.0.0.1", port: int = DEFAULT_PORT,
                 token: str | None = None):
        if address not in LOOPBACK and not token:
            raise ParameterError(f"the host link binds {address!r}, not the loopback: that "
                                 "needs a shared token (--token)", field="token")
        self.target = target
        self.token = token
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind((address, port))
        self.sock.listen(2)
        self.sock.settimeout(0.1)
        self.port = self.sock.getsockname()[1]
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, name="ehss-host-link", daemon=True)

    def start(self) -> HostLink:
        self._thread.start()
        return self

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.sock.close()

    def _serve(self) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = self.sock.accept()
            except (TimeoutError, OSError):
                continue
            threading.Thread(target=self._client, args=(conn,), daemon=True).start()

    def _client(self, conn: socket.socket) -> None:
        conn.settimeout(0.2)
        buf = b""
        with conn:
            while not self._stop.is_set():
                try:
                    chunk = conn.recv(4096)
                except TimeoutError:
                    continue
                except OSError:
                    return
                if not chunk:
                    return
                buf += chunk
                if len(buf) > 65536:
                    return
                while b"\n" in buf:
                    line, buf = buf.split(b"\n", 1)
                    reply = self.handle(line)
                    try:
                        conn.sendall(json.dumps(reply, default=str).encode() + b"\n")
                    except OSError:
                        return

    def handle(self, line: bytes) -> dict:
        try:
            req = json.loads(line)
        except ValueError:
            return {"ok": False, "error": "not a JSON object"}
        if not isinstance(req, dict):
            return {"ok": False, "error": "not a JSON object"}
        if self.token and req.get("token") != self.token:
            return {"ok": False, "error": "bad or missing token"}
        tg = self.target
        tg.safety.heartbeat(time.monotonic_ns())
        cmd = req.get("cmd")
        try:
            if cmd in ("arm", "start", "stop", "reset", "quit"):
                tg.request(cmd)
                return {"ok": True, "queued": cmd}
            if cmd == "status":
                return {"ok": True, **tg.safety.summary()}
            if cmd == "set":
                params = req.get("params")
                if not isinstance(params, dict):
                    return {"ok": False, "error": "set needs params: {name: value}"}
                return {"ok": True, "queued": tg.set_parameters(params)}
            if cmd == "telemetry":
                return {"ok": True, **telemetry(tg)}
        except (ParameterError, EhssError) as exc:
            return {"ok": False, "error": str(exc)}
        return {"ok": False, "error": f"unknown cmd {cmd!r}; one of arm, start, stop, reset, "
                                      "quit, status, set, telemetry"}


def telemetry(target) -> dict:
    """The latest logged tick of a running target (empty before the first)."""
    ring = getattr(target, "ring", None)
    if ring is None or ring.count == 0:
        return {"state": STATE_NAMES[target.safety.state]}
    from ehss.realtime.tick import E_COMPUTE, E_LATE, E_TICK

    row = ring.buf[(ring.count - 1) % ring.rows].copy()
    x = L.NL
    return {"tick": int(row[x + E_TICK]), "t": float(row[L.L_T]),
            "state": STATE_NAMES[target.safety.state], "y_d": float(row[L.L_YD]),
            "y": float(row[L.L_X1]), "z1": float(row[L.L_X1] - row[L.L_YD]),
            "u": float(row[L.L_U]), "lateness_s": float(row[x + E_LATE]),
            "compute_s": float(row[x + E_COMPUTE]),
            "faults": [f"{f['cause']}@{f['tick']}" for f in target.safety.faults]}


def request(port: int, cmd: str, address: str = "127.0.0.1", token: str | None = None,
            timeout: float = 2.0, **fields) -> dict:
    """One request to a host link; returns the reply (a small client for tests and
    ``ehss rt monitor``)."""
    msg = {"cmd": cmd, **fields}
    if token:
        msg["token"] = token
    with socket.create_connection((address, port), timeout=timeout) as s:
        s.sendall(json.dumps(msg).encode() + b"\n")
        buf = b""
        while b"\n" not in buf:
            chunk = s.recv(65536)
            if not chunk:
                break
            buf += chunk
    return json.loads(buf.split(b"\n", 1)[0])


__all__ = ["DEFAULT_PORT", "HostLink", "request", "telemetry"]
