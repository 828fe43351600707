"""The cold-start helper (ehss.paper.warmup): a second process is started only when the
cache is cold and not turned off, with this installation's sources; its job runs."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

from ehss.core import cache as _cache
from ehss.paper import warmup


def test_no_second_process_when_warm_or_turned_off(monkeypatch):
    started = []
    monkeypatch.setattr(subprocess, "Popen", lambda *a, **k: started.append(a))
    monkeypatch.setattr(_cache, "is_cold", lambda: False)
    assert warmup.start() is None
    monkeypatch.setattr(_cache, "is_cold", lambda: True)
    monkeypatch.setenv("EHSS_WARMUP", "0")
    assert warmup.start() is None
    assert started == []
    warmup.wait(None)  # nothing to wait for


def test_second_process_runs_this_installations_warmup(monkeypatch, tmp_path):
    calls = []

    class FakePopen:
        def __init__(self, argv, **kw):
            calls.append((argv, kw))

        def wait(self, timeout=None):
            return 0

    monkeypatch.delenv("EHSS_WARMUP", raising=False)
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))  # an empty cache: cold
    monkeypatch.setattr(subprocess, "Popen", FakePopen)
    proc = warmup.start()
    assert isinstance(proc, FakePopen)
    (argv, kw), = calls
    assert argv == [sys.executable, "-m", "ehss.paper.warmup"]
    src = Path(warmup.__file__).resolve().parents[2]
    assert kw["env"]["PYTHONPATH"].split(":")[0] == str(src)
    assert kw["env"]["NUMBA_CACHE_DIR"] == str(tmp_path)  # the same cache
    assert kw["stdout"] is subprocess.PIPE  # where it says it is ready
    warmup.wait_ready(proc)  # (a process without that pipe: nothing to wait for)
    warmup.wait(proc)


def _child(code: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)


def test_wait_ready_returns_at_the_ready_line_or_the_exit():
    busy = _child(f"import time; print({warmup.READY!r}, flush=True); time.sleep(60)")
    t0 = time.monotonic()
    warmup.wait_ready(busy)  # ready, still compiling the integrator
    assert time.monotonic() - t0 < 30 and busy.poll() is None
    busy.kill()
    warmup.wait(busy)
    assert busy.stdout.closed
    silent = _child("print('something else')")  # exits without the line: go on
    warmup.wait_ready(silent)
    warmup.wait(silent)
    slow = _child("import time; time.sleep(60)")
    t0 = time.monotonic()
    warmup.wait_ready(slow, timeout=0.5)  # a timeout: go on (and compile what is missing)
    assert time.monotonic() - t0 < 30
    slow.kill()
    warmup.wait(slow)
    warmup.wait_ready(None)


def test_the_warmup_job_runs():
    said = []
    warmup.compile_later_kernels(lambda: said.append(1))  # tiny runs: quick once compiled
    assert said == [1]
