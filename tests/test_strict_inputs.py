"""Strict inputs (issue 13): a config that cannot be a scenario, a run that cannot fit, a bad
output folder are refused with one line and exit 2 before anything runs or is written."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from ehss.cli.main import main

GOOD = '[sim]\nduration = 0.001\n[controller]\ntype = "OCNCS"\n'


def _run(tmp_path, capsys, text: bytes | str | None, *extra, path=None):
    if path is None:
        path = tmp_path / "c.toml"
        path.write_bytes(text if isinstance(text, bytes) else text.encode())
    out = tmp_path / "out"
    rc = main(["simulate", str(path), "--out", str(out), "-q", "--no-figures", *extra])
    err = capsys.readouterr().err
    return rc, err, out


@pytest.mark.parametrize(("text", "match"), [
    ("", "the file is empty"),
    ("# only a comment\n", "the file is empty"),
    (b"\xff\xfe\x00\x01binary", "not UTF-8"),
    ('[controller]\ntype = "OCNCS"\n', r"scenario\.sim: missing"),
    ("[sim]\nduration = 0.001\n", r"scenario\.controller: missing"),
    ('sim = 5\n[controller]\ntype = "OCNCS"\n', r"scenario\.sim: expected a table"),
    ('controller = [1, 2]\n[sim]\nduration = 0.001\n', r"scenario\.controller: expected a"),
    ('metrics = "all"\n' + GOOD, r"scenario\.metrics: expected a table"),
    ("[sim]\nduration = 0.01\nt0 = 1e300\n[controller]\ntype = \"OCNCS\"\n",
     r"sim\.t0: the run reaches t = 1e\+300 s"),
    ('[sim]\nduration = 0.01\n[initial]\nx1 = 0.5\n[controller]\ntype = "OCNCS"\n',
     r"\|z1\(0\)\| .* is not below k_b"),
])
def test_refused_in_one_line_before_running(tmp_path, capsys, text, match):
    import re

    rc, err, out = _run(tmp_path, capsys, text)
    assert rc == 2
    assert len(err.strip().splitlines()) == 1 and re.search(match, err), err
    assert not out.exists()  # nothing written


def test_not_a_regular_file(tmp_path, capsys):
    rc, err, _ = _run(tmp_path, capsys, None, path=os.devnull)
    assert rc == 2 and "not a regular file" in err


def test_a_huge_run_is_refused_with_the_numbers(tmp_path, capsys):
    rc, err, out = _run(tmp_path, capsys, GOOD, "--duration", "1e5")
    assert rc == 2 and "GiB" in err and "EHSS_MAX_LOG_BYTES" in err and not out.exists()
    rc, err, _ = _run(tmp_path, capsys, GOOD, "--duration", "1e12")
    assert rc == 2 and "sim.duration" in err and "shorten the run" in err


def test_out_must_be_a_writable_folder(tmp_path, capsys):
    (tmp_path / "afile").write_text("x")
    path = tmp_path / "c.toml"
    path.write_text(GOOD)
    rc = main(["simulate", str(path), "--out", str(tmp_path / "afile"), "-q", "--no-figures"])
    assert rc == 2 and "not a folder" in capsys.readouterr().err


def test_a_read_only_out_is_refused_before_simulating(tmp_path, capsys, monkeypatch):
    """The issue's defect: a read-only --out was found only after the whole simulation
    (and exited 1, 'results written', with nothing written)."""
    import ehss.simulation

    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    if os.access(ro, os.W_OK):  # root: permissions do not stop it, a kernel folder does
        ro = Path("/proc/ehss-read-only-out")
    ran = []
    monkeypatch.setattr(ehss.simulation, "simulate", lambda *a, **k: ran.append(a))
    path = tmp_path / "c.toml"
    path.write_text(GOOD.replace("0.001", "0.01"))
    rc = main(["simulate", str(path), "--out", str(ro / "sub"), "-q", "--no-figures"])
    err = capsys.readouterr().err
    assert rc == 2 and "cannot write there" in err and len(err.strip().splitlines()) == 1, err
    assert not ran


@pytest.mark.parametrize("label", [".", "..", ".hidden", "x" * 65])
def test_compare_labels_that_would_make_odd_files(tmp_path, capsys, label):
    path = tmp_path / "c.toml"
    path.write_text(f'[sim]\nduration = 0.001\n[[controllers]]\nlabel = "{label}"\n'
                    '[controllers.controller]\ntype = "OCNCS"\n')
    rc = main(["compare", str(path), "--out", str(tmp_path / "o"), "-q", "--no-figures"])
    assert rc == 2 and "label" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_a_good_config_still_runs(tmp_path, capsys):
    rc, _, out = _run(tmp_path, capsys, GOOD)
    assert rc == 0 and (out / "result.npz").exists()


def test_zero_steps_refused(tmp_path, capsys):
    rc, err, out = _run(tmp_path, capsys, GOOD, "--duration", "1e-7")
    assert rc == 2 and "no step" in err and not out.exists()


def test_rounded_duration_and_log_interval_are_stated_and_stored(tmp_path, capsys):
    """duration/dt and 1/(log_rate dt) round to whole steps: said on stderr, kept in the
    result (issue 13: no silent rounding)."""
    from ehss.simulation.result import load_result

    text = '[sim]\nduration = 0.0010004\ndt = 1e-6\nlog_rate = 3000\n[controller]\ntype = "OCNCS"\n'
    rc, err, out = _run(tmp_path, capsys, text)
    assert rc == 0
    assert "duration 0.0010004 s" in err and "simulating 0.001 s" in err
    assert "log interval" in err
    st = load_result(out / "result.npz").stats
    assert st["simulated_duration_s"] == pytest.approx(1e-3)
    assert st["log_interval_s"] == pytest.approx(333e-6)
