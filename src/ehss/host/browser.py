"""A minimal headless Chromium driven over the DevTools protocol (CDP), for the page's
end-to-end test and ``benchmarks/bench_host.py``: the system's ``chromium`` (Debian's
package; nothing is downloaded), one page, ``evaluate``, ``click``, ``screenshot``.

Needs ``websockets`` (the ``dev`` extra). :func:`find_chromium` says where the browser is,
or None.
"""

from __future__ import annotations

import base64
import json
import os
import re
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--no-first-run", "--no-default-browser-check", "--no-proxy-server",
         "--disable-extensions", "--mute-audio")


def find_chromium() -> str | None:
    for name in ("/usr/bin/chromium", "chromium", "chromium-browser"):
        path = shutil.which(name)
        if path:
            return path
    return None


class CdpError(RuntimeError):
    pass


class Browser:
    """A headless Chromium with one page (``with Browser() as b: b.open(url)``); ``cpus``:
    the CPUs it and every process it starts may run on (an affinity)."""

    def __init__(self, executable: str | None = None, width: int = 1500, height: int = 1250,
                 timeout: float = 30.0, cpus: set[int] | None = None):
        from websockets.sync.client import connect

        exe = executable or find_chromium()
        if exe is None:
            raise CdpError("no chromium on this machine")
        self._profile = tempfile.mkdtemp(prefix="ehss-chromium-")
        self.proc = subprocess.Popen(
            [exe, *FLAGS, f"--user-data-dir={self._profile}", "--remote-debugging-port=0",
             f"--window-size={width},{height}", "about:blank"],
            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
            preexec_fn=None if cpus is None else lambda: os.sched_setaffinity(0, cpus))
        url = None
        t0 = time.monotonic()
        while url is None:
            line = self.proc.stderr.readline()
            if not line:
                if self.proc.poll() is not None or time.monotonic() - t0 > timeout:
                    self.close()
                    raise CdpError("chromium did not start (no DevTools address)")
                continue
            m = re.search(r"DevTools listening on (ws://\S+)", line)
            if m:
                url = m.group(1)
        self._drain_stderr()
        self.ws = connect(url, max_size=None, open_timeout=timeout, proxy=None).__enter__()
        self._id = 0
        self.timeout = timeout
        self.console: list[str] = []  # (on_event may add to it from the first call on)
        target = self.call("Target.createTarget", {"url": "about:blank"})["targetId"]
        self.target_id = target
        self.session = self.call("Target.attachToTarget", {"targetId": target,
                                                           "flatten": True})["sessionId"]
        self.call("Page.enable", session=True)
        self.call("Runtime.enable", session=True)
        self.call("Emulation.setDeviceMetricsOverride", {"width": width, "height": height,
                                                         "deviceScaleFactor": 1,
                                                         "mobile": False}, session=True)

    def _drain_stderr(self) -> None:
        import threading

        def drain():
            for _ in self.proc.stderr:
                pass

        threading.Thread(target=drain, daemon=True).start()

    def call(self, method: str, params: dict | None = None, session: bool = False) -> dict:
        self._id += 1
        msg = {"id": self._id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = self.session
        self.ws.send(json.dumps(msg))
        deadline = time.monotonic() + self.timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise CdpError(f"{method}: no answer")
            m = json.loads(self.ws.recv(timeout=left))
            if m.get("id") == self._id:
                if "error" in m:
                    raise CdpError(f"{method}: {m['error']}")
                return m.get("result", {})
            self.on_event(m)

    def on_event(self, message: dict) -> None:
        """Handle a CDP event (a message that answers no call) that arrived while
        :meth:`call` waited for its answer: here the page's console messages and uncaught
        exceptions go into :attr:`console`. A subclass overrides it to record other events
        (those of the domains it enables, e.g. ``Log`` or ``Network``).

        Parameters
        ----------
        message : dict
            The event as CDP sent it: ``method`` and ``params``.
        """
        if message.get("method") == "Runtime.consoleAPICalled":
            self.console.append(" ".join(str(a.get("value", a.get("description", "")))
                                         for a in message["params"].get("args", [])))
        elif message.get("method") == "Runtime.exceptionThrown":
            self.console.append("exception: " + json.dumps(
                message["params"]["exceptionDetails"])[:500])

    def open(self, url: str) -> None:
        self.call("Page.navigate", {"url": url}, session=True)

    def evaluate(self, expr: str):
        r = self.call("Runtime.evaluate", {"expression": expr, "returnByValue": True,
                                           "awaitPromise": True}, session=True)
        if "exceptionDetails" in r:
            raise CdpError(f"{expr}: {r['exceptionDetails'].get('text')} "
                           f"{r['exceptionDetails'].get('exception', {}).get('description')}")
        return r.get("result", {}).get("value")

    def wait_for(self, expr: str, timeout: float = 30.0, what: str = ""):
        """Poll ``expr`` in the page until it is truthy; returns its value."""
        t0 = time.monotonic()
        while True:
            try:
                v = self.evaluate(expr)
            except CdpError:
                v = None
            if v:
                return v
            if time.monotonic() - t0 > timeout:
                raise CdpError(f"timed out waiting for {what or expr}")
            time.sleep(0.05)

    def click(self, element_id: str) -> None:
        """Click the element as a user does (a mouse press and release at its centre)."""
        box = self.evaluate(f"(() => {{ const e = document.getElementById({element_id!r});"
                            "e.scrollIntoView({block: 'center'});"
                            "const r = e.getBoundingClientRect();"
                            "return [r.x + r.width / 2, r.y + r.height / 2, e.disabled]; })()")
        if box[2]:
            raise CdpError(f"#{element_id} is disabled")
        for kind in ("mousePressed", "mouseReleased"):
            self.call("Input.dispatchMouseEvent", {"type": kind, "x": box[0], "y": box[1],
                                                   "button": "left", "clickCount": 1},
                      session=True)

    def type_into(self, element_id: str, text: str) -> None:
        self.evaluate(f"(() => {{ const e = document.getElementById({element_id!r});"
                      "e.focus(); e.value = ''; })()")
        self.call("Input.insertText", {"text": text}, session=True)

    def screenshot(self, path: str | os.PathLike) -> Path:
        data = self.call("Page.captureScreenshot", {"format": "png",
                                                    "captureBeyondViewport": False},
                         session=True)["data"]
        path = Path(path)
        path.write_bytes(base64.b64decode(data))
        return path

    def close_page(self) -> None:
        """Close the page (as a user closing the tab): its WebSocket goes away."""
        self.call("Target.closeTarget", {"targetId": self.target_id})

    def close(self) -> None:
        try:
            if getattr(self, "ws", None) is not None:
                self.ws.close()
        except Exception:
            pass
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        shutil.rmtree(self._profile, ignore_errors=True)

    def __enter__(self) -> Browser:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


__all__ = ["Browser", "CdpError", "find_chromium"]
