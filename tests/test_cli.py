"""The ``ehss`` command line: --version/--help, reproduce, simulate, compare, and one-line
errors with exit code 2 for bad configurations."""

from __future__ import annotations

import csv
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import ehss
from ehss.cli.main import main
from ehss.metrics import METRIC_KEYS
from ehss.simulation.result_io import FORMATS

SHORT = """
name = "short"
reference = [{ type = "Sine", amplitude = "10 mm", frequency = "1 Hz" }]
[sim]
duration = "0.3 s"
dt = "10 us"
[metrics]
window = [0.1, 0.3]
[uncertainty]
delta1 = [{ type = "Sine", amplitude = 2.0, frequency = 1.0 }]
[observer]
type = "ESMO"
[controller]
type = "OCNCS"
use_estimates = true
derivative = "numeric"
"""

COMPARE = """
reference = [{ type = "Sine", amplitude = 0.01, frequency = 1.0 }]
[sim]
duration = 0.3
dt = 1e-5
[[controllers]]
label = "BC"
controller = { type = "BC" }
[[controllers]]
label = "ESMO-OCNCS"
controller = { type = "OCNCS", use_estimates = true }
observer = { type = "ESMO" }
"""


def _ehss_script() -> list[str]:
    exe = Path(sys.executable).with_name("ehss")
    if exe.is_file():
        return [str(exe)]
    found = shutil.which("ehss")
    return [found] if found else [sys.executable, "-m", "ehss"]


# ------------------------------------------------------------------------------ basics

def test_version_and_help(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"ehss {ehss.__version__}"
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    for cmd in ("reproduce", "simulate", "compare"):
        assert cmd in out
    assert main([]) == 2  # no command: help and a usage exit code
    for cmd in ("reproduce", "simulate", "compare"):
        assert main([cmd, "--help"]) == 0
        assert "--out" in capsys.readouterr().out


def test_console_script_is_installed(tmp_path):
    """The real entry point: version, and a bad config gives one line on stderr, exit 2."""
    cmd = _ehss_script()
    p = subprocess.run(cmd + ["--version"], capture_output=True, text=True, check=False)
    assert p.returncode == 0 and ehss.__version__ in p.stdout
    bad = tmp_path / "bad.toml"
    bad.write_text('[controller]\ntype = "OCNCS"\nkb = -1.0\n')
    p = subprocess.run(cmd + ["simulate", str(bad), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True, check=False)
    assert p.returncode == 2
    assert p.stderr.count("\n") == 1 and "Traceback" not in p.stderr
    assert "scenario.controller.kb" in p.stderr


@pytest.mark.parametrize("argv", [
    ["reproduce", "--dt", "-1"],
    ["reproduce", "--controllers", "BC,LQR"],
    ["reproduce", "--window", "5,3"],
    ["reproduce", "--derivative", "euler"],
    ["reproduce", "--format", "xls"],
    ["simulate"],
])
def test_bad_command_lines_exit_2(argv, capsys):
    assert main(argv) == 2
    assert "error" in capsys.readouterr().err


# ---------------------------------------------------------------------------- reproduce

def test_reproduce_prints_the_tables_and_writes_the_files(tmp_path, capsys):
    out = tmp_path / "paper"
    rc = main(["reproduce", "--out", str(out), "--controllers", "BC,OCNCS", "--duration", "1",
               "--dt", "1e-5", "--window", "0.5,1", "--sensitivity", "none", "--no-figures",
               "--format", "csv", "--derivative", "BC=analytic"])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    assert "Table 2" in cap.out and "Table 3" in cap.out
    assert cap.out.count("ours") == cap.out.count("ratio") == 4
    assert "[1/2] BC" in cap.err and "[2/2] OCNCS" in cap.err  # progress on stderr
    data = json.loads((out / "results.json").read_text())
    assert set(data) >= {"BC", "OCNCS", "assumptions", "version"}
    assert data["assumptions"]["derivative"] == {"BC": "analytic", "OCNCS": "simulink"}
    assert data["assumptions"]["metric_window_s"] == [0.5, 1.0]
    assert ehss.load_result(out / "runs" / "bc.csv").status == "ok"
    with open(out / "table2.csv", newline="") as fh:
        assert [r["controller"] for r in csv.DictReader(fh)] == ["BC", "OCNCS"]
    assert (out / "report.md").is_file() and (out / "report.html").is_file()


def test_reproduce_failure_exits_1_and_keeps_the_other_results(tmp_path, capsys):
    out = tmp_path / "fail"
    rc = main(["reproduce", "--out", str(out), "--controllers", "BC,ESMO-OCNCS", "--dt",
               "1e-3", "--duration", "1", "--sensitivity", "none", "--no-figures", "-q"])
    cap = capsys.readouterr()
    assert rc == 1
    err = [ln for ln in cap.err.splitlines() if ln.startswith("ehss: error:")]
    assert len(err) == 1 and "ESMO-OCNCS did not finish" in err[0] and "k_b" in err[0]
    data = json.loads((out / "results.json").read_text())
    assert data["BC"]["status"] == "ok" and data["BC"]["metrics"]["pe"] > 0
    assert data["ESMO-OCNCS"]["status"] == "constraint_violated"
    assert (out / "runs" / "bc.npz").is_file()


# ----------------------------------------------------------------------------- simulate

@pytest.mark.parametrize("fmt", FORMATS)
def test_simulate_writes_result_and_metrics(tmp_path, capsys, fmt):
    cfg = tmp_path / "short.toml"
    cfg.write_text(SHORT)
    out = tmp_path / "out"
    rc = main(["simulate", str(cfg), "--out", str(out), "--format", fmt,  # no -q: the table
               *(["--no-figures"] if fmt != "npz" else [])])
    assert rc == 0, capsys.readouterr().err
    res = ehss.load_result(out / f"result.{fmt}")
    assert res.status == "ok" and res.t[-1] == pytest.approx(0.3)
    m = json.loads((out / "metrics.json").read_text())
    assert set(m["metrics"]) == set(METRIC_KEYS)
    assert m["window_s"] == [0.1, 0.3]
    assert m["metrics"]["pe"] == pytest.approx(res.metrics(window=(0.1, 0.3))["pe"])
    assert m["kb_held_whole_run"] is True
    assert m["scenario"]["controller"]["type"] == "OCNCS"
    if fmt == "npz":
        for name in ("tracking.png", "tracking.svg", "estimates.png", "estimates.svg"):
            assert (out / name).is_file()
    assert "PE of |z1|" in capsys.readouterr().out


def test_simulate_overrides_and_window_beyond_the_run(tmp_path, capsys):
    cfg = tmp_path / "short.toml"
    cfg.write_text(SHORT.replace("window = [0.1, 0.3]", "window = [3.0, 5.0]"))
    out = tmp_path / "o"
    assert main(["simulate", str(cfg), "--out", str(out), "--duration", "0.05",
                 "--no-figures"]) == 0
    cap = capsys.readouterr()
    assert "scoring the whole run" in cap.err
    m = json.loads((out / "metrics.json").read_text())
    assert m["window_s"] == [0.0, 0.05]


def test_simulate_failure_exits_1_and_writes_the_partial_result(tmp_path, capsys):
    cfg = tmp_path / "fail.toml"
    cfg.write_text(SHORT.replace('dt = "10 us"', 'dt = "1 ms"'))
    out = tmp_path / "o"
    assert main(["simulate", str(cfg), "--out", str(out), "--no-figures", "-q"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("ehss: error:")
    assert ehss.load_result(out / "result.npz").status != "ok"
    assert json.loads((out / "metrics.json").read_text())["status"] != "ok"


# ------------------------------------------------------------------------------ compare

def test_compare_writes_tables_and_figures(tmp_path, capsys):
    cfg = tmp_path / "cmp.toml"
    cfg.write_text(COMPARE)
    out = tmp_path / "cmp"
    assert main(["compare", str(cfg), "--out", str(out)]) == 0  # no -q: the table on stdout
    data = json.loads((out / "metrics.json").read_text())
    assert list(data["runs"]) == ["BC", "ESMO-OCNCS"]
    for entry in data["runs"].values():
        assert set(entry["metrics"]) == set(METRIC_KEYS)
    for name in ("table2.csv", "table3.csv", "runs/BC.npz", "runs/ESMO-OCNCS.npz",
                 "tracking_BC.png", "tracking_ESMO-OCNCS.svg", "estimates_ESMO-OCNCS.png",
                 "tracking-errors.png"):
        assert (out / name).is_file(), name
    with open(out / "table2.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["label"] for r in rows] == ["BC", "ESMO-OCNCS"]
    assert float(rows[1]["pe"]) < float(rows[0]["pe"])
    assert "ESMO-OCNCS" in capsys.readouterr().out


# ------------------------------------------------------------------------ bad configs

BAD = {
    "unknown field": ("[sim]\nbogus = 1\n", "scenario.sim.bogus"),
    "unknown section": ("[simulation]\ndt = 1e-6\n", "scenario.simulation"),
    "wrong unit": ('[sim]\ndt = "2 mm"\n', "scenario.sim.dt"),
    "unknown unit": ('[sim]\ndt = "2 wobbles"\n', "scenario.sim.dt"),
    "wrong type": ('[sim]\nduration = "long"\n', "scenario.sim.duration"),
    "wrong type (bool)": ("[sim]\nduration = true\n", "scenario.sim.duration"),
    "gain as text": ('[controller]\ntype = "OCNCS"\nk2 = "2000"\n', "scenario.controller.k2"),
    "negative gain": ('[controller]\ntype = "OCNCS"\nk1 = -200.0\n', "scenario.controller.k1"),
    "negative observer gain": ('[observer]\ntype = "ESMO"\nL3 = -1.0\n', "scenario.observer.L3"),
    "k_b = 0": ('[controller]\ntype = "OCNCS"\nkb = 0.0\n', "scenario.controller.kb"),
    "k_b < 0": ('[controller]\ntype = "OCNCS"\nkb = "-1 mm"\n', "scenario.controller.kb"),
    "unknown controller": ('[controller]\ntype = "MPC"\n', "scenario.controller.type"),
    "TOML syntax": ("[sim\n", "invalid TOML"),
}


@pytest.mark.parametrize("case", list(BAD))
@pytest.mark.parametrize("command", ["simulate", "compare"])
def test_bad_configs_give_one_line_and_exit_2(tmp_path, capsys, case, command):
    text, needle = BAD[case]
    if command == "compare":
        if "[controller]" in text or "[observer]" in text:
            section = "controller" if "[controller]" in text else "observer"
            body = text.split("\n", 1)[1].strip().replace("\n", ", ")
            extra = '\ncontroller = { type = "OCNCS" }' if section == "observer" else ""
            text = f'[[controllers]]\nlabel = "x"\n{section} = {{ {body} }}{extra}\n'
            needle = needle.replace("scenario.", "controllers[0].")
        else:
            text += '\n[[controllers]]\nlabel = "x"\ncontroller = { type = "BC" }\n'
            if text.startswith("[sim\n"):
                text = "[sim\n"
    cfg = tmp_path / "bad.toml"
    cfg.write_text(text)
    rc = main([command, str(cfg), "--out", str(tmp_path / "o"), "-q"])
    err = capsys.readouterr().err
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("ehss: error:") and needle in lines[0], lines[0]
    assert "Traceback" not in err
    assert not (tmp_path / "o").exists()  # nothing ran


def test_missing_config_file(tmp_path, capsys):
    assert main(["simulate", str(tmp_path / "nope.toml")]) == 2
    assert "no such file" in capsys.readouterr().err
