"""One CLI grammar (issue 24, item 5): every command that runs something takes ``--out``,
``--json``, ``--seed``, ``--duration``, ``-q/--quiet`` and ``-v/--verbose`` with one meaning
(:data:`ehss.cli.common.SHARED_OPTIONS`); subcommands are real subcommands, each with its own
``--help``; an option typo prints that subcommand's usage and the closest option.

The table is commands x shared options. Each command runs on a tiny scenario (a few ms of
simulated time, a real-time target unpaced on the in-process bench), reusing the compiled
cache of the process."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pytest

from _study_files import beta_e, comparison, study_head
from ehss.cli.main import build_parser, main
from ehss.cli.study import study_argv

ROOT = Path(__file__).resolve().parents[1]
RT_CONFIG = str(ROOT / "examples" / "bench_rt.toml")

SIMULATE = """
name = "tiny"
seed = 1
reference = [{ type = "Sine", amplitude = "10 mm", frequency = "1 Hz" }]
[sim]
duration = "0.04 s"
dt = "20 us"
[controller]
type = "OCNCS"
"""

COMPARE = comparison(0.04, delta1=False)
STUDY = study_head(scenario="compare.toml", n=2) + beta_e()

#: The commands that run something, and what each writes: its main output file (what --json
#: prints) and where --seed is recorded; argv without the shared options.
RUNNING = ("simulate", "compare", "reproduce", "study run", "rt run", "rt check")
SHARED = ("--out", "--json", "--seed", "--duration", "-q", "-v")


def _files(d: Path) -> None:
    (d / "simulate.toml").write_text(SIMULATE)
    (d / "compare.toml").write_text(COMPARE)
    (d / "study.toml").write_text(STUDY)


def _base(command: str, d: Path) -> list[str]:
    """``command``'s argv for a tiny run from folder ``d`` (the files of :func:`_files`)."""
    return {
        "simulate": ["simulate", str(d / "simulate.toml"), "--no-figures"],
        "compare": ["compare", str(d / "compare.toml"), "--no-figures"],
        "reproduce": ["reproduce", "--controllers", "BC", "--dt", "2e-5", "--sensitivity",
                      "none", "--no-converged", "--no-figures", "--window", "0,0.04"],
        "study run": ["study", "run", str(d / "study.toml"), "--no-report"],
        "rt run": ["rt", "run", RT_CONFIG, "--backend", "mock", "--unpaced"],
        "rt check": ["rt", "check", RT_CONFIG, "--backend", "mock", "--unpaced"],
    }[command]


def _short(command: str) -> list[str]:
    return ["--duration", "0.04"] if command != "rt check" else ["--duration", "0.05"]


# ------------------------------------------------------------------------ accepted (parser)
@pytest.mark.parametrize("command", RUNNING)
@pytest.mark.parametrize(("option", "value", "dest", "parsed"), [
    ("--out", ["o"], "out", Path("o")),
    ("--json", [], "json", True),
    ("--seed", ["5"], "seed", 5),
    ("--duration", ["0.25"], "duration", 0.25),
    ("-q", [], "quiet", True),
    ("--quiet", [], "quiet", True),
    ("-v", [], "verbose", True),
    ("--verbose", [], "verbose", True),
])
def test_every_running_command_accepts_every_shared_option(command, option, value, dest,
                                                           parsed, tmp_path):
    """The table: each command x each shared option parses into the same destination."""
    args = build_parser().parse_args(_base(command, tmp_path) + [option, *value])
    assert getattr(args, dest) == parsed


@pytest.mark.parametrize("command", RUNNING)
def test_quiet_and_verbose_exclude_each_other(command, tmp_path, capsys):
    assert main(_base(command, tmp_path) + ["-q", "-v"]) == 2
    assert "not allowed with argument" in capsys.readouterr().err


# ------------------------------------------------------------------------ one meaning (runs)
@pytest.fixture(scope="module")
def work(tmp_path_factory):
    d = tmp_path_factory.mktemp("grammar")
    _files(d)
    return d


def _run(command, work, capsys, *extra, out="o"):
    folder = work / f"{command.replace(' ', '_')}_{out}"
    argv = _base(command, work) + _short(command) + ["--out", str(folder), "--overwrite",
                                                     *extra]
    capsys.readouterr()
    code = main(argv)
    cap = capsys.readouterr()
    return code, cap.out, cap.err, folder


@pytest.mark.parametrize("command", RUNNING)
def test_json_prints_one_document_on_stdout(command, work, capsys):
    code, out, err, folder = _run(command, work, capsys, "--json", out="json")
    assert code == 0, err
    doc = json.loads(out)  # the whole of stdout is one JSON document
    assert isinstance(doc, dict) and doc
    if command != "rt check":  # --json prints the command's main file, as written
        main_file = {"study run": "study.json", "reproduce": "results.json"}.get(
            command, "metrics.json")
        assert doc == json.loads((folder / main_file).read_text())


@pytest.mark.parametrize("command", RUNNING)
def test_quiet_prints_nothing_on_success(command, work, capsys):
    code, out, err, folder = _run(command, work, capsys, "-q", out="quiet")
    assert code == 0
    assert out == "" and err == ""
    assert (folder / "manifest.json").is_file()  # and it ran


@pytest.mark.parametrize("command", RUNNING)
def test_quiet_json_prints_the_document_only(command, work, capsys):
    code, out, err, _ = _run(command, work, capsys, "-q", "--json", out="qjson")
    assert code == 0
    assert json.loads(out) and err == ""


@pytest.mark.parametrize("command", RUNNING)
def test_verbose_shows_debug_messages(command, work, capsys):
    code, out, err, _ = _run(command, work, capsys, "-v", out="verbose")
    assert code == 0
    assert "ehss: debug: ehss " in err and "command: ehss " in err
    code, out, err, _ = _run(command, work, capsys, out="plain")
    assert code == 0 and "debug:" not in err


@pytest.mark.parametrize("command", RUNNING)
def test_out_is_where_the_files_go(command, work, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    folder = tmp_path / "here" / "o"
    argv = _base(command, work) + _short(command) + ["--out", str(folder), "-q"]
    assert main(argv) == 0
    manifest = json.loads((folder / "manifest.json").read_text())
    assert manifest["files"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["here"]  # nothing else written


def _recorded_seed(command: str, folder: Path, out: str):
    """The seed the output's configuration records."""
    if command == "simulate":
        return json.loads((folder / "metrics.json").read_text())["scenario"]["seed"]
    if command == "compare":
        runs = json.loads((folder / "metrics.json").read_text())["runs"]
        seeds = {r["scenario"]["seed"] for r in runs.values()}
        assert len(seeds) == 1
        return seeds.pop()
    if command == "study run":
        return json.loads((folder / "study.json").read_text())["spec"]["seed"]
    if command == "rt run":
        return json.loads((folder / "rt_meta.json").read_text())["scenario"]["seed"]
    if command == "rt check":
        return json.loads(out)["seed"]
    raise AssertionError(command)


@pytest.mark.parametrize("command", RUNNING)
def test_seed_is_recorded_in_the_outputs_configuration(command, work, capsys):
    if command == "reproduce":  # the simulation study has no randomness: refused, not ignored
        code, out, err, _ = _run(command, work, capsys, "--seed", "5", out="seed")
        assert code == 2 and "--seed applies to --experiment" in err
        return
    seeds = []
    for n in ("5", "6"):
        code, out, err, folder = _run(command, work, capsys, "--seed", n, "--json",
                                      out=f"seed{n}")
        assert code == 0, err
        seeds.append(_recorded_seed(command, folder, out))
    assert seeds == [5, 6]


def _duration_of(command: str, folder: Path, out: str) -> float:
    """The simulated (or measured) time of the run, as its outputs give it."""
    if command == "simulate":
        return json.loads((folder / "metrics.json").read_text())["scenario"]["sim"]["duration"]
    if command == "compare":
        runs = json.loads((folder / "metrics.json").read_text())["runs"]
        return next(iter(runs.values()))["scenario"]["sim"]["duration"]
    if command == "reproduce":
        doc = json.loads((folder / "results.json").read_text())
        assert doc["BC"]["scenario"]["sim"]["duration"] == doc["assumptions"]["duration_s"]
        return doc["assumptions"]["duration_s"]
    if command == "study run":
        spec = json.loads((folder / "study.json").read_text())["spec"]
        return next(iter(spec["scenarios"].values()))["sim"]["duration"]
    if command in ("rt run", "rt check"):
        doc = json.loads(out)
        if command == "rt check":
            return doc["ticks"] * 1e-3  # T_s = 1 ms (the tick at t = 0 counted too)
        return json.loads((folder / "rt_meta.json").read_text())["scenario"]["sim"][
            "duration"]
    raise AssertionError(command)


@pytest.mark.parametrize("command", RUNNING)
def test_duration_sets_the_runs_length(command, work, capsys):
    got = []
    for s in ("0.02", "0.04"):
        argv = ["--duration", s, "--json"]
        folder = work / f"{command.replace(' ', '_')}_d{s}"
        if command == "reproduce":
            argv += ["--window", f"0,{s}"]
        capsys.readouterr()
        code = main(_base(command, work) + argv + ["--out", str(folder), "--overwrite"])
        cap = capsys.readouterr()
        assert code == 0, cap.err
        got.append(_duration_of(command, folder, cap.out))
    assert got == pytest.approx([0.02, 0.04], abs=1.5e-3)  # within one 1 ms tick
    assert got[0] < got[1]


def test_rt_check_seconds_is_a_deprecated_alias_of_duration(capsys):
    args = build_parser().parse_args(["rt", "check", RT_CONFIG, "--seconds", "0.3"])
    assert args.duration == 0.3
    assert "--seconds is deprecated: use --duration" in capsys.readouterr().err


def test_study_file_is_short_for_study_run(tmp_path):
    old = study_argv(["study", "s.toml", "--out", "o"])
    assert old == ["study", "run", "s.toml", "--out", "o"]
    assert study_argv(["study", "--out", "o", "s.toml"])[:2] == ["study", "run"]
    for words in (["study", "merge", "a", "--out", "o"], ["study", "--help"], ["simulate"]):
        assert study_argv(words) == words
    args = build_parser().parse_args(old)
    assert args.config == Path("s.toml") and args.study_command == "run"


# ------------------------------------------------------------------------ every subcommand
def _commands():
    """(words, parser) of every ``ehss`` command and subcommand, walked from the parser."""
    found = []

    def walk(words, parser):
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, sub in action.choices.items():
                    found.append(((*words, name), sub))
                    walk((*words, name), sub)

    walk((), build_parser())
    return found


def _leaves():
    return [(w, p) for w, p in _commands()
            if not any(isinstance(a, argparse._SubParsersAction) for a in p._actions)]


def test_subcommands_are_real_subcommands():
    words = {" ".join(w) for w, _ in _commands()}
    assert {"study run", "study merge", "study report", "rt run", "rt check", "rt monitor",
            "bench serve", "cache info", "cache clear", "cache warm", "config schema",
            "config validate"} <= words
    assert not {"study", "rt", "bench", "cache", "config"} & {" ".join(w) for w, _ in _leaves()}


@pytest.mark.parametrize("words", [" ".join(w) for w, _ in _commands()])
def test_help_of_every_subcommand_shows_its_own_usage(words, capsys):
    assert main([*words.split(), "--help"]) == 0
    assert capsys.readouterr().out.startswith(f"usage: ehss {words} ")


def _positionals(parser) -> list[str]:
    """Values for ``parser``'s positionals and required options (a typo is then the only
    fault of the command line)."""
    words = ["x" for a in parser._actions
             if not a.option_strings and not isinstance(a, argparse._SubParsersAction)
             and a.nargs in (None, "+")]
    for a in parser._actions:
        if a.option_strings and a.required:
            words += [a.option_strings[-1], "x"]
    return words


def _typo(option: str) -> str:
    """``option`` with one letter dropped from its middle (not a prefix of it, which argparse
    would accept as an abbreviation)."""
    i = len(option) // 2 + 1
    return option[:i] + option[i + 1:]


@pytest.mark.parametrize("words", [" ".join(w) for w, _ in _leaves()])
def test_an_option_typo_prints_the_subcommands_usage_and_a_suggestion(words, capsys):
    parser = dict((" ".join(w), p) for w, p in _leaves())[words]
    longs = sorted((s for a in parser._actions for s in a.option_strings
                    if s.startswith("--") and s != "--help"), key=len, reverse=True)
    typo = _typo(longs[0]) if longs else "--jsn"
    assert main([*words.split(), *_positionals(parser), typo]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"usage: ehss {words} "), err
    assert f"ehss {words}: error: unrecognized arguments: {typo}" in err
    if longs:
        assert f"(did you mean '{longs[0]}'?)" in err


@pytest.mark.parametrize("words", ["study", "rt", "bench", "cache", "config"])
def test_a_command_without_its_subcommand_prints_its_help(words, capsys):
    assert main([words]) == 2
    assert capsys.readouterr().out.startswith(f"usage: ehss {words} ")


# ------------------------------------------------------------------------ study merge, report
def test_study_merge_and_report_take_out_json_and_quiet(work, capsys):
    """The study's other subcommands: ``merge`` of two shards and ``report`` of the merged
    folder, each with --out, --json (one document) and -q (nothing on success)."""
    shards = []
    for k in (1, 2):
        shards.append(work / f"shard{k}")
        assert main(["study", "run", str(work / "study.toml"), "-n", "4", "--shard", f"{k}/2",
                     "--out", str(shards[-1]), "--duration", "0.02", "--overwrite", "-q"]) == 0
    capsys.readouterr()
    merged = work / "merged"
    assert main(["study", "merge", *map(str, shards), "--out", str(merged), "--no-report",
                 "--json"]) == 0
    cap = capsys.readouterr()
    assert json.loads(cap.out) == json.loads((merged / "study.json").read_text())
    assert "merging 2 shards" in cap.err  # progress of the long step, on stderr
    assert main(["study", "merge", *map(str, shards), "--out", str(merged), "--overwrite",
                 "--no-report", "-q"]) == 0
    assert capsys.readouterr() == ("", "")
    report = work / "report"
    assert main(["study", "report", str(merged), "--out", str(report), "--json"]) == 0
    cap = capsys.readouterr()
    doc = json.loads(cap.out)
    assert "report.html" in doc["files"] and (report / "report.html").is_file()
    assert "writing the report" in cap.err
    assert main(["study", "report", str(merged), "--out", str(report), "--overwrite",
                 "-q"]) == 0
    assert capsys.readouterr() == ("", "")
    assert (report / "manifest.json").is_file()


def test_a_shard_with_no_chunks_is_refused_before_anything_runs(work, capsys):
    """--shard 2/2 of a one-chunk study would run nothing (it ended in an internal error,
    the table of no chunks having no schema): refused, exit 2, nothing written."""
    out = work / "empty_shard"
    assert main(["study", "run", str(work / "study.toml"), "--shard", "2/2", "--out",
                 str(out)]) == 2
    err = capsys.readouterr().err
    assert "--shard 2/2: the study has 1 chunk(s)" in err and len(err.splitlines()) == 1
    assert not out.exists()


def test_quiet_keeps_the_line_a_caller_must_read(capsys):
    """-q silences the chatter, not the answer a caller waits for (``rt run --host-link 0
    -q`` still says which port it opened); --json moves the chatter to stderr."""
    from ehss.cli.common import answer, chatter

    with chatter(argparse.Namespace(quiet=True, json=False)):
        print("a table")
        answer("host link on 127.0.0.1:4711")
    assert capsys.readouterr() == ("host link on 127.0.0.1:4711\n", "")
    with chatter(argparse.Namespace(quiet=False, json=True)):
        print("a table")
    assert capsys.readouterr() == ("", "a table\n")
