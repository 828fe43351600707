"""The host application: a target's host link served to a browser page (``ehss host``).

::

    ehss rt run examples/bench.toml --backend mock --host-link 47011 --out out/rt   # target
    ehss host --link-port 47011                       # then open http://127.0.0.1:8765/

Transport
---------
* **Target -> application**: one TCP connection to the target's host link
  (:mod:`ehss.realtime.host`). While a page is open the application asks ``scope`` every
  ``1/rate`` s (20 Hz by default) for the ticks logged since its last request, decimated on the
  target into bins of ``bin`` ticks (min and max of each signal per bin: a one-tick spike
  still shows). The target answers in its link thread from the log ring; the tick itself does
  nothing for the host. The application keeps the last ``history_s`` seconds of bins for a
  page that connects later.
* **Application -> page**: one WebSocket (``/ws``), JSON text messages: ``hello`` (the role,
  the parameter table, the history), ``scope`` (each poll's bins, state, cause, faults, epoch
  and parameter changes), ``reply`` (to a command), ``link`` (the target link lost or back).
* **Page -> application**: ``{"id": N, "cmd": "arm" | "start" | "stop" | "reset" | "set" |
  "params" | "summary", ...}``; ``set`` carries ``"params": {"controller.k1": 150.0}``,
  ``reset`` of a latched FAULT needs ``"confirm": true`` (the page asks first).

Safety
------
* The server binds the loopback unless ``allow_remote`` and a ``token`` are given; HTTP and
  WebSocket requests whose ``Host`` is not one of the served names are refused (no DNS
  rebinding), and a WebSocket whose ``Origin`` is not this server's is refused (4403): no
  command from another origin.
* A client that is not on the loopback needs the token in the page's address
  (``?token=...``, refused with 4401 otherwise), and every command it sends carries it.
* **One page has control, the others are read-only**: the first page to connect may command;
  a second page connecting while it is open gets the scopes, the state and the log, and its
  commands are refused. Control is free again once that page closes (the next page to
  connect takes it; pages open at that moment stay read-only).
* Nothing is commanded without a message from the page (the page sends one only on a click).
* The application's polls are the target's heartbeat only while the controlling page is
  open (a read-only page's polls carry ``"heartbeat": false``): a closed page, or a lost
  connection to the target, leaves the target without a host and its heartbeat check trips
  FAULT exactly as a silent ``ehss rt monitor`` host does.
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import ipaddress
import json
import math
import time
from importlib.resources import files

from starlette.applications import Starlette
from starlette.middleware import Middleware
from starlette.middleware.trustedhost import TrustedHostMiddleware
from starlette.responses import HTMLResponse
from starlette.routing import Mount, Route, WebSocketRoute
from starlette.staticfiles import StaticFiles
from starlette.websockets import WebSocket, WebSocketDisconnect, WebSocketState

LOOPBACK = ("127.0.0.1", "localhost", "::1")
#: page commands forwarded to the target (control) and those any page may send (read)
CONTROL = ("arm", "start", "stop", "reset", "set")
READ = ("params", "summary")
MAX_MESSAGE = 8192  # bytes of one page message
MAX_SET = 32  # parameters in one set


class LinkLost(Exception):
    """The target's host link did not answer (gone, refused, timed out)."""


class TargetLink:
    """An asyncio client of a target's host link: one connection, one request at a time,
    reconnected on the next call after a failure."""

    def __init__(self, port: int, address: str = "127.0.0.1", token: str | None = None,
                 timeout: float = 2.0):
        self.port, self.address, self.token, self.timeout = port, address, token, timeout
        self._rw = None
        self._lock = None

    async def call(self, msg: dict) -> dict:
        if self._lock is None:
            self._lock = asyncio.Lock()
        async with self._lock:
            if self.token:
                msg = {**msg, "token": self.token}
            try:
                if self._rw is None:
                    self._rw = await asyncio.wait_for(
                        asyncio.open_connection(self.address, self.port, limit=1 << 24),
                        self.timeout)
                r, w = self._rw
                w.write(json.dumps(msg).encode() + b"\n")
                await w.drain()
                line = await asyncio.wait_for(r.readline(), self.timeout)
                if not line:
                    raise ConnectionError("the target closed the link")
                return json.loads(line)
            except (OSError, TimeoutError, ValueError, ConnectionError) as exc:
                await self._drop()
                raise LinkLost(f"target link {self.address}:{self.port}: "
                               f"{exc or type(exc).__name__}") from None

    async def _drop(self) -> None:
        if self._rw is not None:
            w = self._rw[1]
            self._rw = None
            with contextlib.suppress(Exception):
                w.close()

    async def close(self) -> None:
        await self._drop()


def _is_loopback(host: str | None) -> bool:
    if host in LOOPBACK:
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


class Page:
    def __init__(self, ws: WebSocket, control: bool, remote: bool):
        self.ws, self.control, self.remote = ws, control, remote


class HostApp:
    """The ASGI application (:attr:`app`) of one target link (see the module docstring).

    Parameters: ``link`` (a :class:`TargetLink` or anything with ``async call(dict) ->
    dict``), ``token`` (required from clients not on the loopback), ``hosts`` (the names the
    server is reached by, besides the loopback's), ``bin`` (ticks per scope bin), ``rate``
    (polls per second), ``history_s`` (seconds of bins kept for a page that connects later).
    """

    def __init__(self, link, *, token: str | None = None, hosts: tuple[str, ...] = (),
                 bin: int = 10, rate: float = 20.0, history_s: float = 30.0):
        if isinstance(bin, bool) or not isinstance(bin, int) or bin < 1:
            raise ValueError(f"bin must be an integer >= 1 tick, got {bin!r}")
        if not (math.isfinite(rate) and 0 < rate <= 100):
            raise ValueError(f"rate must be in (0, 100] polls/s, got {rate!r}")
        self.link = link
        self.token = token
        self.hosts = tuple(LOOPBACK) + tuple(h for h in hosts if h not in LOOPBACK)
        self.bin = bin
        self.period = 1.0 / rate
        self.history_s = history_s
        self.pages: list[Page] = []
        self.params: dict | None = None
        self.last: dict | None = None  # the last scope reply (state, faults, epoch)
        self.history: collections.deque = collections.deque()
        self.next_row = None  # None: start from the newest bins the target has
        self.link_ok = True
        self._poller: asyncio.Task | None = None
        static = files("ehss.host") / "static"
        self.index_html = (static / "index.html").read_text(encoding="utf-8")
        self.app = Starlette(
            routes=[Route("/", self.index), WebSocketRoute("/ws", self.websocket),
                    Mount("/static", StaticFiles(packages=[("ehss.host", "static")]),
                          name="static")],
            middleware=[Middleware(TrustedHostMiddleware, allowed_hosts=list(self.hosts))])

    # -------------------------------------------------------------- HTTP
    async def index(self, request) -> HTMLResponse:
        return HTMLResponse(self.index_html, headers={
            "Cache-Control": "no-store",
            "Content-Security-Policy": "default-src 'self'; connect-src 'self'; "
                                       "style-src 'self' 'unsafe-inline'",
            "X-Frame-Options": "DENY"})

    # -------------------------------------------------------------- admission
    def refusal(self, ws: WebSocket) -> tuple[int, str] | None:
        """Why this WebSocket is refused (code, reason), or None."""
        host = ws.headers.get("host", "")
        name = host.rsplit(":", 1)[0] if not host.startswith("[") else host[1:].split("]")[0]
        if name not in self.hosts:
            return 4403, f"host {host!r} is not served here"
        origin = ws.headers.get("origin")
        if origin is None or origin != f"http://{host}":
            return 4403, f"origin {origin!r} refused: only http://{host} may connect"
        client = ws.client.host if ws.client else None
        if not _is_loopback(client):
            if not self.token:
                return 4401, "not on the loopback, and this server has no token"
            if ws.query_params.get("token") != self.token:
                return 4401, "bad or missing token"
        return None

    # -------------------------------------------------------------- the page
    async def websocket(self, ws: WebSocket) -> None:
        why = self.refusal(ws)
        if why is not None:
            await ws.close(code=why[0], reason=why[1])
            return
        await ws.accept()
        control = not any(p.control for p in self.pages)
        page = Page(ws, control, not _is_loopback(ws.client.host if ws.client else None))
        self.pages.append(page)
        try:
            await self._hello(page)
            if self._poller is None or self._poller.done():
                self._poller = asyncio.create_task(self._poll())
            while True:
                try:
                    text = await ws.receive_text()
                except KeyError:  # a binary frame
                    await self._send(page, {"type": "reply", "id": None, "ok": False,
                                            "error": "send JSON text messages"})
                    continue
                reply = await self.command(page, text)
                await self._send(page, {"type": "reply", **reply})
        except (WebSocketDisconnect, RuntimeError):
            pass
        finally:
            self.pages.remove(page)
            if not self.pages and self._poller is not None:
                self._poller.cancel()
                with contextlib.suppress(asyncio.CancelledError, Exception):
                    await self._poller
                self._poller = None

    async def _hello(self, page: Page) -> None:
        try:
            if self.params is None:
                self.params = await self.link.call({"cmd": "params", "heartbeat": page.control})
        except LinkLost as exc:
            self.link_ok = False
            await self._send(page, {"type": "link", "ok": False, "error": str(exc)})
        await self._send(page, {"type": "hello", "role": "control" if page.control else "view",
                                "params": self.params, "last": self.last,
                                "history": list(self.history), "bin": self.bin,
                                "rate": 1.0 / self.period, "history_s": self.history_s})

    async def _send(self, page: Page, msg: dict) -> bool:
        if page.ws.application_state != WebSocketState.CONNECTED:
            return False
        try:
            await asyncio.wait_for(page.ws.send_text(json.dumps(msg, default=str)), 2.0)
            return True
        except Exception:  # a page that cannot take it: it leaves at its next receive
            return False

    async def _poll(self) -> None:
        """Ask the target for the new bins every period while a page is open; the polls are
        its heartbeat only while the controlling page is open."""
        next_at = time.monotonic()
        while self.pages:
            beat = any(p.control for p in self.pages)
            since = self.next_row if self.next_row is not None else 2**62
            try:
                rep = await self.link.call({"cmd": "scope", "since": since, "bin": self.bin,
                                            "heartbeat": beat})
                if not self.link_ok:
                    self.link_ok = True
                    await self._broadcast({"type": "link", "ok": True})
            except LinkLost as exc:
                if self.link_ok:
                    self.link_ok = False
                    await self._broadcast({"type": "link", "ok": False, "error": str(exc)})
                await asyncio.sleep(0.5)
                continue
            if rep.get("ok"):
                self._keep(rep)
                await self._broadcast({"type": "scope", **rep})
            next_at += self.period
            delay = next_at - time.monotonic()
            if delay < 0:  # behind: no burst of catch-up polls
                next_at = time.monotonic()
                delay = 0.0
            await asyncio.sleep(delay)

    def _keep(self, rep: dict) -> None:
        self.next_row = rep.get("next", self.next_row)
        self.last = {k: v for k, v in rep.items() if k not in ("bins", "min", "max")}
        if rep.get("epoch") is not None and self.params is not None and \
                rep["epoch"] != self.params.get("epoch"):
            self.params = None  # stale: the next page (or a params request) refreshes it
        if rep["bins"]["t"]:
            self.history.append({"bins": rep["bins"], "min": rep["min"], "max": rep["max"]})
        keep = int(self.history_s / (self.bin * rep.get("Ts", 1e-3)))
        while sum(len(h["bins"]["t"]) for h in self.history) > keep + 200 and \
                len(self.history) > 1:
            self.history.popleft()

    async def _broadcast(self, msg: dict) -> None:
        for p in list(self.pages):
            await self._send(p, msg)

    # -------------------------------------------------------------- commands
    async def command(self, page: Page, text: str) -> dict:
        """One message of a page: validated here, then forwarded to the target (the target
        validates a parameter change like a config); returns the reply to send."""
        if len(text.encode()) > MAX_MESSAGE:
            return {"id": None, "ok": False, "error": f"message over {MAX_MESSAGE} bytes"}
        try:
            msg = json.loads(text)
        except ValueError:
            return {"id": None, "ok": False, "error": "not JSON"}
        if not isinstance(msg, dict):
            return {"id": None, "ok": False, "error": "a message is a JSON object"}
        mid = msg.get("id")
        if isinstance(mid, bool) or not (mid is None or isinstance(mid, int)):
            mid = None
        out = {"id": mid, "cmd": msg.get("cmd")}
        cmd = msg.get("cmd")
        if cmd not in CONTROL + READ:
            return {**out, "ok": False, "error": f"unknown cmd {cmd!r}; one of "
                                                 f"{', '.join(CONTROL + READ)}"}
        if page.remote and msg.get("token") != self.token:
            return {**out, "ok": False, "error": "bad or missing token"}
        if cmd in CONTROL and not page.control:
            return {**out, "ok": False, "error": "read-only page: another page has control "
                                                 "(close it, then reload this one)"}
        try:
            if cmd == "params":
                self.params = await self.link.call({"cmd": "params", "heartbeat": page.control})
                return {**out, "ok": True, "params": self.params}
            if cmd == "summary":
                return {**out, **await asyncio.to_thread(self.summary)}
            if cmd == "set":
                return {**out, **await self._set(msg.get("params"))}
            if cmd == "reset":
                st = await self.link.call({"cmd": "status"})
                if st.get("state") == "FAULT" and msg.get("confirm") is not True:
                    return {**out, "ok": False, "error": "reset after FAULT needs "
                                                         "confirmation (confirm: true)"}
            rep = await self.link.call({"cmd": cmd})
            return {**out, **rep}
        except LinkLost as exc:
            return {**out, "ok": False, "error": str(exc)}

    async def _set(self, params) -> dict:
        if not isinstance(params, dict) or not params or len(params) > MAX_SET:
            return {"ok": False, "error": f"set needs params: {{name: number}} (1 to {MAX_SET})"}
        if self.params is None:
            self.params = await self.link.call({"cmd": "params"})
        table = {r["name"]: r for r in self.params.get("params", [])}
        for name, v in params.items():
            row = table.get(name)
            if row is None:
                return {"ok": False, "error": f"{name}: no such parameter of this law"}
            if not row["tunable"]:
                return {"ok": False, "error": f"{name} is read-only: {row['reason']}"}
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                return {"ok": False, "error": f"{name}: a finite number, got {v!r}"}
        return await self.link.call({"cmd": "set", "params": params})

    def summary(self) -> dict:
        """The run's log folder and the metrics of what it holds so far (the paper's PE,
        RMSE, ...), loaded as a Result (:func:`ehss.realtime.runtime.load_rt_log`)."""
        folder = (self.params or {}).get("folder")
        if not folder:
            return {"ok": False, "error": "the target keeps its log in memory (no --out "
                                          "folder)"}
        from ehss.errors import EhssError
        from ehss.realtime.runtime import load_rt_log

        try:
            res = load_rt_log(folder)
            if len(res) < 3:
                return {"ok": False, "error": f"{folder}: no log chunk written yet"}
            m = res.metrics()
        except (EhssError, OSError, ValueError) as exc:
            return {"ok": False, "error": f"{folder}: {exc}"}
        clean = {k: (v if not isinstance(v, float) or math.isfinite(v) else None)
                 for k, v in m.items() if isinstance(v, int | float | str | bool)}
        return {"ok": True, "folder": str(folder), "rows": len(res), "status": res.status,
                "metrics": clean}


def app(link_port: int, link_address: str = "127.0.0.1", link_token: str | None = None,
        **kw) -> Starlette:
    """The ASGI application of the target link at ``link_address:link_port`` (for an ASGI
    server of one's own; ``ehss host`` serves it with uvicorn)."""
    return HostApp(TargetLink(link_port, link_address, link_token), **kw).app


__all__ = ["HostApp", "LinkLost", "TargetLink", "app"]
