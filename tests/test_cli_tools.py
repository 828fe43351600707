"""The command's habits (ehss.cli.tools, ehss.core.cache): "did you mean" on mistyped commands,
options and config fields, ``ehss validate``, ``--json``, ``--seed``, ``--threads``,
``ehss cache info|clear`` and the notice before the first compile."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from ehss.cli import tools
from ehss.cli.main import main
from ehss.core import cache as _cache

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

SHORT = """
name = "short"
reference = [{ type = "Sine", amplitude = "10 mm", frequency = "1 Hz" }]
[sim]
duration = "0.2 s"
dt = "10 us"
[metrics]
window = [0.1, 0.2]
[controller]
type = "OCNCS"
"""


def _err(capsys) -> str:
    return capsys.readouterr().err


# ------------------------------------------------------------------------- did you mean
@pytest.mark.parametrize(("argv", "hint"), [
    (["reproduc"], "did you mean 'reproduce'?"),
    (["reproduce", "--durration", "1"], "did you mean '--duration'?"),
    (["simulate", "x.toml", "--formt", "csv"], "did you mean '--format'?"),
    (["reproduce", "--format", "np"], "did you mean 'npz'?"),
    (["cache", "inf"], "did you mean 'info'?"),
])
def test_mistyped_commands_and_options_get_a_suggestion(argv, hint, capsys):
    assert main(argv) == 2
    assert hint in _err(capsys)


def test_no_suggestion_when_nothing_is_close(capsys):
    assert main(["zzzz"]) == 2
    assert "did you mean" not in _err(capsys)


@pytest.mark.parametrize(("text", "hint"), [
    (SHORT.replace("duration =", "durration ="), "sim.durration: unknown field (did you mean "
                                                  "'duration'?)"),
    (SHORT.replace('type = "OCNCS"', 'type = "OCNC"'), "unknown 'OCNC' (did you mean 'OCNCS'?)"),
    (SHORT.replace("window =", "windows ="), "metrics.windows: unknown field (did you mean "
                                              "'window'?)"),
])
def test_mistyped_config_fields_get_a_suggestion(tmp_path, capsys, text, hint):
    cfg = tmp_path / "c.toml"
    cfg.write_text(text)
    assert main(["validate", str(cfg)]) == 2
    assert hint in _err(capsys)


def test_mistyped_compare_entry_field(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text('[sim]\nduration = 0.1\ndt = 1e-5\n[[controllers]]\nlable = "a"\n'
                   'controller = { type = "BC" }\n')
    assert main(["validate", str(cfg)]) == 2
    assert "controllers[0].lable: unknown field (did you mean 'label'?)" in _err(capsys)


# ------------------------------------------------------------------------------ validate
def test_validate_checks_without_running_or_writing(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["validate", str(EXAMPLES / "paper_comparison.toml")]) == 0
    out = capsys.readouterr().out
    assert "ok, for 'ehss compare' (4 runs)" in out and "ESMO-OCNCS: OCNCS + ESMO" in out
    assert main(["validate", str(EXAMPLES / "paper_esmo_ocncs.toml"), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["ok"] and doc["command"] == "ehss simulate" and doc["window_s"] == [3.0, 5.0]
    assert doc["runs"]["ESMO-OCNCS"]["observer"] == "ESMO"
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_validate_refuses_what_a_run_would_refuse(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text(SHORT + "[initial]\nx1 = \"2 mm\"\n")  # |z1(0)| = 2 mm >= k_b = 1 mm
    assert main(["validate", str(cfg)]) == 2
    assert "k_b" in _err(capsys)
    assert main(["validate", str(tmp_path / "missing.toml")]) == 2


# ---------------------------------------------------------------------- --json, --seed
def test_simulate_json_prints_the_metrics_document(tmp_path, capsys):
    cfg = tmp_path / "s.toml"
    cfg.write_text(SHORT)
    out = tmp_path / "o"
    assert main(["simulate", str(cfg), "--out", str(out), "--no-figures", "--json",
                 "--seed", "7"]) == 0
    captured = capsys.readouterr()
    doc = json.loads(captured.out)  # stdout is JSON only
    assert doc == json.loads((out / "metrics.json").read_text())
    assert doc["metrics"]["pe"] > 0 and doc["status"] == "ok"
    assert doc["scenario"]["seed"] == 7  # --seed overrides the scenario's
    assert "status" in captured.err  # the human table went to stderr (-q: nowhere)


def test_compare_json_and_seed(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text('reference = [{ type = "Sine", amplitude = 0.01, frequency = 1.0 }]\n'
                   "[sim]\nduration = 0.1\ndt = 1e-5\n[[controllers]]\nlabel = \"BC\"\n"
                   'controller = { type = "BC" }\n[[controllers]]\nlabel = "OCNCS"\n'
                   'controller = { type = "OCNCS" }\n')
    assert main(["compare", str(cfg), "--out", str(tmp_path / "o"), "--no-figures", "-q",
                 "--json", "--seed", "3"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert list(doc["runs"]) == ["BC", "OCNCS"]
    assert {r["scenario"]["seed"] for r in doc["runs"].values()} == {3}


def test_reproduce_json_and_threads(tmp_path, capsys, monkeypatch):
    import numba

    calls = []
    monkeypatch.setattr(numba, "set_num_threads", calls.append)
    out = tmp_path / "r"
    assert main(["reproduce", "--controllers", "BC", "--duration", "0.2", "--dt", "1e-5",
                 "--window", "0.1,0.2", "--sensitivity", "none", "--no-figures", "--out",
                 str(out), "-q", "--json", "--threads", "1"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc == json.loads((out / "results.json").read_text())
    assert doc["BC"]["status"] == "ok"
    assert calls == [1]


def test_seed_and_threads_are_refused_where_they_do_not_apply(tmp_path, capsys):
    assert main(["reproduce", "--seed", "3", "--out", str(tmp_path / "x")]) == 2
    assert "--seed applies to --experiment" in _err(capsys)
    assert main(["reproduce", "--threads", "0"]) == 2
    assert "threads must be an integer from 1" in _err(capsys)
    assert main(["simulate", "x.toml", "--seed", "-1"]) == 2
    assert not (tmp_path / "x").exists()


# ------------------------------------------------------------------------------- cache
def _fake_cache(base: Path) -> Path:
    sub = _cache._package_subdirs(base)[0]
    sub.mkdir(parents=True)
    (sub / "kernel.f-1.py311.nbi").write_bytes(b"i" * 10)
    (sub / "kernel.f-1.py311.1.nbc").write_bytes(b"d" * 90)
    return sub


def test_cache_info_and_clear_in_numba_cache_dir(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    foreign = tmp_path / "someone_else_0123" / "mod.g-3.py311.nbi"
    foreign.parent.mkdir()
    foreign.write_bytes(b"x")
    assert _cache.is_cold()
    _fake_cache(tmp_path)
    assert not _cache.is_cold()
    assert main(["cache", "info", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["location"] == str(tmp_path) and info["chosen_by"] == "NUMBA_CACHE_DIR"
    assert (info["functions"], info["files"], info["bytes"], info["cold"]) == (1, 2, 100, False)
    assert main(["cache", "clear"]) == 0
    assert "removed 2 files (100 B)" in capsys.readouterr().out
    assert foreign.is_file()  # only ehss's compiled code goes
    assert _cache.is_cold()


def test_cache_info_verbose_lists_the_compiled_functions(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    sub = _fake_cache(tmp_path)
    (sub / "kernel.f-1.py311.2.nbc").write_bytes(b"d" * 50)  # a second signature
    (sub / "kernel.g__0123abcd-9.py311.nbi").write_bytes(b"i" * 5)
    (sub / "kernel.g__0123abcd-9.py311.1.nbc").write_bytes(b"d" * 5)
    folder = sub.name.rsplit("_", 1)[0]
    entries = _cache.cache_entries()
    assert [(e.name, e.signatures, e.bytes) for e in entries] == [
        (f"{folder}/kernel.f", 2, 150), (f"{folder}/kernel.g__0123abcd", 1, 10)]
    assert main(["cache", "info", "--verbose"]) == 0
    text = capsys.readouterr().out
    assert f"150 B  2 sig.  {folder}/kernel.f\n" in text and f"{folder}/kernel.g__0123abcd" in text
    assert main(["cache", "info"]) == 0
    assert "kernel.f" not in capsys.readouterr().out  # only with --verbose
    assert main(["cache", "info", "-v", "--json"]) == 0
    got = json.loads(capsys.readouterr().out)["entries"]
    assert [(e["name"], e["signatures"]) for e in got] == [(f"{folder}/kernel.f", 2),
                                                         (f"{folder}/kernel.g__0123abcd", 1)]


def test_cache_info_and_clear_in_the_default_folder(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    here = _cache.current_dir()
    assert here.parent == tmp_path / "ehss" / "numba"
    _fake_cache(here)
    _fake_cache(tmp_path / "ehss" / "numba" / "0000000000000000")  # an older source tree
    other = tmp_path / "other-app" / "keep"
    other.parent.mkdir()
    other.write_text("x")
    assert main(["cache", "info"]) == 0
    text = capsys.readouterr().out
    assert f"location:  {here} (default)" in text
    assert "1 compiled functions, 2 files, 100 B" in text
    assert "stale:     1 caches of other ehss sources, 100 B" in text
    assert main(["cache", "clear", "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == {"removed_files": 4, "removed_bytes": 200}
    assert not (tmp_path / "ehss" / "numba").exists() and other.is_file()


def test_first_run_notice_only_when_the_cache_is_cold(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    assert tools.first_run_notice("reproduce")
    err = _err(capsys)
    assert err.startswith("ehss: compiling kernels, one time, about ") and err.count("\n") == 1
    _fake_cache(tmp_path)
    assert not tools.first_run_notice("reproduce")
    assert _err(capsys) == ""
