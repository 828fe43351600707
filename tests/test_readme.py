"""The README is a first page that holds: at most 150 lines, what ehss is in its first paragraph,
approximate times only, no commit hash, and every command in it runs.

Its ``bash`` blocks run line by line in a scratch directory that sees the repository's
``examples/`` (the ``make`` commands are what ``.ci/run`` runs, so they are left out here; the
``pip install`` lines are checked against the extras ``pyproject.toml`` declares instead of
being run, as this test runs inside the installed environment). Its ``python`` blocks run as
written. The five-line example must print the numbers the command beside it writes.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"


def _blocks(lang: str) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", README.read_text(), flags=re.S)


def _commands(block: str) -> list[str]:
    """The command lines of a shell block, without their trailing comments."""
    out = []
    for line in block.splitlines():
        line = re.sub(r"\s+#.*$", "", line).strip()
        if line and not line.startswith("#"):
            out.append(line)
    return out


def _shell_commands() -> list[str]:
    return [c for b in _blocks("bash") for c in _commands(b)
            if not c.startswith(("make ", "pip install"))]


@pytest.fixture
def scratch(tmp_path, monkeypatch):
    (tmp_path / "examples").symlink_to(ROOT / "examples")
    monkeypatch.chdir(tmp_path)
    return tmp_path


def _run(cmd: str, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, MPLBACKEND="Agg")
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    return subprocess.run(["bash", "-c", cmd], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=600)


# ----------------------------------------------------------------------------- the shape
def test_at_most_150_lines():
    assert len(README.read_text().splitlines()) <= 150


def test_first_paragraph_says_what_ehss_is():
    text = README.read_text()
    paragraphs = [p for p in re.split(r"\n\s*\n", text) if p.strip()
                  and not p.lstrip().startswith("#")]
    first = " ".join(paragraphs[0].split())
    assert first.startswith("ehss is a Python toolkit")
    for word in ("electro-hydraulic servo systems", "observer", "controls", "simulates",
                 "reproduces"):
        assert word in first, word


_TIME = re.compile(r"(?<![\w.])(\d[\d,]*(?:\.\d+)?)\s*(?:s|ms|us|µs|min|minutes?|seconds?|h|"
                   r"hours?)\b")


def _significant(number: str) -> int:
    digits = number.replace(",", "")
    if "." in digits:
        return len(digits.replace(".", "").lstrip("0"))
    return len(digits.lstrip("0").rstrip("0")) or 1


def test_the_timing_check_sees_what_it_should():
    assert [_significant(m.group(1)) for m in _TIME.finditer("27.8 s, 30 s, 0.05 s, 1,200 s")] \
        == [3, 1, 1, 2]


def test_no_timing_with_more_than_two_significant_figures():
    bad = [m.group(0) for m in _TIME.finditer(README.read_text())
           if _significant(m.group(1)) > 2]
    assert not bad, bad


def test_no_commit_hash():
    hashes = [w for w in re.findall(r"\b[0-9a-f]{7,40}\b", README.read_text())
              if re.search(r"[a-f]", w) and re.search(r"\d", w)]
    assert not hashes, hashes


def test_the_pip_extras_exist():
    extras = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
                 ["optional-dependencies"])
    lines = [c for b in _blocks("bash") for c in _commands(b) if c.startswith("pip install")]
    assert lines
    named = {e for c in lines for group in re.findall(r"\[([\w,]+)\]", c)
             for e in group.split(",")}
    assert named <= extras, named - extras
    prose = set(re.findall(r"`(\w+)`", README.read_text().split("optional extras are")[1]
                           .split("\n\n")[0]))
    assert prose == extras, prose ^ extras


def test_the_links_point_at_files():
    for target in re.findall(r"\]\(([^)#]+)\)", README.read_text()):
        if not target.startswith("http"):
            assert (ROOT / target).exists(), target


# ----------------------------------------------------------------------------- it runs
def test_has_shell_and_python_blocks():
    assert len(_shell_commands()) >= 3
    assert len(_blocks("python")) >= 2


@pytest.mark.parametrize("cmd", _shell_commands())
def test_shell_command_runs(cmd, scratch):
    proc = _run(cmd, scratch)
    assert proc.returncode == 0, proc.stderr[-2000:]


@pytest.mark.parametrize("index", range(len(_blocks("python"))))
def test_python_block_runs(index, scratch, capsys):
    namespace: dict = {"__name__": "__main__"}
    exec(compile(_blocks("python")[index], f"README.md python block {index}", "exec"),  # noqa: S102
         namespace)
    result = namespace["result"]
    assert result.status == "ok"
    assert result.metrics()["kb_violations"] == 0
    assert capsys.readouterr().out.strip()


def test_the_five_lines_print_the_cli_numbers(scratch, capsys):
    code = _blocks("python")[0]
    assert len([ln for ln in code.splitlines() if ln.strip()]) <= 6  # the import + five lines
    exec(compile(code, "README.md python block 0", "exec"), {"__name__": "__main__"})  # noqa: S102
    printed = capsys.readouterr().out.strip()
    cli = next(c for c in _shell_commands() if c.startswith("ehss reproduce"))
    proc = _run(cli, scratch)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = re.search(r"--out\s+(\S+)", cli).group(1)
    row = json.loads((scratch / out / "results.json").read_text())["ESMO-OCNCS"]["metrics"]
    assert printed == f"PE {row['pe']:.4g} m, RMSE {row['rmse']:.4g} m"
