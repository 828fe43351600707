"""Killed runs resume with nothing lost and nothing duplicated (issue 13): ``--resume`` for
``ehss compare`` and ``ehss reproduce``, ``simulate_batch(..., resume=True)``, and the journal
that makes a killed folder visibly incomplete and safe to overwrite."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

from ehss import SimSettings, paper_setup
from ehss.cli.main import main
from ehss.errors import ConfigError, EhssError, ParameterError
from ehss.outputs import JOURNAL, MANIFEST, SCRATCH, atomic_file, open_output, verify_output
from ehss.simulation.batch import simulate_batch
from ehss.simulation.batch_store import BatchIncompleteWarning, load_batch, load_metrics

ROOT = Path(__file__).resolve().parents[1]
CLI = [sys.executable, "-u", "-c", "import sys; from ehss.cli.main import main; sys.exit(main())"]
ENV = {**os.environ, "PYTHONPATH": str(ROOT / "src")}


def _kill_after(cmd: list[str], marker: str, timeout: float = 120.0) -> None:
    """Start ``cmd``, SIGKILL it as soon as a stderr line contains ``marker``."""
    p = subprocess.Popen(cmd, env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                         text=True)
    t0 = time.monotonic()
    seen = []
    for line in p.stderr:
        seen.append(line)
        if marker in line:
            p.send_signal(signal.SIGKILL)
            break
        assert time.monotonic() - t0 < timeout, "".join(seen)
    p.wait(timeout=30)
    assert p.returncode == -signal.SIGKILL, "".join(seen) + "\n(the run finished before the kill)"


def _run(cmd: list[str]) -> subprocess.CompletedProcess:
    r = subprocess.run(cmd, env=ENV, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    return r


def _journal(out: Path) -> dict:
    return json.loads((out / JOURNAL).read_text())


def _without_walls(doc):
    """A metrics.json / results.json document without its wall-clock fields."""
    if isinstance(doc, dict):
        return {k: _without_walls(v) for k, v in doc.items()
                if "wall" not in k and not k.startswith("timings")
                and k not in ("generated", "command")}
    if isinstance(doc, list):
        return [_without_walls(v) for v in doc]
    return doc


# ------------------------------------------------------------------ the journal, in-process
def test_the_journal_names_a_file_before_it_is_written_and_records_it_after(tmp_path):
    out = tmp_path / "o"
    txn = open_output(out, command="test", config={"a": 1})
    try:
        with atomic_file(out / "x.txt") as tmp:
            tmp.write_text("partial")
            assert _journal(out)["files"] == {"x.txt": None}  # write-ahead
            assert not (out / "x.txt").exists()
        entry = _journal(out)["files"]["x.txt"]
        assert entry["bytes"] == 7 and len(entry["sha256"]) == 64
        assert txn.finished(out / "x.txt") and not txn.finished(out / "y.txt")
        with pytest.raises(RuntimeError), atomic_file(out / "y.txt") as tmp:
            tmp.write_text("never")
            raise RuntimeError("a failed write")
        assert not (out / "y.txt").exists() and not list(out.glob(".*.tmp"))
    finally:
        txn.close()


def test_overwrite_and_resume_of_a_killed_folder(tmp_path):
    out = tmp_path / "o"
    txn = open_output(out, command="test", config={"a": 1})
    with atomic_file(out / "runs" / "done.npz") as tmp:
        tmp.write_bytes(b"whole")
    with pytest.raises(KeyboardInterrupt), atomic_file(out / "half.csv") as tmp:
        tmp.write_bytes(b"written, never renamed")
        raise KeyboardInterrupt  # the process dies here: the journal names half.csv, unfinished
    txn.close()
    (out / "half.csv").write_bytes(b"renamed, but the kill came before the journal recorded it")
    (out / ".half.csv.123.tmp").write_bytes(b"left by a killed save")
    assert _journal(out)["files"]["half.csv"] is None
    # another configuration is refused; --overwrite and --resume exclude each other
    with pytest.raises(ConfigError, match="another configuration"):
        open_output(out, command="test", config={"a": 2}, resume=True)
    with pytest.raises(ConfigError, match="exclude"):
        open_output(out, command="test", config={"a": 1}, resume=True, overwrite=True)
    again = open_output(out, command="test", config={"a": 1}, resume=True)
    try:
        assert again.resumed and not again.complete
        assert again.finished(out / "runs" / "done.npz")
        assert not again.finished(out / "half.csv")
        assert sorted(p.name for p in out.rglob("*") if p.is_file()) == [JOURNAL, "done.npz"]
        again.commit()
    finally:
        again.close()
    verify_output(out)
    # a complete folder: resume says there is nothing to do; overwrite empties it
    done = open_output(out, command="test", config={"a": 1}, resume=True)
    assert done.complete
    fresh = open_output(out, command="test", config={"a": 3}, overwrite=True)
    fresh.close()
    assert sorted(p.name for p in out.rglob("*") if p.is_file()) == [JOURNAL]


def test_a_killed_folder_with_results_can_be_overwritten(tmp_path, capsys):
    """Before the journal named its files, --overwrite refused a folder that a killed run had
    written results into (they looked like the user's)."""
    cfg = tmp_path / "c.toml"
    cfg.write_text('[sim]\nduration = 0.002\n[controller]\ntype = "OCNCS"\n')
    out = tmp_path / "o"
    txn = open_output(out, command="killed", config=None)
    with atomic_file(out / "result.npz") as tmp:
        tmp.write_bytes(b"x")
    txn.close()
    assert main(["simulate", str(cfg), "--out", str(out), "-q", "--no-figures"]) == 2
    assert "unfinished run" in capsys.readouterr().err
    assert main(["simulate", str(cfg), "--out", str(out), "-q", "--no-figures",
                 "--overwrite"]) == 0
    verify_output(out)


# ------------------------------------------------------------------ kill -9, then resume
def test_simulate_killed_then_resumed_equals_an_uninterrupted_run(tmp_path):
    """``simulate --out`` killed mid-run (test_outputs kills one and overwrites it): the
    folder is incomplete, --resume runs it again (a single run has nothing finished to
    keep) and the result equals an uninterrupted run's row for row."""
    cfg = tmp_path / "c.toml"
    cfg.write_text('[sim]\nduration = 4.0\ndt = 1e-6\nlog_rate = 1000\n'
                   '[controller]\ntype = "OCNCS"\n')  # 4e6 steps, about 0.5 s
    args = ["simulate", str(cfg), "--no-figures"]
    out = tmp_path / "killed"
    _kill_after([*CLI, *args, "--out", str(out)], "simulating")
    assert (out / JOURNAL).exists() and not (out / MANIFEST).exists()
    with pytest.raises(EhssError, match="incomplete"):
        verify_output(out)
    r = _run([*CLI, *args, "--out", str(out), "--resume", "-q"])
    assert "resuming the unfinished run" in r.stderr, r.stderr
    verify_output(out)
    ref = tmp_path / "ref"
    assert main([*args, "--out", str(ref), "-q"]) == 0
    from ehss.simulation.result import load_result

    a, b = (load_result(d / "result.npz") for d in (out, ref))
    assert a.status == b.status == "ok" and len(a) == len(b) == 4001
    for k in b.signals:
        np.testing.assert_array_equal(a[k], b[k])
    assert (_without_walls(json.loads((out / "metrics.json").read_text()))
            == _without_walls(json.loads((ref / "metrics.json").read_text())))


def test_compare_killed_then_resumed_equals_an_uninterrupted_run(tmp_path):
    cfg = ROOT / "examples" / "paper_comparison.toml"
    args = ["compare", str(cfg), "--duration", "2", "--no-figures", "--format", "parquet"]
    out = tmp_path / "killed"
    _kill_after([*CLI, *args, "--out", str(out)], "[3/4]")
    assert (out / JOURNAL).exists() and not (out / MANIFEST).exists()
    with pytest.raises(EhssError, match="incomplete"):
        verify_output(out)
    recorded = {k for k, v in _journal(out)["files"].items() if v is not None}
    assert {"runs/BC.parquet", "runs/OCNCS.parquet"} <= recorded
    r = _run([*CLI, *args, "--out", str(out), "--resume"])
    assert r.stderr.count("kept from the unfinished run") == 2, r.stderr
    verify_output(out)
    ref = tmp_path / "ref"
    _run([*CLI, *args, "--out", str(ref), "-q"])
    for name in ("table2.csv", "table3.csv"):
        assert (out / name).read_bytes() == (ref / name).read_bytes(), name
    assert (_without_walls(json.loads((out / "metrics.json").read_text()))
            == _without_walls(json.loads((ref / "metrics.json").read_text())))
    from ehss.simulation.result import load_result

    for label in ("BC", "OCNCS", "ESMO-RABC", "ESMO-OCNCS"):
        a, b = (load_result(d / "runs" / f"{label}.parquet") for d in (out, ref))
        assert a.signals.keys() == b.signals.keys()
        for k in a.signals:
            np.testing.assert_array_equal(a[k], b[k])


def test_reproduce_killed_then_resumed_equals_an_uninterrupted_run(tmp_path):
    args = ["reproduce", "--controllers", "BC,OCNCS", "--duration", "0.5", "--dt", "2e-6",
            "--no-figures"]
    out = tmp_path / "killed"
    _kill_after([*CLI, *args, "--out", str(out)], "[sensitivity 4/")
    assert (out / JOURNAL).exists() and not (out / MANIFEST).exists()
    done = [k for k, v in _journal(out)["files"].items() if v is not None]
    assert {"runs/bc.npz", "runs/ocncs.npz"} <= set(done)
    assert sum(k.startswith(f"{SCRATCH}/") for k in done) >= 4
    r = _run([*CLI, *args, "--out", str(out), "--resume"])
    assert r.stderr.count("kept from the unfinished run") >= 3, r.stderr
    doc = verify_output(out)
    assert not (out / SCRATCH).exists() and not any(SCRATCH in k for k in doc["files"])
    ref = tmp_path / "ref"
    _run([*CLI, *args, "--out", str(ref), "-q"])
    for name in ("table2.csv", "table3.csv", "sensitivity.csv"):
        assert (out / name).read_bytes() == (ref / name).read_bytes(), name
    assert (_without_walls(json.loads((out / "results.json").read_text()))
            == _without_walls(json.loads((ref / "results.json").read_text())))


_BATCH = textwrap.dedent("""
    import sys
    from ehss import SimSettings, paper_setup
    from ehss.simulation.batch import simulate_batch

    def scenarios():
        return [paper_setup(name, sim=SimSettings(duration=0.02 * (1 + k % 3), dt=1e-6))
                for k in range(12) for name in ("BC", "OCNCS")]

    if __name__ == "__main__":
        def progress(done, total):
            print(f"chunk done {done}/{total}", file=sys.stderr, flush=True)
        simulate_batch(scenarios(), out=sys.argv[1], metrics_only=sys.argv[2] == "metrics",
                       chunk_size=3, progress=progress)
""")


@pytest.mark.parametrize("kind", ["metrics", "results"])
def test_simulate_batch_killed_then_resumed_equals_an_uninterrupted_run(tmp_path, kind):
    script = tmp_path / "batch.py"
    script.write_text(_BATCH)
    out = tmp_path / "b"
    _kill_after([sys.executable, str(script), str(out), kind], "chunk done 6/")
    m = json.loads((out / "manifest.json").read_text())
    assert m["complete"] is False and 2 <= len(m["files"]) < 8
    sys.path.insert(0, str(tmp_path))
    try:
        import batch  # noqa: PLC0415 - the script's scenarios, in this process
    finally:
        sys.path.remove(str(tmp_path))
    scenarios = batch.scenarios()
    metrics_only = kind == "metrics"
    with pytest.warns(BatchIncompleteWarning, match="incomplete batch"):
        part = load_metrics(out) if metrics_only else load_batch(out)
    n_part = len(part["index"]) if metrics_only else len(part)
    assert n_part == 3 * len(m["files"])
    with pytest.raises(ParameterError, match="already holds a batch"):
        simulate_batch(scenarios, out=out, metrics_only=metrics_only)
    with pytest.raises(ParameterError, match="other scenarios"):
        simulate_batch(scenarios[:-1], out=out, metrics_only=metrics_only, resume=True)
    got = simulate_batch(scenarios, out=out, metrics_only=metrics_only, resume=True,
                         chunk_size=5)  # the manifest's chunking wins
    ref = simulate_batch(scenarios, metrics_only=metrics_only)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # complete now: no warning
        again = load_metrics(out) if metrics_only else load_batch(out)
    if metrics_only:
        for table in (got, again):
            for col, want in ref.items():
                np.testing.assert_array_equal(table[col], want, err_msg=col)
    else:
        assert len(got) == len(again) == len(ref)
        for a, b in zip(again, ref, strict=True):
            assert a.status == b.status and a.config == b.config
            for k in b.signals:
                np.testing.assert_array_equal(a[k], b[k])


def test_batch_files_are_checked_on_load(tmp_path):
    out = tmp_path / "b"
    scenarios = [paper_setup(n, sim=SimSettings(duration=0.01, dt=1e-6)) for n in ("BC", "OCNCS")]
    simulate_batch(scenarios, out=out, metrics_only=True, chunk_size=1)
    m = json.loads((out / "manifest.json").read_text())
    assert m["complete"] is True and [e["name"] for e in m["files"]] == [
        "metrics-00000.parquet", "metrics-00001.parquet"]
    f = out / "metrics-00001.parquet"
    data = bytearray(f.read_bytes())
    data[len(data) // 2] ^= 0x01
    f.write_bytes(bytes(data))
    with pytest.raises(EhssError, match="changed since the batch wrote it"):
        load_metrics(out)
    m["files"][0]["name"] = "../elsewhere.parquet"
    (out / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(EhssError, match="not a file in the batch folder"):
        load_metrics(out)


def test_a_results_batch_manifest_must_name_files_inside_its_folder(tmp_path):
    """load_batch (and a resume) refuse a manifest whose chunk names leave the folder, as
    load_metrics and verify_output do: a file outside is never read as part of the batch."""
    out = tmp_path / "b"
    scenarios = [paper_setup(n, sim=SimSettings(duration=0.002, dt=1e-5)) for n in ("BC", "OCNCS")]
    simulate_batch(scenarios, out=out, chunk_size=1)
    assert len(load_batch(out)) == 2
    good = json.loads((out / "manifest.json").read_text())
    outside = tmp_path / "results-00000.npz"  # a whole chunk file, beside the folder
    outside.write_bytes((out / "results-00000.npz").read_bytes())
    for name in ("../results-00000.npz", str(outside), "sub/results-00000.npz", "..", ""):
        m = json.loads(json.dumps(good))
        m["files"][0]["name"] = name
        (out / "manifest.json").write_text(json.dumps(m))
        with pytest.raises(EhssError, match="not a file in the batch folder"):
            load_batch(out)
        with pytest.raises(EhssError, match="not a file in the batch folder"):
            simulate_batch(scenarios, out=out, chunk_size=1, resume=True)
    (out / "manifest.json").write_text(json.dumps(good))
    (out / "results-00000.npz").unlink()
    (out / "results-00000.npz").symlink_to(outside)  # the same bytes, outside the folder
    with pytest.raises(EhssError, match="links outside the batch folder"):
        load_batch(out)[0]
