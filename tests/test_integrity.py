"""Saved results are verified on load (issue 13, "integrity on load"): a file whose data or
metadata changed, by an edit, a flipped bit or a truncation, is refused with an EhssError; it
never loads with changed values."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ehss.errors import EhssError
from ehss.metrics import kurtosis, skewness
from ehss.simulation.result import FORMATS, Result, load_result


def _result() -> Result:
    t = np.linspace(0.0, 0.05, 51)
    y = 1e-3 * np.sin(2 * np.pi * 20 * t)
    return Result.from_signals(
        {"t": t, "y_d": y, "x1": y + 1e-6 * np.cos(t), "u": np.full_like(t, np.nan)},
        config={"controller": {"name": "OCNCS"}, "sim": {"dt": 1e-6}}, seed=7,
        status="diverged", message="stopped", stats={"steps": 50, "max_abs_z1": 1e-6},
    )


def _same(a: Result, b: Result) -> bool:
    return (a.equals(b) and a.status == b.status and a.message == b.message
            and a.config == b.config and a.stats == b.stats and a.seed == b.seed
            and a.units == b.units)


@pytest.mark.parametrize("fmt", FORMATS)
def test_round_trip_still_exact(tmp_path, fmt):
    r = _result()
    assert _same(load_result(r.save(tmp_path / f"r.{fmt}")), r)


@pytest.mark.parametrize("fmt", FORMATS)
def test_single_bit_flips_never_load_changed_values(tmp_path, fmt):
    """Every flipped bit either is refused or leaves what loads identical (a flip in bytes no
    reader uses, e.g. a .mat file's text header or Parquet column statistics)."""
    r = _result()
    path = r.save(tmp_path / f"r.{fmt}")
    raw = path.read_bytes()
    rng = np.random.default_rng(13)
    positions = rng.choice(len(raw) * 8, size=min(400, len(raw) * 8), replace=False)
    refused = 0
    for bit in positions:
        data = bytearray(raw)
        data[bit // 8] ^= 1 << (bit % 8)
        bad = tmp_path / f"bad.{fmt}"
        bad.write_bytes(bytes(data))
        try:
            back = load_result(bad)
        except EhssError:
            refused += 1
            continue
        assert _same(back, r), f"bit {bit} of {len(raw) * 8} changed what loads"
    assert refused > 0.5 * len(positions)


@pytest.mark.parametrize("fmt", FORMATS)
def test_truncations_are_refused(tmp_path, fmt):
    r = _result()
    raw = r.save(tmp_path / f"r.{fmt}").read_bytes()
    cuts = sorted({0, 1, len(raw) // 3, len(raw) // 2, len(raw) - 40, len(raw) - 2,
                   len(raw) - 1})
    for n in cuts:
        bad = tmp_path / f"cut.{fmt}"
        bad.write_bytes(raw[:n])
        with pytest.raises(EhssError):
            load_result(bad)


def test_csv_edits_are_refused(tmp_path):
    r = _result()
    path = r.save(tmp_path / "r.csv")
    text = path.read_text()
    lines = text.splitlines(keepends=True)
    cases = {
        "status flipped": text.replace('"status": "diverged"', '"status": "ok"'),
        "one value edited": "".join(lines[:5] + [lines[5].replace("0", "1", 1)] + lines[6:]),
        "last row dropped": "".join(lines[:-1]),
        "a row duplicated": "".join(lines + [lines[-1]]),
        "header renamed": "".join(lines[:1] + [lines[1].replace("x1 [m]", "x2 [m]")]
                                  + lines[2:]),
    }
    for what, edited in cases.items():
        assert edited != text, what
        path.write_text(edited)
        with pytest.raises(EhssError, match="corrupt"):
            load_result(path)


def test_sample_count_and_digest_in_the_metadata(tmp_path):
    r = _result()
    line = r.save(tmp_path / "r.csv").read_text().splitlines()[0]
    meta = json.loads(line.split(" ", 2)[2])
    assert meta["samples"] == len(r) == 51
    assert len(meta["sha256"]) == 64 and meta["format_version"] == 2


def test_format_1_files_still_load(tmp_path):
    """A file written before the digest existed (format 1) loads as before."""
    r = _result()
    path = r.save(tmp_path / "r.csv")
    lines = path.read_text().splitlines(keepends=True)
    meta = json.loads(lines[0].split(" ", 2)[2])
    meta["format_version"] = 1
    del meta["samples"], meta["sha256"]
    lines[0] = "# ehss-result " + json.dumps(meta) + "\n"
    path.write_text("".join(lines))
    assert _same(load_result(path), r)


def test_moments_of_huge_errors_do_not_overflow():
    """A runaway run's error of 1e200 m: skewness and kurtosis are computed on a scaled copy
    (the fourth power would overflow), equal to those of the same shape at unit scale."""
    unit = np.array([1.0, -2.0, 3.0, 0.5, -0.25])
    for scale in (1e100, 1e200):  # m2**2 overflowed a Python float; d**4 overflowed numpy
        assert kurtosis(unit * scale) == pytest.approx(kurtosis(unit), rel=1e-12)
        assert skewness(unit * scale) == pytest.approx(skewness(unit), rel=1e-12)
    assert kurtosis(np.array([1.0, -1.0] * 4) * 1e300) == pytest.approx(1.0)


# ----------------------------------------------------------------------------- the CLI's outputs
EXAMPLE = __import__("pathlib").Path(__file__).resolve().parents[1] / "examples" / \
    "paper_esmo_ocncs.toml"


def test_result_saved_before_scoring_and_failing_metrics_are_null(tmp_path, monkeypatch,
                                                                   capsys):
    """A metric that cannot be computed no longer loses the run: the result is on disk first,
    the metrics are null, a warning says why."""
    from ehss.cli.main import main
    from ehss.studies import runs

    def broken(*_a, **_k):
        raise OverflowError("(34, 'Numerical result out of range')")

    monkeypatch.setattr(runs, "score", broken)
    out = tmp_path / "o"
    rc = main(["simulate", str(EXAMPLE), "--out", str(out), "--duration", "0.01", "--window",
               "0,0.01", "--no-figures", "-q"])
    assert rc == 0
    assert "could not be computed" in capsys.readouterr().err
    assert len(load_result(out / "result.npz")) > 3
    doc = json.loads((out / "metrics.json").read_text())
    assert all(v is None for v in doc["metrics"].values())
    assert doc["kb_held_whole_run"] is None  # unknown, not "yes"


def test_a_run_too_short_to_score_does_not_claim_the_bound_held(tmp_path, capsys):
    from ehss.cli.main import main

    out = tmp_path / "o"
    rc = main(["simulate", str(EXAMPLE), "--out", str(out), "--duration", "2e-6", "--window",
               "0,2e-6", "--no-figures"])
    printed = capsys.readouterr().out
    assert rc == 0
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["kb_held_whole_run"] is None
    line = next(ln for ln in printed.splitlines() if ln.startswith("|z1| < k_b whole run"))
    assert "yes" not in line
