"""Saved results are verified on load (issue 13, "integrity on load"): a file whose data or
metadata changed, by an edit, a flipped bit or a truncation, is refused with an EhssError; it
never loads with changed values."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ehss.errors import EhssError
from ehss.metrics import kurtosis, skewness
from ehss.simulation.result import Result, load_result
from ehss.simulation.result_io import FORMATS, csv_sidecar


def _result() -> Result:
    t = np.linspace(0.0, 0.05, 51)
    y = 1e-3 * np.sin(2 * np.pi * 20 * t)
    return Result.from_signals(
        {"t": t, "y_d": y, "x1": y + 1e-6 * np.cos(t), "u": np.full_like(t, np.nan)},
        config={"controller": {"name": "OCNCS"}, "sim": {"dt": 1e-6}}, seed=7,
        status="diverged", message="stopped", stats={"steps": 50, "max_abs_z1": 1e-6},
    )


def _files(path):
    """The files a saved result is: for CSV the table and its metadata sidecar."""
    return [path, csv_sidecar(path)] if path.suffix == ".csv" else [path]


def _copy_as(path, bad, damaged: int, data: bytes) -> None:
    """Write the result ``path`` as ``bad`` with file number ``damaged`` holding ``data``
    and its other files (a CSV's sidecar or table) intact."""
    for i, (src, dst) in enumerate(zip(_files(path), _files(bad), strict=True)):
        dst.write_bytes(data if i == damaged else src.read_bytes())


def _one_file_csv(r: Result, meta: dict) -> str:
    """A CSV in the layout before the sidecar: ``# ehss-result {json}``, ``name [unit]``."""
    head = ",".join(f"{k} [{r.units[k]}]" for k in r.names)
    rows = [",".join(f"{v:.17g}" for v in row)
            for row in zip(*(r[k] for k in r.names), strict=True)]
    return "".join(f"{x}\n" for x in ["# ehss-result " + json.dumps(meta), head, *rows])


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
    for damaged, part in enumerate(_files(path)):  # a CSV's table, then its sidecar
        raw = part.read_bytes()
        rng = np.random.default_rng(13)
        positions = rng.choice(len(raw) * 8, size=min(400, len(raw) * 8), replace=False)
        refused = 0
        for bit in positions:
            data = bytearray(raw)
            data[bit // 8] ^= 1 << (bit % 8)
            bad = tmp_path / f"bad.{fmt}"
            _copy_as(path, bad, damaged, bytes(data))
            try:
                back = load_result(bad)
            except EhssError:
                refused += 1
                continue
            assert _same(back, r), f"bit {bit} of {len(raw) * 8} of {part.name} changed it"
        assert refused > 0.5 * len(positions), part.name


@pytest.mark.parametrize("fmt", FORMATS)
def test_truncations_are_refused(tmp_path, fmt):
    r = _result()
    path = r.save(tmp_path / f"r.{fmt}")
    for damaged, part in enumerate(_files(path)):  # a CSV's table, then its sidecar
        raw = part.read_bytes()
        cuts = sorted({0, 1, len(raw) // 3, len(raw) // 2, len(raw) - 40, len(raw) - 2,
                       len(raw) - 1})
        for n in cuts:
            bad = tmp_path / f"cut.{fmt}"
            _copy_as(path, bad, damaged, raw[:n])
            with pytest.raises(EhssError):
                load_result(bad)


def test_csv_edits_are_refused(tmp_path):
    r = _result()
    path = r.save(tmp_path / "r.csv")
    side = csv_sidecar(path)
    text, meta = path.read_text(), side.read_text()
    lines = text.splitlines(keepends=True)
    other = r.window(0.0, 0.04).save(tmp_path / "other.csv")
    cases = {  # (table, sidecar) as edited
        "status flipped": (text, meta.replace('"status": "diverged"', '"status": "ok"')),
        "a unit changed": (text, meta.replace('"x1": "m"', '"x1": "mm"')),
        "one value edited": ("".join(lines[:5] + [lines[5].replace("0", "1", 1)] + lines[6:]),
                             meta),
        "last row dropped": ("".join(lines[:-1]), meta),
        "a row duplicated": ("".join(lines + [lines[-1]]), meta),
        "header renamed": ("".join([lines[0].replace("x1", "x2")] + lines[1:]), meta),
        "the sidecar of another run": (text, csv_sidecar(other).read_text()),
        "the table of another run": (other.read_text(), meta),
    }
    for what, (table, sidecar) in cases.items():
        assert (table, sidecar) != (text, meta), what
        path.write_text(table)
        side.write_text(sidecar)
        with pytest.raises(EhssError, match="corrupt"):
            load_result(path)
    path.write_text(text)
    side.unlink()
    with pytest.raises(EhssError, match="no metadata file 'r.csv.json'"):
        load_result(path)


def test_sample_count_and_digest_in_the_metadata(tmp_path):
    r = _result()
    meta = json.loads(csv_sidecar(r.save(tmp_path / "r.csv")).read_text())
    assert meta["samples"] == len(r) == 51
    assert len(meta["sha256"]) == 64 and meta["format_version"] == 2


def test_format_1_files_still_load(tmp_path):
    """A file written before the digest existed (format 1, one-file CSV layout) loads as
    before."""
    r = _result()
    meta = json.loads(csv_sidecar(r.save(tmp_path / "r.csv")).read_text())
    meta["format_version"] = 1
    del meta["samples"], meta["sha256"]
    path = tmp_path / "old.csv"
    path.write_text(_one_file_csv(r, meta))
    assert _same(load_result(path), r)


def test_one_file_csv_layout_still_loads_and_is_checked(tmp_path):
    """CSV files of the layout before the sidecar (metadata in a first comment line, format 2
    with the digest) load exactly, and an edit is still refused."""
    r = _result()
    meta = json.loads(csv_sidecar(r.save(tmp_path / "r.csv")).read_text())
    path = tmp_path / "old.csv"
    text = _one_file_csv(r, meta)
    path.write_text(text)
    assert _same(load_result(path), r)
    lines = text.splitlines(keepends=True)
    for edited in (text.replace('"status": "diverged"', '"status": "ok"'),
                   "".join(lines[:5] + [lines[5].replace("0", "1", 1)] + lines[6:]),
                   "".join(lines[:1] + [lines[1].replace("x1 [m]", "x2 [m]")] + lines[2:])):
        assert edited != text
        path.write_text(edited)
        with pytest.raises(EhssError, match="corrupt"):
            load_result(path)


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
    import ehss.metrics
    from ehss.cli.main import main

    def broken(*_a, **_k):
        raise OverflowError("(34, 'Numerical result out of range')")

    # the command scores through ehss.metrics.window_metrics, looked up when it scores
    monkeypatch.setattr(ehss.metrics, "window_metrics", broken)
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
    cap = capsys.readouterr()
    assert rc == 0
    assert "would hold 2 logged sample(s)" in cap.err and "will be blank" in cap.err
    doc = json.loads((out / "metrics.json").read_text())
    assert doc["kb_held_whole_run"] is None
    line = next(ln for ln in cap.out.splitlines() if ln.startswith("|z1| < k_b whole run"))
    assert "yes" not in line


def test_a_window_outside_the_run_or_between_samples_is_refused(tmp_path, capsys):
    """A metric window that holds fewer than 2 logged samples (before the run's start, or
    between two samples) used to exit 0 with blank metrics and no word why: now refused up
    front (exit 2, nothing written, the count and the log interval said)."""
    from ehss.cli.main import main

    base = ["simulate", str(EXAMPLE), "--no-figures", "-q", "--duration", "0.01"]  # 1 kHz log
    for window, held in (("--window=-1,-0.5", 0), ("--window=0.0031,0.0039", 0),
                         ("--window=0.0095,0.02", 1)):  # t = 0.01 (the end) only
        out = tmp_path / "o"
        assert main([*base, "--out", str(out), window]) == 2, window
        err = capsys.readouterr().err
        assert f"would hold {held} logged sample(s) (one every 0.001 s" in err, err
        assert len(err.strip().splitlines()) == 1 and not out.exists()
    out = tmp_path / "ok"
    assert main([*base, "--out", str(out), "--window=0.0075,0.0095"]) == 0  # 8, 9 ms
    assert json.loads((out / "metrics.json").read_text())["kb_held_whole_run"] is None
    assert "would hold 2 logged sample(s)" in capsys.readouterr().err
