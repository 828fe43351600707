"""The built docs site as a reader's browser shows it: headless Chromium (Debian's package,
driven over CDP as in ``tests/test_report_render.py``) opens the index, a tutorial and a
gallery page from a loopback HTTP server and fails on any console error (a script error, a
resource that did not load) or an image that did not load.

Needs the site built by ``make docs`` (``docs/_build/html``). Without it, or without Chromium,
the tests skip saying why, unless ``EHSS_DOCS_BUILT=1`` (what ``.ci/run`` sets after
``make docs``), where a missing site or browser fails.
"""

from __future__ import annotations

import functools
import json
import os
import threading
import time
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import pytest

from ehss.host.browser import Browser, find_chromium

SITE = Path(__file__).resolve().parents[1] / "docs" / "_build" / "html"
REQUIRED = os.environ.get("EHSS_DOCS_BUILT") == "1"


def _need(ok: bool, why: str) -> None:
    if not ok:
        if REQUIRED:
            pytest.fail(why)
        pytest.skip(why)


class _Quiet(SimpleHTTPRequestHandler):
    def log_message(self, *args):  # the test reports what failed, not every request
        pass


class _Reader(Browser):
    """The project's CDP driver, also recording the console's own entries (failed loads,
    CSP and security errors are reported there, not through console.* calls)."""

    def __init__(self, **kw):
        self.log: list[dict] = []
        self.failed: list[str] = []
        super().__init__(**kw)
        self.call("Log.enable", session=True)
        self.call("Network.enable", session=True)

    def on_event(self, m: dict) -> None:  # (Browser.call hands it every event)
        method, p = m.get("method"), m.get("params", {})
        if method == "Log.entryAdded":
            self.log.append(p["entry"])
        elif method == "Runtime.consoleAPICalled":
            self.log.append({"level": "error" if p.get("type") in ("error", "assert")
                             else p.get("type"), "source": "console-api",
                             "text": " ".join(str(a.get("value", a.get("description", "")))
                                              for a in p.get("args", []))})
        elif method == "Runtime.exceptionThrown":
            self.log.append({"level": "error", "source": "exception",
                             "text": json.dumps(p["exceptionDetails"])[:500]})
        elif method == "Network.loadingFailed":
            self.failed.append(f"{p.get('type')}: {p.get('errorText')}")
        elif method == "Network.responseReceived" and p["response"]["status"] >= 400:
            self.failed.append(f"{p['response']['status']} {p['response']['url']}")

    def settle(self, seconds: float = 1.0) -> None:
        """Let the page's events arrive (a no-op evaluation reads the socket)."""
        t0 = time.monotonic()
        while time.monotonic() - t0 < seconds:
            self.evaluate("1")
            time.sleep(0.05)


@pytest.fixture(scope="module")
def site():
    _need((SITE / "index.html").exists(), f"no built docs at {SITE} (run 'make docs')")
    handler = functools.partial(_Quiet, directory=str(SITE))
    server = ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{server.server_address[1]}"
    server.shutdown()
    server.server_close()


@pytest.fixture(scope="module")
def browser():
    _need(find_chromium() is not None, "no chromium on this machine (apt-get install chromium)")
    pytest.importorskip("websockets")
    with _Reader(width=1300, height=1000) as b:
        yield b


def _first_page(gallery: str) -> str:
    pages = sorted(p.name for p in (SITE / gallery).glob("*.html")
                   if p.name not in ("index.html", "sg_execution_times.html"))
    assert pages, f"no pages in {gallery}"
    return f"{gallery}/{pages[0]}"


def _with_images(gallery: str) -> str | None:
    """The first page of ``gallery`` that shows a figure of its script (None: none does)."""
    for p in sorted((SITE / gallery).glob("*.html")):
        text = p.read_text(encoding="utf-8")
        if p.name != "index.html" and ("sphx-glr-single-img" in text
                                       or "sphx-glr-multi-img" in text):
            return f"{gallery}/{p.name}"
    return None


def _read(browser: _Reader, url: str) -> dict:
    browser.log.clear()
    browser.failed.clear()
    browser.open(url)
    browser.wait_for("document.readyState === 'complete'", what=f"{url} to load")
    # images below the fold load lazily: ask for them all, then wait for every one to settle
    browser.evaluate("document.querySelectorAll('img').forEach(i => { i.loading = 'eager'; "
                     "i.scrollIntoView(); })")
    browser.wait_for("[...document.images].every(i => i.complete)", what="the images")
    browser.settle(1.0)
    images = browser.evaluate("[...document.images].map(i => [i.src, i.naturalWidth])")
    return {"errors": [e for e in browser.log if e.get("level") == "error"],
            "failed": list(browser.failed), "images": images,
            "title": browser.evaluate("document.title")}


@pytest.mark.parametrize("which", ["index", "tutorial", "gallery"])
def test_page_loads_cleanly(site, browser, which):
    if which == "index":
        page = "index.html"
    elif which == "tutorial":
        page = _with_images("auto_tutorials") or _first_page("auto_tutorials")
    else:
        page = _with_images("auto_examples")
        assert page, "no page of the examples gallery shows a figure"
    got = _read(browser, f"{site}/{page}")
    assert got["title"], page
    assert not got["errors"], f"{page}: console errors {got['errors']}"
    assert not got["failed"], f"{page}: failed loads {got['failed']}"
    broken = [src for src, w in got["images"] if not w]
    assert not broken, f"{page}: images that did not load: {broken}"
    if which == "gallery":
        figures = [src for src, _ in got["images"] if "/_images/sphx_glr_" in src]
        assert figures, f"{page}: no figure of the script is shown"


def test_math_renders_offline(site, browser):
    """The API pages' equations are typeset by the MathJax the build ships (no network)."""
    pages = sorted(p for p in (SITE / "reference").rglob("*.html")
                   if 'class="math' in p.read_text(encoding="utf-8"))
    assert pages, "no page of the reference has an equation"
    page = pages[0].relative_to(SITE).as_posix()
    got = _read(browser, f"{site}/{page}")
    assert not got["errors"] and not got["failed"], got
    browser.wait_for("document.querySelector('mjx-container') !== null", timeout=20,
                     what="MathJax to typeset the page")
