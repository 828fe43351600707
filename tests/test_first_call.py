"""The first call says what it does (ehss.core.notice): on a cold cache, a run validates its
inputs, then announces the compilation once through logging (logger 'ehss') before the loop
compiles; a warm cache says nothing. The CLI refuses a missing file without a compile notice;
``ehss cache warm`` compiles on purpose; ``ehss config schema`` exports a JSON Schema that the
examples satisfy."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# A subprocess (a cold process: nothing compiled in it yet) that records every log record of
# logger 'ehss' with whether the continuous loop was compiled when it was emitted.
_COLD = r"""
import logging, sys
records = []

class Probe(logging.Handler):
    def emit(self, record):
        from ehss.simulation import kernel
        records.append((record.getMessage(), len(kernel.simulate_continuous.signatures)))

log = logging.getLogger("ehss")
log.addHandler(Probe())
log.setLevel(logging.INFO)
import ehss
from ehss.errors import ParameterError
try:  # a wrong input is refused before anything is announced or compiled
    ehss.simulate(ehss.Scenario(sim=ehss.SimSettings(duration="2 ms", dt="1 mm")))
except ParameterError as exc:
    records.append(("refused: " + str(exc), -1))
ehss.simulate(ehss.Scenario(sim=ehss.SimSettings(duration="2 ms", dt="10 us")))
ehss.simulate(ehss.Scenario(sim=ehss.SimSettings(duration="2 ms", dt="10 us")))
import json
print(json.dumps(records))
"""


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("numba_cache")


def _env(cache: Path) -> dict:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache), "EHSS_PROGRESS": "0"}
    env.pop("EHSS_DEBUG_LAWS", None)
    return env


def _records(cache: Path) -> list:
    p = subprocess.run([sys.executable, "-c", _COLD], capture_output=True, text=True,
                       env=_env(cache), timeout=600, check=False)
    assert p.returncode == 0, p.stderr[-3000:]
    return json.loads(p.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_a_cold_first_simulate_logs_the_notice_before_compiling(cache_dir):
    assert not any(cache_dir.iterdir())  # an empty cache
    records = _records(cache_dir)
    refused, notice, done = records  # once: the second run says nothing
    assert refused[0].startswith("refused: dt: '1 mm' is a length") and refused[1] == -1
    msg, compiled_then = notice
    assert msg.startswith("compiling the continuous-time loop, one time, about ")
    assert f"cached in {cache_dir}" in msg
    assert compiled_then == 0  # emitted before the loop compiled
    assert done[0].startswith("compiled the continuous-time loop in ") and done[1] == 1


@pytest.mark.slow
def test_a_warm_cache_says_nothing_and_cache_warm_compiles_on_purpose(cache_dir):
    if not any(cache_dir.iterdir()):
        _records(cache_dir)  # run alone: warm it first
    records = _records(cache_dir)
    assert records[0][0].startswith("refused: ")
    assert records[1:] == []  # loaded from the disk cache: no notice
    p = subprocess.run([sys.executable, "-m", "ehss", "cache", "warm", "--json"],
                       capture_output=True, text=True, env=_env(cache_dir), timeout=600,
                       check=False)
    assert p.returncode == 0, p.stderr
    doc = json.loads(p.stdout)
    assert doc["warmed"][0]["what"] == "loops of the paper's ESMO-OCNCS example"
    assert doc["cold"] is False
    assert "compiling" not in p.stderr  # already warm


@pytest.mark.slow
def test_cache_warm_of_a_scenario_file_compiles_what_its_run_needs(tmp_path):
    """``ehss cache warm CONFIG`` (a bench PC before a session) compiles the loop of that
    scenario (here a plug-in controller's, in the default loop per scenario); the run of the
    file afterwards, in a new process, compiles nothing."""
    cache = tmp_path / "cache"
    env = {**_env(cache), "EHSS_LOOPS": "scenario"}
    config = str(ROOT / "examples" / "custom_controller.toml")
    p = subprocess.run([sys.executable, "-m", "ehss", "cache", "warm", config, "--json"],
                       capture_output=True, text=True, env=env, timeout=600, check=False,
                       cwd=ROOT)
    assert p.returncode == 0, p.stderr[-3000:]
    doc = json.loads(p.stdout)
    assert [w["what"] for w in doc["warmed"]] == [f"loops of {config}"]
    assert "compiling" in p.stderr  # it compiled, and said so
    p = subprocess.run([sys.executable, "-m", "ehss", "simulate", config, "--duration", "0.01",
                        "--out", str(tmp_path / "run"), "--no-figures"],
                       capture_output=True, text=True, env=env, timeout=600, check=False,
                       cwd=ROOT)
    assert p.returncode == 0, p.stderr[-3000:]
    assert "compiling" not in p.stderr, p.stderr


def test_a_missing_file_is_refused_before_any_compile_notice(tmp_path):
    p = subprocess.run([sys.executable, "-m", "ehss", "simulate", str(tmp_path / "nonexist.toml")],
                       capture_output=True, text=True, env=_env(tmp_path / "empty_cache"),
                       timeout=300, check=False)
    assert p.returncode == 2
    assert p.stderr.strip().splitlines() == [
        f"ehss: error: {tmp_path / 'nonexist.toml'}: no such file"]


def test_the_notice_module_announces_once_and_only_a_compile(caplog, monkeypatch):
    import logging

    from ehss.core import notice

    class Fn:  # a stand-in dispatcher: nothing compiled, no cache index
        signatures: list = []

    monkeypatch.setattr(notice, "_announced", set())
    monkeypatch.setattr(notice, "will_compile", lambda fn: not fn.signatures)
    with caplog.at_level(logging.INFO, logger="ehss"):
        with notice.compiling(Fn, "the test loop", 3):
            pass
        with notice.compiling(Fn, "the test loop", 3):  # once per process
            pass
        done = Fn()
        done.signatures = ["(float64,)"]
        with notice.compiling(done, "another loop", 3):  # compiled already: silent
            pass
    msgs = [r.getMessage() for r in caplog.records if r.name == "ehss"]
    assert len(msgs) == 2
    assert msgs[0].startswith("compiling the test loop, one time, about 3 s")
    assert msgs[1].startswith("compiled the test loop in ")


def test_config_schema_is_a_json_schema_the_examples_satisfy():
    jsonschema = pytest.importorskip("jsonschema")
    p = subprocess.run([sys.executable, "-m", "ehss", "config", "schema"], capture_output=True,
                       text=True, timeout=120, check=True)
    schema = json.loads(p.stdout)
    jsonschema.Draft202012Validator.check_schema(schema)
    validator = jsonschema.Draft202012Validator(schema)
    files = sorted((ROOT / "examples").glob("*.toml"))
    assert files
    for path in files:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
        errors = [e.message for e in validator.iter_errors(doc)]
        assert errors == [], (path.name, errors[:3])
    bad = {"sim": {"dt": 5, "durationn": 1.0}, "controller": {"type": "LQR"},
           "plant": {"params": {"p_s": True}}}
    assert len(list(validator.iter_errors(bad))) >= 3
    unit = validator.iter_errors({"sim": {"dt": "1 us"}, "plant": {"params": {"p_s": "3000 psi"}}})
    assert list(unit) == []


def test_the_progress_line_on_a_terminal(monkeypatch, capsys):
    """On a terminal (here forced by EHSS_PROGRESS=1) the notice is also a progress line on
    stderr, ending with how long it took; EHSS_PROGRESS=0 turns it off."""
    import time

    from ehss.core import notice

    class Fn:
        signatures: list = []

    monkeypatch.setattr(notice, "will_compile", lambda fn: True)
    monkeypatch.setattr(notice, "_announced", set())
    monkeypatch.setenv("EHSS_PROGRESS", "1")
    with notice.compiling(Fn, "the test loop", 3):
        time.sleep(1.3)
    err = capsys.readouterr().err
    assert err.startswith("\rehss: compiling the test loop, one time, about 3 s")
    assert " ... 1 s" in err and err.rstrip("\n").split("\r")[-1].split(" ... done in ")[1]
    monkeypatch.setenv("EHSS_PROGRESS", "0")
    with notice.compiling(Fn, "another loop", 3):
        pass
    assert capsys.readouterr().err == ""
