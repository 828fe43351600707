"""The compile notice of batches and studies (issue 24, 2): on a cold cache,
``simulate_batch`` and a study (``ehss.study.run_study``, ``ehss study run``) validate their
inputs, then announce each loop they compile once through logging (logger 'ehss') before it
compiles; a study shows it in its own progress bar (``ehss.core.notice.display``), and the CLI
prints it on stderr (nothing with ``-q``). Each cold run is a subprocess with an empty cache
folder of its own."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from _study_files import beta_e, comparison, study_head

# every record of logger 'ehss' with whether the continuous loop had compiled when it came
_PROBE = r"""
import logging, sys, json
records = []

class Probe(logging.Handler):
    def emit(self, record):
        from ehss.simulation import kernel
        records.append((record.getMessage(), len(kernel.simulate_continuous.signatures)))

log = logging.getLogger("ehss")
log.addHandler(Probe())
log.setLevel(logging.INFO)
import ehss
from ehss.errors import EhssError
"""

_BATCH = _PROBE + r"""
sim = ehss.SimSettings(duration="2 ms", dt="10 us")
items = [ehss.Scenario(sim=sim, seed=k) for k in range(3)]
try:  # a wrong input is refused before anything is announced or compiled
    ehss.simulate_batch(items + ["not a scenario"], lanes=False)
except EhssError as exc:
    records.append(("refused: " + str(exc), -1))
ehss.simulate_batch(items, lanes=False)
ehss.simulate_batch(items, lanes=False)  # compiled now: silent
from ehss.simulation import kernel
records.append(("signatures", len(kernel.simulate_continuous.signatures)))
print(json.dumps(records))
"""

_STUDY = _PROBE + r"""
from ehss.cli.study import load_study_config
from ehss.study import run_study
folder = sys.argv[1]
try:  # a bad spec is refused before anything is announced or compiled
    run_study(load_study_config(folder + "/bad.toml"), folder + "/out_bad")
except EhssError as exc:
    records.append(("refused: " + str(exc).splitlines()[0], -1))
run_study(load_study_config(folder + "/study.toml"), folder + "/out", report=False)
print(json.dumps(records))
"""


def _env(cache: Path) -> dict:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache), "EHSS_PROGRESS": "0"}
    env.pop("EHSS_DEBUG_LAWS", None)
    return env


def _run(code_or_argv, cache: Path, *args) -> subprocess.CompletedProcess:
    cache.mkdir(exist_ok=True)
    assert not any(cache.iterdir())  # an empty cache
    argv = ([sys.executable, "-c", code_or_argv, *args] if isinstance(code_or_argv, str)
            else code_or_argv)
    p = subprocess.run(argv, capture_output=True, text=True, env=_env(cache), timeout=900,
                       check=False)
    assert p.returncode == 0, p.stderr[-3000:]
    return p


def _study_files(d: Path) -> None:
    (d / "scenario.toml").write_text(comparison(0.004, delta1=False))
    (d / "study.toml").write_text(study_head(n=2, chunk_draws=2) + beta_e())
    (d / "bad.toml").write_text(study_head(n=2, chunk_draws=2) + beta_e(1.2, 0.8))


def _assert_one_notice(records: list, cache: Path) -> None:
    (msg, compiled_then), (done, compiled_after) = records
    assert msg.startswith("compiling the continuous-time loop, one time, about ")
    assert f"cached in {cache}" in msg
    assert compiled_then == 0  # emitted before the loop compiled
    assert done.startswith("compiled the continuous-time loop in ") and compiled_after == 1


@pytest.mark.slow
def test_a_cold_simulate_batch_logs_the_notice_once_before_compiling(tmp_path):
    cache = tmp_path / "cache"
    records = json.loads(_run(_BATCH, cache).stdout.strip().splitlines()[-1])
    refused, *rest, signatures = records
    assert refused[0].startswith("refused: ") and refused[1] == -1
    _assert_one_notice(rest, cache)  # once: the second batch says nothing
    assert signatures == ["signatures", 1]  # the runs took the loop compiled under the notice


@pytest.mark.slow
def test_a_cold_study_logs_the_notice_once_after_validating(tmp_path):
    _study_files(tmp_path)
    cache = tmp_path / "cache"
    records = json.loads(_run(_STUDY, cache, str(tmp_path)).stdout.strip().splitlines()[-1])
    refused, *rest = records
    assert refused[0].startswith("refused: ") and refused[1] == -1
    _assert_one_notice(rest, cache)
    assert (tmp_path / "out" / "results.parquet").exists()


@pytest.mark.slow
def test_ehss_study_run_prints_the_notice_on_stderr_and_q_silences_it(tmp_path):
    _study_files(tmp_path)
    p = _run([sys.executable, "-m", "ehss", "study", "run", str(tmp_path / "study.toml"),
              "--out", str(tmp_path / "out"), "--no-report"], tmp_path / "cache")
    lines = [ln for ln in p.stderr.splitlines() if "compil" in ln]
    assert len([ln for ln in lines if "ehss: compiling the continuous-time loop, one time"
                in ln]) == 1, p.stderr
    assert any("ehss: compiled the continuous-time loop in " in ln for ln in lines), p.stderr
    q = _run([sys.executable, "-m", "ehss", "study", "run", str(tmp_path / "study.toml"),
              "--out", str(tmp_path / "out_q"), "--no-report", "-q"], tmp_path / "cache_q")
    assert q.stderr == ""


def test_a_bad_study_is_refused_before_any_compile_notice(tmp_path):
    _study_files(tmp_path)
    p = subprocess.run([sys.executable, "-m", "ehss", "study", "run", str(tmp_path / "bad.toml"),
                        "--out", str(tmp_path / "out")], capture_output=True, text=True,
                       env=_env(tmp_path / "empty_cache"), timeout=300, check=False)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("ehss: error: ") and "compil" not in p.stderr


def test_a_study_shows_the_notice_in_its_bar(monkeypatch):
    """With its bar on, a study hands the notice's progress to the bar
    (ehss.core.notice.display) instead of a second line on stderr."""
    from ehss.core import notice

    class Fn:
        signatures: list = []

    shown = []
    monkeypatch.setattr(notice, "_announced", set())
    monkeypatch.setattr(notice, "will_compile", lambda fn: True)
    monkeypatch.setenv("EHSS_PROGRESS", "1")  # would draw its own line without the hook
    with notice.display(shown.append), notice.compiling(Fn, "the test loop", 3):
        assert shown == ["compiling the test loop (about 3 s)"]
    assert shown == ["compiling the test loop (about 3 s)", None]
    assert notice._display is None  # restored
