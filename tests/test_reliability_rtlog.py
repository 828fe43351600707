"""``load_rt_log`` verifies what it reads (issue 27, item 6): each log chunk against the size
and SHA-256 the folder's manifest (a finished run) or journal (a killed one) recorded, the chunk
and tick numbers contiguous; a deleted, edited, cut or foreign chunk is one IntegrityError
naming the file, or with ``partial=True`` an IncompleteWarning and a Result marked
'interrupted' holding the rows up to the first chunk that does not verify."""

import json
import shutil

import numpy as np
import pytest

from ehss.cli.main import main
from ehss.errors import EhssError, IncompleteWarning, IntegrityError
from ehss.outputs import JOURNAL, MANIFEST
from ehss.realtime.runtime import load_rt_log

CONFIG = "examples/bench_rt.toml"
TICKS = 1501  # 1.5 s at 1 kHz: chunks of 500, 500, 500 and 1 rows


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    out = tmp_path_factory.mktemp("rtlog") / "run"
    assert main(["rt", "run", CONFIG, "--backend", "mock", "--unpaced", "--duration", "1.5",
                 "--out", str(out), "-q"]) == 0
    return out


@pytest.fixture
def run(finished, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(finished, out)
    return out


def _chunks(out):
    return sorted((out / "log").glob("chunk_*.npy"))


def _refused(out, name):
    with pytest.raises(IntegrityError) as exc:
        load_rt_log(out)
    msg = str(exc.value)
    assert name in msg and "\n" not in msg, msg
    assert exc.value.path is not None and exc.value.path.endswith(name)
    return msg


def _partial(out, rows):
    with pytest.warns(IncompleteWarning):
        res = load_rt_log(out, partial=True)
    assert res.status == "interrupted" and "not verified" in res.message
    assert len(res) == rows
    np.testing.assert_array_equal(res["tick"], np.arange(rows))
    return res


def test_a_complete_folder_loads_as_it_was_written(run):
    assert len(_chunks(run)) == 4
    res = load_rt_log(run)
    assert res.status == "ok" and len(res) == TICKS
    np.testing.assert_array_equal(res["tick"], np.arange(TICKS))


def test_a_deleted_chunk_is_refused_not_a_gap(run):
    # before: a status-ok Result with a 500-tick gap
    (run / "log" / "chunk_000001.npy").unlink()
    assert "missing" in _refused(run, "chunk_000001.npy")
    _partial(run, 500)


def test_an_edited_chunk_is_refused(run):
    p = run / "log" / "chunk_000002.npy"
    a = np.load(p)
    a[7, 0] += 1e-3  # the same size, one value changed
    np.save(p, a)
    assert "changed" in _refused(run, "chunk_000002.npy")
    _partial(run, 1000)


def test_a_cut_chunk_is_refused(run):
    p = run / "log" / "chunk_000002.npy"
    p.write_bytes(p.read_bytes()[:1000])
    _refused(run, "chunk_000002.npy")
    _partial(run, 1000)


def test_a_foreign_chunk_is_refused(run):
    shutil.copy(run / "log" / "chunk_000000.npy", run / "log" / "chunk_000004.npy")
    assert "not listed" in _refused(run, "chunk_000004.npy")
    _partial(run, TICKS)


def test_an_edited_summary_is_refused(run):
    p = run / "rt_summary.json"
    doc = json.loads(p.read_text())
    doc["state"] = "STOPPED" if doc["state"] != "STOPPED" else "FAULT"
    p.write_text(json.dumps(doc))
    _refused(run, "rt_summary.json")


def _as_killed(out):
    """The folder as a target killed after its last chunk leaves it: the journal (files
    recorded), no summary, no result, no manifest."""
    man = json.loads((out / MANIFEST).read_text())
    for name in ("rt_summary.json", "result.npz", "faults.json", "metrics.json"):
        (out / name).unlink()
        man["files"].pop(name)
    man.pop("finished")
    (out / JOURNAL).write_text(json.dumps(man))
    (out / MANIFEST).unlink()


def test_a_killed_run_loads_marked_interrupted(run):
    _as_killed(run)
    res = load_rt_log(run)
    assert res.status == "interrupted" and len(res) == TICKS


def test_a_killed_run_with_a_deleted_chunk_is_refused(run):
    _as_killed(run)
    (run / "log" / "chunk_000000.npy").unlink()
    _refused(run, "chunk_000000.npy")
    _partial(run, 0)


def test_the_chunk_being_written_is_left_out_not_refused(run):
    # a live run (or one killed mid-write): the journal names the last chunk, not yet whole
    _as_killed(run)
    doc = json.loads((run / JOURNAL).read_text())
    doc["files"]["log/chunk_000004.npy"] = None
    (run / JOURNAL).write_text(json.dumps(doc))
    res = load_rt_log(run)
    assert len(res) == TICKS and "being written" in res.message


def _without_records(out):
    (out / MANIFEST).unlink()


def test_without_records_a_cut_chunk_is_one_ehss_error(run):
    _without_records(run)
    p = run / "log" / "chunk_000001.npy"
    p.write_bytes(p.read_bytes()[:200])
    msg = _refused(run, "chunk_000001.npy")
    assert "damaged" in msg


def test_without_records_a_deleted_chunk_is_a_gap(run):
    _without_records(run)
    (run / "log" / "chunk_000001.npy").unlink()
    assert "gap" in _refused(run, "chunk_000001.npy")


def test_without_records_renumbered_chunks_show_the_tick_gap(run):
    # a chunk deleted and the others renamed to hide it: the tick numbers still show the gap
    _without_records(run)
    log = run / "log"
    (log / "chunk_000001.npy").unlink()
    (log / "chunk_000002.npy").rename(log / "chunk_000001.npy")
    (log / "chunk_000003.npy").rename(log / "chunk_000002.npy")
    assert "not contiguous" in _refused(run, "chunk_000001.npy")
    _partial(run, 500)


def test_a_folder_without_rt_meta_is_refused_even_partial(run):
    (run / "rt_meta.json").unlink()
    with pytest.raises(EhssError, match="not a real-time run folder"):
        load_rt_log(run, partial=True)
