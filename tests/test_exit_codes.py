"""The exit codes of ``ehss`` follow one documented table (issue 13), for every command.

| code | meaning |
| --- | --- |
| 0 | success (also --help, --version, a --resume of a folder that is already complete) |
| 1 | a run stopped early (its partial result and every other output are written) |
| 2 | a bad command line, config or scenario: one line on stderr, nothing run or written |
| 130 | Ctrl-C (SIGINT): the run in progress stops, its partial result is written |
| 143 | SIGTERM, as Ctrl-C |

130 and 143 are tested by ``tests/test_interrupt.py`` and, for ``rt run``,
``tests/test_rt_contract.py`` (they need a signal to a process); every other row, for every
command, here.
"""

from __future__ import annotations

import importlib
import re
from pathlib import Path

import pytest

from ehss.cli.main import main

cli = importlib.import_module("ehss.cli.main")

ROOT = Path(__file__).resolve().parents[1]
GOOD = ('reference = [{ type = "Sine", amplitude = "10 mm", frequency = "1 Hz" }]\n'
        '[sim]\nduration = "0.02 s"\ndt = "10 us"\n[controller]\ntype = "OCNCS"\n')
FAILS = """
reference = [{ type = "Sine", amplitude = "10 mm", frequency = "1 Hz" }]
[sim]
duration = "0.3 s"
dt = "1 ms"
[uncertainty]
delta1 = [{ type = "Sine", amplitude = 2.0, frequency = 1.0 }]
[observer]
type = "ESMO"
[controller]
type = "OCNCS"
use_estimates = true
"""
COMPARE = (GOOD.replace('[controller]\ntype = "OCNCS"\n', '')
           + '[[controllers]]\nlabel = "a"\ncontroller = { type = "BC" }\n'
           '[[controllers]]\nlabel = "b"\ncontroller = { type = "OCNCS" }\n')


def test_the_table_is_the_one_the_cli_and_readme_document():
    assert (cli.EXIT_OK, cli.EXIT_RUN_FAILED, cli.EXIT_USAGE, cli.EXIT_INTERRUPTED,
            cli.EXIT_TERMINATED) == (0, 1, 2, 130, 143)
    readme = (ROOT / "README.md").read_text()
    for code in ("0 success", "1 a run stopped early", "2 a bad command line", "130 Ctrl-C",
                 "143 SIGTERM"):
        assert code in readme, code
    doc = cli.__doc__
    for code in ("0 success", "1 a simulation stopped early", "2 a\nbad command line",
                 "130 interrupted", "143 by\nSIGTERM"):
        assert code in doc, code


def _case(tmp_path, name, text):
    cfg = tmp_path / f"{name}.toml"
    cfg.write_text(text)
    return str(cfg)


CASES = [
    # (id, argv builder, code, what stderr says)
    ("no command", lambda d: [], 2, None),
    ("help", lambda d: ["--help"], 0, None),
    ("version", lambda d: ["--version"], 0, None),
    ("unknown command", lambda d: ["simulat"], 2, "invalid choice"),
    ("unknown option", lambda d: ["simulate", _case(d, "g", GOOD), "--bogus"], 2,
     "unrecognized"),
    ("simulate ok", lambda d: ["simulate", _case(d, "g", GOOD), "--out", str(d / "o")], 0,
     None),
    ("simulate stops early", lambda d: ["simulate", _case(d, "f", FAILS), "--out",
                                        str(d / "o")], 1, "did not finish"),
    ("simulate empty config", lambda d: ["simulate", _case(d, "e", ""), "--out",
                                         str(d / "o")], 2, "empty"),
    ("simulate missing file", lambda d: ["simulate", str(d / "nope.toml")], 2, "no such file"),
    ("simulate out is a file", lambda d: ["simulate", _case(d, "g", GOOD), "--out",
                                          _case(d, "x", "")], 2, "not a folder"),
    ("simulate too long to run", lambda d: ["simulate", _case(
        d, "long", GOOD.replace('"0.02 s"', "1e7").replace('[sim]\n', '[sim]\nlog_rate = 1e-3\n')
    ), "--out", str(d / "o")], 2, "would take about"),
    ("simulate bad dt", lambda d: ["simulate", _case(d, "g", GOOD), "--dt", "-1"], 2, "dt"),
    ("compare ok", lambda d: ["compare", _case(d, "c", COMPARE), "--out", str(d / "o")], 0,
     None),
    ("compare bad label", lambda d: ["compare", _case(d, "c", COMPARE.replace('"a"', '".."')),
                                     "--out", str(d / "o")], 2, "label"),
    ("compare without controllers", lambda d: ["compare", _case(d, "g", GOOD), "--out",
                                               str(d / "o")], 2, "controllers"),
    ("reproduce bad controller", lambda d: ["reproduce", "--controllers", "XYZ", "--out",
                                            str(d / "o")], 2, "XYZ"),
    ("reproduce --experiment refuses --dt", lambda d: ["reproduce", "--experiment", "--dt",
                                                       "1e-5", "--out", str(d / "o")], 2,
     "does not apply"),
    ("reproduce --experiment refuses --method", lambda d: ["reproduce", "--experiment",
                                                           "--method", "radau", "--out",
                                                           str(d / "o")], 2, "--method does not"),
    ("reproduce --experiment refuses --rtol", lambda d: ["reproduce", "--experiment", "--rtol",
                                                         "1e-6", "--out", str(d / "o")], 2,
     "--rtol does not"),
    ("reproduce --experiment refuses --sensitivity full",
     lambda d: ["reproduce", "--experiment", "--sensitivity", "full", "--out", str(d / "o")], 2,
     "--sensitivity full does not apply"),
    ("reproduce refuses --seeds without --experiment",
     lambda d: ["reproduce", "--seeds", "4", "--out", str(d / "o")], 2,
     "--seeds applies with --experiment only"),
    ("reproduce --overwrite with --resume", lambda d: ["reproduce", "--overwrite", "--resume",
                                                       "--out", str(d / "o")], 2, "exclude"),
]


@pytest.mark.parametrize(("argv", "code", "says"), [c[1:] for c in CASES],
                         ids=[c[0] for c in CASES])
def test_exit_code(tmp_path, capsys, argv, code, says):
    args = argv(tmp_path)
    quiet = ["-q", "--no-figures"] if args[:1] in (["simulate"], ["compare"]) else []
    rc = main([*args, *quiet])
    assert rc == code
    err = capsys.readouterr().err
    if code == 2 and says is not None:
        lines = err.strip().splitlines()
        assert re.search(re.escape(says), err, re.IGNORECASE), err
        assert "Traceback" not in err and (len(lines) == 1 or "usage:" in err), err
    if code == 2 and "--out" in args:
        out = Path(args[args.index("--out") + 1])
        assert not out.is_dir() or not any(out.iterdir()), "a refusal wrote something"


RT = "examples/bench_rt.toml"


def test_the_table_names_the_rt_codes():
    doc = " ".join(cli.__doc__.split())
    for says in ("``rt run`` exits 0 when the run ended in STOPPED",
                 "on ``--resume`` of a folder that already holds the complete run",
                 "1 when it ended in FAULT", "after ``rt run --resume`` of a killed target's",
                 "2 for a bad ``--inject`` spec", "a port that cannot be bound",
                 "130 on Ctrl-C, 143 on SIGTERM, with the result written"):
        assert says in doc, says


def _rt(out, *extra):
    return ["rt", "run", RT, "--backend", "mock", "--unpaced", "--duration", "0.6", "--out",
            str(out), "-q", *extra]


def test_rt_run_exit_codes_0_2_and_the_resumes(tmp_path, capsys):
    import json
    import socket

    from ehss.outputs import JOURNAL, MANIFEST

    out = tmp_path / "rt"
    assert main(_rt(tmp_path / "bad", "--inject", "wire_break@300:7")) == 2
    assert not (tmp_path / "bad").exists()
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as held:
        held.bind(("127.0.0.1", 0))
        held.listen(1)
        port = held.getsockname()[1]
        assert main(_rt(tmp_path / "busy", "--host-link", str(port))) == 2
    assert not (tmp_path / "busy").exists()
    assert main(_rt(out)) == 0
    capsys.readouterr()
    loud = [a for a in _rt(out, "--resume") if a != "-q"]  # (-q would say nothing)
    assert main(loud) == 0  # complete: nothing to do
    assert "nothing to resume" in capsys.readouterr().out
    # as a killed target leaves it: the journal lists rt_meta.json and the chunks, no summary
    man = json.loads((out / MANIFEST).read_text())
    for name in ("rt_summary.json", "result.npz", "faults.json", "metrics.json"):
        (out / name).unlink()
        man["files"].pop(name)
    (out / JOURNAL).write_text(json.dumps(man))
    (out / MANIFEST).unlink()
    assert main(_rt(out, "--resume")) == 1  # finished from its log


def test_resume_of_a_complete_folder_exits_0_and_changes_nothing(tmp_path, capsys):
    cfg = _case(tmp_path, "g", GOOD)
    out = tmp_path / "o"
    assert main(["simulate", cfg, "--out", str(out), "-q", "--no-figures"]) == 0
    before = {p: p.stat().st_mtime_ns for p in out.rglob("*")}
    assert main(["simulate", cfg, "--out", str(out), "--no-figures", "--resume"]) == 0
    assert "nothing to resume" in capsys.readouterr().out  # (-q would say nothing)
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*")} == before


def test_the_run_time_limit_can_be_raised(tmp_path, capsys, monkeypatch):
    cfg = _case(tmp_path, "g", GOOD.replace('"0.02 s"', '"0.5 s"'))  # 5e4 steps, ~7.5 ms
    monkeypatch.setenv("EHSS_MAX_RUN_SECONDS", "1e-3")
    assert main(["simulate", cfg, "--out", str(tmp_path / "a"), "-q", "--no-figures"]) == 2
    assert "EHSS_MAX_RUN_SECONDS" in capsys.readouterr().err
    monkeypatch.setenv("EHSS_MAX_RUN_SECONDS", "60")
    assert main(["simulate", cfg, "--out", str(tmp_path / "b"), "-q", "--no-figures"]) == 0
