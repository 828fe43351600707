"""Output folders are transactions (issue 13, ehss.outputs): one whole run per folder with a
manifest written last, visibly incomplete after a kill, never mixed with another run."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ehss.cli.main import main
from ehss.errors import EhssError
from ehss.outputs import JOURNAL, MANIFEST, verify_output

ROOT = Path(__file__).resolve().parents[1]
GOOD = '[sim]\nduration = 0.002\n[controller]\ntype = "OCNCS"\n'
CLI = [sys.executable, "-u", "-c", "import sys; from ehss.cli.main import main; sys.exit(main())"]


def _simulate(tmp_path, out, *extra, text=GOOD):
    cfg = tmp_path / "c.toml"
    cfg.write_text(text)
    return main(["simulate", str(cfg), "--out", str(out), "-q", "--no-figures", *extra])


def test_a_run_folder_has_a_manifest_of_every_file(tmp_path, capsys):
    out = tmp_path / "o"
    assert _simulate(tmp_path, out) == 0
    doc = verify_output(out)
    on_disk = {p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()}
    assert set(doc["files"]) == on_disk - {MANIFEST}
    assert not (out / JOURNAL).exists() and doc["command"].startswith("ehss simulate")


def test_a_second_run_is_refused_unless_overwrite(tmp_path, capsys):
    out = tmp_path / "o"
    assert _simulate(tmp_path, out) == 0
    before = (out / MANIFEST).read_text()
    assert _simulate(tmp_path, out) == 2
    assert "holds a previous run" in capsys.readouterr().err
    assert (out / MANIFEST).read_text() == before  # untouched
    assert _simulate(tmp_path, out, "--overwrite") == 0
    assert json.loads((out / MANIFEST).read_text())["run_id"] != json.loads(before)["run_id"]
    verify_output(out)


def test_overwrite_never_removes_files_ehss_did_not_write(tmp_path, capsys):
    out = tmp_path / "o"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    assert _simulate(tmp_path, out) == 2
    assert "did not write" in capsys.readouterr().err
    assert _simulate(tmp_path, out / "sub") == 0
    (out / "sub" / "mine.txt").write_text("mine")
    assert _simulate(tmp_path, out / "sub", "--overwrite") == 2
    assert "mine.txt is not one" in capsys.readouterr().err
    assert (out / "sub" / "mine.txt").read_text() == "mine"
    verify_output(out / "sub")  # the previous run is still whole


def test_verify_detects_changes_and_paths_outside(tmp_path, capsys):
    out = tmp_path / "o"
    assert _simulate(tmp_path, out) == 0
    (out / "metrics.json").write_text("{}")
    with pytest.raises(EhssError, match="changed"):
        verify_output(out)
    out2 = tmp_path / "o2"
    assert _simulate(tmp_path, out2) == 0
    doc = json.loads((out2 / MANIFEST).read_text())
    doc["files"] = {"../elsewhere": {"bytes": 0, "sha256": ""}, **doc["files"]}
    (out2 / MANIFEST).write_text(json.dumps(doc))
    with pytest.raises(EhssError, match="outside the folder"):
        verify_output(out2)


def test_kill_9_leaves_a_visibly_incomplete_folder(tmp_path):
    cfg = tmp_path / "long.toml"
    cfg.write_text('[sim]\nduration = 300.0\ndt = 1e-6\nlog_rate = 1000\n'
                   '[controller]\ntype = "OCNCS"\n')
    out = tmp_path / "o"
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    p = subprocess.Popen(CLI + ["simulate", str(cfg), "--out", str(out), "--no-figures"],
                         env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    for line in p.stderr:
        if "simulating" in line:
            break
    time.sleep(0.5)
    p.send_signal(signal.SIGKILL)
    p.wait(timeout=30)
    assert (out / JOURNAL).exists() and not (out / MANIFEST).exists()
    with pytest.raises(EhssError, match="incomplete"):
        verify_output(out)
    short = [*CLI, "simulate", str(cfg), "--out", str(out), "--duration", "0.002", "-q",
             "--no-figures"]
    r = subprocess.run(short, env=env, capture_output=True, text=True)
    assert r.returncode == 2 and "unfinished run" in r.stderr
    r = subprocess.run([*short, "--overwrite"], env=env, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    verify_output(out)


def test_compare_overwrite_leaves_nothing_of_the_other_run(tmp_path, capsys):
    """The issue's defect: a compare (or reproduce) into a folder of another run left its
    runs/*.npz, tables and figures beside the new ones. Refused without --overwrite; with it,
    the folder holds exactly the new run (labels and figures of the old one gone)."""
    def cfg(labels):
        path = tmp_path / f"{'-'.join(labels)}.toml"
        path.write_text('[sim]\nduration = 0.002\ndt = 1e-5\n' + "".join(
            f'[[controllers]]\nlabel = "{lb}"\ncontroller = {{ type = "OCNCS" }}\n'
            for lb in labels))
        return str(path)

    out = tmp_path / "o"
    assert main(["compare", cfg(["a", "b"]), "--out", str(out), "-q"]) == 0  # with figures
    old = {p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()}
    assert {"runs/a.npz", "runs/b.npz", "tracking_a.png"} <= old
    new = ["compare", cfg(["c"]), "--out", str(out), "-q", "--no-figures"]
    assert main(new) == 2 and "holds a previous run" in capsys.readouterr().err
    assert {p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()} == old
    assert main([*new, "--overwrite"]) == 0
    doc = verify_output(out)
    on_disk = {p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()}
    assert on_disk == set(doc["files"]) | {MANIFEST} == {MANIFEST, "result.npz", "metrics.json"}


# ---------------------------------------------------------------- the commit's hashes (issue 27)
def _hashes(monkeypatch):
    """Count the files ehss.outputs hashes from here on."""
    import ehss.outputs as O

    seen: list[str] = []
    real = O.sha256_file

    def counting(p):
        seen.append(Path(p).name)
        return real(p)

    monkeypatch.setattr(O, "sha256_file", counting)
    return seen


def test_commit_reuses_the_hash_of_a_file_unchanged_since_written(tmp_path, monkeypatch):
    from ehss.outputs import open_output, sha256_file, write_bytes_atomic

    run = open_output(tmp_path / "o", command="t")
    write_bytes_atomic(tmp_path / "o" / "a.bin", b"x" * 5000)
    seen = _hashes(monkeypatch)
    run.commit()
    assert seen == []  # the journal's SHA-256 of a.bin, not a second read
    doc = verify_output(tmp_path / "o")
    assert doc["files"]["a.bin"] == {"bytes": 5000,
                                     "sha256": sha256_file(tmp_path / "o" / "a.bin")}


def test_commit_rehashes_a_file_changed_since_written_even_with_its_mtime_set_back(
        tmp_path, monkeypatch):
    from ehss.outputs import open_output, write_bytes_atomic

    run = open_output(tmp_path / "o", command="t")
    p = tmp_path / "o" / "a.bin"
    write_bytes_atomic(p, b"x" * 5000)
    st = p.stat()
    with open(p, "r+b") as fh:  # the same size, edited in place, the mtime put back
        fh.write(b"y")
    os.utime(p, ns=(st.st_atime_ns, st.st_mtime_ns))
    seen = _hashes(monkeypatch)
    run.commit()
    assert seen == ["a.bin"]
    verify_output(tmp_path / "o")  # the manifest describes the bytes on disk


def test_commit_hashes_a_file_not_written_through_the_journal(tmp_path, monkeypatch):
    from ehss.outputs import open_output

    run = open_output(tmp_path / "o", command="t")
    (tmp_path / "o" / "b.txt").write_text("plain")
    seen = _hashes(monkeypatch)
    run.commit()
    assert seen == ["b.txt"]
    verify_output(tmp_path / "o")


def test_held_records_leave_a_killed_folder_visibly_unfinished(tmp_path):
    from ehss.outputs import open_output, write_bytes_atomic

    out = tmp_path / "o"
    run = open_output(out, command="t")
    write_bytes_atomic(out / "early.bin", b"1")
    run.reserve(out / "late.bin")
    run.hold()
    write_bytes_atomic(out / "late.bin", b"2")
    files = json.loads((out / JOURNAL).read_text())["files"]
    assert files["early.bin"]["bytes"] == 1
    assert files["late.bin"] is None  # named, not yet recorded: no journal write of its own
    named = []
    import ehss.outputs as O

    real = O.OutputRun._write_journal

    def spy(self):
        named.append(json.loads(json.dumps(self._files)))
        real(self)

    O.OutputRun._write_journal = spy
    try:
        write_bytes_atomic(out / "new.bin", b"3")  # not reserved: named before its write
    finally:
        O.OutputRun._write_journal = real
    assert len(named) == 1 and named[0]["new.bin"] is None
    run.close()  # as if killed here: --overwrite removes every file of the run
    open_output(out, command="t", overwrite=True).commit()
    assert sorted(p.name for p in out.iterdir()) == [MANIFEST]


def test_flush_writes_the_held_records(tmp_path):
    from ehss.outputs import open_output, write_bytes_atomic

    out = tmp_path / "o"
    run = open_output(out, command="t")
    run.hold()
    write_bytes_atomic(out / "a.bin", b"12")
    run.flush()
    assert json.loads((out / JOURNAL).read_text())["files"]["a.bin"]["bytes"] == 2
    run.commit()
    verify_output(out)
