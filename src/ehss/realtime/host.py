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
``scope``             ``{"cmd": "scope", "since": ROW, "bin": N}``: the logged ticks from row
                      ``since`` on, decimated into bins of N ticks, the minimum and the maximum
                      of each scope signal per bin (:data:`SCOPE_SIGNALS`; a spike is never
                      hidden), with the state, the latched cause, the faults, the parameter
                      epoch and its changes (:func:`scope`). Computed in the link's thread
                      from the log ring when the host asks, just after a tick's row is
                      committed (:func:`after_commit`): the tick never pushes anything
``params``            the law's parameters: value, unit, valid range, tunable or read-only
                      with the reason (:func:`parameter_table`), the epoch and its changes
``inject``            ``{"cmd": "inject", "kind": "nan"}`` (``wire_break`` or ``over_range``
                      with ``channel``, ``stall``; ``clear`` ends them): the in-process mock
                      bench injects that fault from its next tick, as ``ehss bench serve
                      --inject`` does;
                      only when the target was started with ``allow_inject`` (``ehss rt
                      run --backend mock --allow-inject``), refused otherwise
``quit``              end the run at the next tick boundary (0 V is written)

Every request is a heartbeat, except one that carries ``"heartbeat": false`` (a read-only
viewer's poll): once a host has spoken, a silence longer than ``heartbeat_timeout`` trips FAULT
``heartbeat``. The port binds the loopback by default; any
other address needs a shared token, which every request then carries (``"token"``).
Replies: ``{"ok": true, ...}`` or ``{"ok": false, "error": "..."}``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import socket
import threading
import time
from pathlib import Path

import numpy as np

from ehss.core import layout as L
from ehss.errors import EhssError, ParameterError
from ehss.realtime.safety import CAUSES, STATE_NAMES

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
        if req.get("heartbeat", True) is not False:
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
            if cmd == "scope":
                since, nbin = req.get("since", 0), req.get("bin", 1)
                for name, v in (("since", since), ("bin", nbin)):
                    if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                        return {"ok": False, "error": f"scope: {name} must be an integer >= 0"}
                after_commit(tg)
                return {"ok": True, **scope(tg, since, max(1, nbin))}
            if cmd == "params":
                return {"ok": True, **parameter_table(tg)}
            if cmd == "inject":
                return inject(tg, req.get("kind"), req.get("channel", 0))
        except (ParameterError, EhssError) as exc:
            return {"ok": False, "error": str(exc)}
        return {"ok": False, "error": f"unknown cmd {cmd!r}; one of arm, start, stop, reset, "
                                      "quit, status, set, telemetry, scope, params, inject"}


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


#: the scope signals of :func:`scope`: (name, unit, source) with source a log column (the
#: simulator's ``L_*`` or the target's ``E_*`` after them) or ``'z1'``, the tracking error the
#: safety layer checks against k_b (the measured position minus y_d)
def _scope_signals():
    from ehss.realtime import tick as tk

    x = L.NL
    return (("y_d", "m", L.L_YD), ("x1", "m", L.L_X1), ("y_measured", "m", L.L_Y1M),
            ("z1", "m", "z1"), ("u", "V", x + tk.E_UCMD), ("p_L", "Pa", L.L_X3),
            ("p_L_measured", "Pa", L.L_Y3M), ("Delta_hat1", "m/s^2", L.L_DH1),
            ("Delta_hat2", "Pa/s", L.L_DH2), ("lateness", "s", x + tk.E_LATE),
            ("compute_time", "s", x + tk.E_COMPUTE), ("state", "", x + tk.E_STATE),
            ("param_epoch", "", x + tk.E_EPOCH))


SCOPE_SIGNALS = _scope_signals()
#: at most this many bins in one scope reply (a host that lagged gets the newest ones), and
#: the ticks a host that asks from past the end (a new one) gets first: the reply's cost in
#: the link's thread stays small, since that thread shares the interpreter with the loop
MAX_BINS = 500
FIRST_TICKS = 1000


def _scope_columns():
    from ehss.realtime import tick as tk

    cols = [src for _, _, src in SCOPE_SIGNALS if src != "z1"]
    return np.array(cols + [L.L_T, L.NL + tk.E_TICK]), [n for n, _, s in SCOPE_SIGNALS
                                                        if s != "z1"]


_COLS, _NAMES = _scope_columns()
_IY, _IYD = _NAMES.index("y_measured"), _NAMES.index("y_d")


def _listed(a: np.ndarray) -> list:
    out = a.tolist()
    if not np.isfinite(a).all():  # JSON has no NaN: null
        out = [v if math.isfinite(v) else None for v in out]
    return out


def _listed2(a: np.ndarray) -> list:
    if np.isfinite(a).all():
        return a.tolist()
    return [[v if math.isfinite(v) else None for v in row] for row in a.tolist()]


def after_commit(target, poll_s: float = 1e-4) -> None:
    """Wait (at most two periods) until the loop commits its next row: its tick's work is then
    done and it sleeps until the next deadline, so the link's work that follows (a scope, its
    JSON) falls into the loop's idle part of the period instead of on a tick. The loop is
    not told anything; this thread only reads the ring's row count."""
    ring = getattr(target, "ring", None)
    if ring is None or not target.settings.paced:
        return
    c0 = ring.count
    end = time.monotonic() + 2.0 * target.Ts
    while ring.count == c0 and time.monotonic() < end:
        time.sleep(poll_s)


def scope(target, since: int, nbin: int) -> dict:
    """The ticks logged from ring row ``since`` on in whole bins of ``nbin`` ticks: per bin its
    first tick and time, and the min and max of each of :data:`SCOPE_SIGNALS` (NaN ignored
    within a bin, null when the whole bin is NaN). ``next`` is the row to ask from next time
    (the first row of the bin not yet complete). Rows the ring no longer holds safely are
    skipped (``skipped``); at most :data:`MAX_BINS` bins are returned (the newest); a ``since``
    past the end (a new host) starts :data:`FIRST_TICKS` before it. Runs in the caller's
    thread on a copy of the ring's committed rows: the loop only ever commits rows, never
    waits for this."""
    tg = target
    sf = tg.safety
    lim = sf.limits
    out = {"state": STATE_NAMES[sf.state], "cause": CAUSES[sf.cause],
           "fault_tick": int(sf.fault_tick), "faults": list(sf.faults),
           "epoch": int(tg.epoch), "param_log": list(tg.param_log[-50:]),
           "Ts": float(tg.Ts), "bin": int(nbin), "running": tg.ring is not None,
           "limits": {"kb": float(lim.kb), "u_min": float(lim.u_min),
                      "u_max": float(lim.u_max), "on_barrier": lim.on_barrier}}
    ring = tg.ring
    count = 0 if ring is None else ring.count
    if count == 0:
        empty = {name: [] for name, _, _ in SCOPE_SIGNALS}
        return {**out, "next": 0, "skipped": 0, "tick": None, "t": None,
                "bins": {"tick": [], "t": []}, "min": empty, "max": dict(empty)}
    # rows below count - rows/2 may be reused by the loop once the writer has flushed them
    oldest = max(0, count - ring.rows // 2)
    if since > count:  # a new host (or a new run): the last FIRST_TICKS
        since = max(oldest, count - FIRST_TICKS)
    start = max(since, oldest)
    nb = (count - start) // nbin
    if nb > MAX_BINS:
        start += (nb - MAX_BINS) * nbin
        nb = MAX_BINS
    stop = start + nb * nbin
    idx = np.arange(start, stop) % ring.rows
    v = ring.buf[idx[:, None], _COLS]  # a copy of the columns of those rows
    last = ring.buf[(count - 1) % ring.rows, _COLS[-2:]]
    out.update(next=int(stop), skipped=int(start - since), tick=int(last[1]),
               t=float(last[0]))
    v = v.reshape(nb, nbin, len(_COLS))
    z1 = v[:, :, _IY] - v[:, :, _IYD]
    with np.errstate(invalid="ignore"):
        lo = np.fmin.reduce(v, axis=1).T  # fmin/fmax: NaN only where the whole bin is NaN
        hi = np.fmax.reduce(v, axis=1).T
        zlo, zhi = np.fmin.reduce(z1, axis=1), np.fmax.reduce(z1, axis=1)
    n = len(_NAMES)
    los, his = _listed2(lo[:n]), _listed2(hi[:n])  # one list per signal
    mins, maxs = dict(zip(_NAMES, los, strict=True)), dict(zip(_NAMES, his, strict=True))
    mins["z1"], maxs["z1"] = _listed(zlo), _listed(zhi)
    out["bins"] = {"tick": v[:, 0, -1].astype(np.int64).tolist(), "t": _listed(v[:, 0, -2])}
    out["min"], out["max"] = mins, maxs
    return out


def _probe(comp, name: str, value):
    """Whether ``comp`` accepts ``name = value`` (its dataclass validation)."""
    try:
        return dataclasses.replace(comp, **{name: value})
    except (ParameterError, EhssError, ValueError, TypeError):
        return None


def parameter_table(target) -> dict:
    """The law's parameters as a host shows them: per field of the controller and the observer
    its value, unit and description (from the component's declared slots), the valid range
    the component's own validation gives (probed: ``> 0``, ``>= 0`` or any finite value), and
    whether ``set`` may change it while running; a read-only one says why (not a number: it
    selects the law; a number that changes the law's switches)."""
    sc = target.scenario
    _, I0, _, _ = sc.pack()
    rows = []
    for where, comp in (("controller", sc.controller), ("observer", sc.observer)):
        if comp is None:
            continue
        slots = {}
        blocks = [getattr(comp, "params", None)]
        if where == "controller":
            from ehss.controllers.base import COMMON_P

            blocks.append(COMMON_P)
        for blk in blocks:
            for s_ in (blk.slots if blk is not None else ()):
                slots[s_.name] = s_
        for f in dataclasses.fields(comp):
            v = getattr(comp, f.name)
            sl = slots.get(f.name)
            row = {"name": f"{where}.{f.name}", "value": v if not isinstance(v, float) or
                   math.isfinite(v) else repr(v), "unit": sl.unit if sl else "",
                   "doc": sl.doc if sl else "", "tunable": False, "range": "", "reason": ""}
            if isinstance(v, bool) or not isinstance(v, int | float):
                row["reason"] = "not a number: it selects the law's structure"
            else:
                trial = _probe(comp, f.name, v * 1.01 + 1e-9 if v else 1e-3)
                new = None if trial is None else sc.replace(**{where: trial})
                if new is not None and not np.array_equal(new.pack()[1], I0):
                    row["reason"] = "changes the law's switches (its structure)"
                else:
                    row["tunable"] = True
                    neg, zero = _probe(comp, f.name, -1.0), _probe(comp, f.name, 0.0)
                    row["range"] = ("> 0" if neg is None and zero is None else ">= 0"
                                    if neg is None else "finite")
            rows.append(row)
    folder = getattr(target, "folder", None)
    return {"params": rows, "epoch": int(target.epoch),
            "param_log": list(target.param_log[-50:]),
            "folder": None if folder is None else str(Path(folder).resolve())}


def inject(target, kind, channel=0) -> dict:
    """Have the in-process mock bench inject ``kind`` from its next tick (see the module
    docstring); refused unless the target allows it and its backend is the mock."""
    from ehss.realtime.bench import CHANNEL_KINDS, INJECTION_KINDS, Injection

    core = getattr(target.backend, "core", None)
    if not getattr(target, "allow_inject", False) or core is None:
        return {"ok": False, "error": "inject needs the mock backend started with "
                                      "--allow-inject"}
    if kind == "clear":  # the bench's faults cleared (before a reset and a new start)
        core.injections = ()
        return {"ok": True, "injected": "clear"}
    if kind not in INJECTION_KINDS or isinstance(channel, bool) or channel not in (0, 1, 2):
        return {"ok": False, "error": f"inject: kind is {', '.join(INJECTION_KINDS)} or "
                                      "clear, channel 0-2"}
    inj = Injection(kind, int(core.tick) + 1, int(channel) if kind in CHANNEL_KINDS else 0)
    core.injections = (*core.injections, inj)  # one reference store: the loop sees it whole
    return {"ok": True, "injected": kind, "from_bench_tick": inj.tick}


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


__all__ = ["DEFAULT_PORT", "FIRST_TICKS", "MAX_BINS", "SCOPE_SIGNALS", "HostLink", "inject",
           "parameter_table", "request", "scope", "telemetry"]
