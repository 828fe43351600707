"""The cold-start helper (ehss.studies.warmup): a second process is started only when the
cache is cold and not turned off, with this installation's sources; its job runs."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from ehss import _cache
from ehss.studies import warmup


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
    assert argv == [sys.executable, "-m", "ehss.studies.warmup"]
    src = Path(warmup.__file__).resolve().parents[2]
    assert kw["env"]["PYTHONPATH"].split(":")[0] == str(src)
    assert kw["env"]["NUMBA_CACHE_DIR"] == str(tmp_path)  # the same cache
    warmup.wait(proc)


def test_the_warmup_job_runs():
    warmup.compile_later_kernels()  # tiny runs: quick once compiled
