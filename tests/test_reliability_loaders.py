"""Loaders verify what they read (issue 27): ``load_study``, ``load_batch``/``load_metrics`` and
``load_result`` check sizes, SHA-256 and completeness against the manifest or journal and
refuse (or with ``partial=True`` warn and mark) what does not match; a damaged file is one
ehss error, never a raw pyarrow, numpy or zipfile exception; ``load_study(partial=True)``
survives the study's final merge happening while it reads."""

from __future__ import annotations

import json
import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("SALib")
pytest.importorskip("tqdm")
pd = pytest.importorskip("pandas")
pq = pytest.importorskip("pyarrow.parquet")
pa = pytest.importorskip("pyarrow")

from _study_files import beta_e, comparison, study_head  # noqa: E402
from ehss.cli.main import main  # noqa: E402
from ehss.cli.study import load_study_config  # noqa: E402
from ehss.errors import EhssError, IncompleteWarning, IntegrityError  # noqa: E402
from ehss.outputs import JOURNAL, MANIFEST  # noqa: E402
from ehss.study import load_study, run_study  # noqa: E402

SCENARIO = comparison(delta1=False)
STUDY = study_head(n=4, seed=3) + beta_e(dist=None)


@pytest.fixture(scope="module")
def studies(tmp_path_factory):
    d = tmp_path_factory.mktemp("studies")
    (d / "scenario.toml").write_text(SCENARIO)
    (d / "study.toml").write_text(STUDY)
    spec = load_study_config(d / "study.toml")
    run_study(spec, d / "complete", report=False)
    with pytest.raises(KeyboardInterrupt):  # StudyInterrupted: one of two chunks done
        run_study(spec, d / "unfinished", report=False, max_chunks=1)
    return d


def _copy(studies, name, tmp_path) -> Path:
    dst = tmp_path / name
    shutil.copytree(studies / name, dst)
    return dst


def test_an_edited_table_is_refused_and_partial_marks_it(studies, tmp_path):
    f = _copy(studies, "complete", tmp_path)
    good = load_study(f)
    assert good.attrs["complete"] is True
    t = pq.read_table(f / "results.parquet")
    beta = t.column("beta_e").to_numpy().copy()
    beta[0] = 1.01
    t = t.set_column(t.schema.get_field_index("beta_e"), "beta_e", pa.array(beta))
    pq.write_table(t, f / "results.parquet")
    with pytest.raises(IntegrityError, match="changed since"):
        load_study(f)
    with pytest.warns(IncompleteWarning):
        df = load_study(f, partial=True)
    assert df.attrs["complete"] is False and df["beta_e"].iloc[0] == 1.01


@pytest.mark.parametrize("damage", ["cut", "garbage"])
def test_a_damaged_table_is_one_ehss_error(studies, tmp_path, damage):
    f = _copy(studies, "complete", tmp_path)
    p = f / "results.parquet"
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2] if damage == "cut" else b"PAR1" + b"\0" * 100)
    for partial in (False, True):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", IncompleteWarning)
            with pytest.raises(IntegrityError):
                load_study(f, partial=partial)


def test_an_edited_study_file_is_refused(studies, tmp_path):
    f = _copy(studies, "complete", tmp_path)
    doc = json.loads((f / "study.json").read_text())
    doc["spec"]["seed"] = 4
    (f / "study.json").write_text(json.dumps(doc))
    with pytest.raises(IntegrityError):
        load_study(f)
    (f / "study.json").write_text("{ not json")
    with pytest.raises(IntegrityError):
        load_study(f, partial=True)


def test_a_cut_or_deleted_chunk_of_an_unfinished_study(studies, tmp_path):
    f = _copy(studies, "unfinished", tmp_path)
    with pytest.raises(EhssError, match="not finished"):
        load_study(f)
    with pytest.warns(IncompleteWarning):
        df = load_study(f, partial=True)
    assert len(df) == 4 and df.attrs["complete"] is False
    (chunk,) = (f / "chunks").glob("chunk-*.parquet")
    chunk.write_bytes(chunk.read_bytes()[:100])
    with pytest.warns(IncompleteWarning, match="changed since"):
        df = load_study(f, partial=True)
    assert len(df) == 0
    chunk.unlink()
    with pytest.warns(IncompleteWarning, match="missing"):
        assert len(load_study(f, partial=True)) == 0


def test_partial_load_racing_the_final_merge_reads_the_finished_table(studies, tmp_path,
                                                                      monkeypatch):
    """The journal is read, then the study finishes (chunks merged into results.parquet and
    removed, manifest written) before the chunks are read: the finished table comes back."""
    f = _copy(studies, "unfinished", tmp_path)
    complete = studies / "complete"
    real = json.loads
    fired = []

    def merge_after_reading_the_journal(text, *a, **k):
        doc = real(text, *a, **k)
        if not fired and isinstance(doc, dict) and "study" in doc and "files" in doc:
            fired.append(1)
            shutil.rmtree(f / "chunks")
            (f / JOURNAL).unlink()
            for p in complete.rglob("*"):
                if p.is_file():
                    (f / p.relative_to(complete)).parent.mkdir(parents=True, exist_ok=True)
                    shutil.copy2(p, f / p.relative_to(complete))
        return doc

    monkeypatch.setattr(json, "loads", merge_after_reading_the_journal)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IncompleteWarning)
        df = load_study(f, partial=True)
    monkeypatch.setattr(json, "loads", real)
    assert fired
    assert df.attrs["complete"] is True
    assert df.equals(load_study(complete))


def test_study_merge_refuses_a_damaged_shard(studies, tmp_path, capsys):
    d = tmp_path / "s"
    (d).mkdir()
    (d / "scenario.toml").write_text(SCENARIO)
    (d / "study.toml").write_text(STUDY)
    spec = load_study_config(d / "study.toml")
    for k in (1, 2):
        run_study(spec, d / f"shard{k}", shard=(k, 2), report=False)
    p = d / "shard2" / "results.parquet"
    p.write_bytes(p.read_bytes()[:-50])
    code = main(["study", "merge", str(d / "shard1"), str(d / "shard2"), "--out",
                 str(d / "merged")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "shard2" in err, err
    assert not (d / "merged").exists()


# ----------------------------------------------------------------------------- batches
@pytest.fixture(scope="module")
def batch(tmp_path_factory):
    from ehss.simulation import Scenario, simulate_batch
    from ehss.simulation.scenario import SimSettings

    d = tmp_path_factory.mktemp("batch")
    scs = [Scenario(seed=k, sim=SimSettings(duration=0.01, dt=2e-5, log_rate=1000.0))
           for k in range(3)]
    simulate_batch(scs, out=d / "results", chunk_size=1)
    simulate_batch(scs, out=d / "metrics", chunk_size=1, metrics_only=True)
    return d


def _batch_copy(batch, name, tmp_path) -> Path:
    dst = tmp_path / name
    shutil.copytree(batch / name, dst)
    return dst


@pytest.mark.parametrize("kind", ["results", "metrics"])
def test_an_edited_n_in_a_batch_manifest_is_refused(batch, tmp_path, kind):
    from ehss.simulation.batch_store import load_batch, load_metrics

    f = _batch_copy(batch, kind, tmp_path)
    load = load_batch if kind == "results" else load_metrics
    assert len(load(f) if kind == "results" else load(f)["index"]) == 3
    m = json.loads((f / "manifest.json").read_text())
    m["n"] = 2
    (f / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(IntegrityError, match="n = 2"):
        load(f)


def test_a_damaged_or_deleted_batch_chunk_is_one_ehss_error(batch, tmp_path):
    from ehss.simulation.batch_store import load_batch, load_metrics

    f = _batch_copy(batch, "results", tmp_path)
    b = load_batch(f)
    chunk = sorted(f.glob("results-*.npz"))[1]
    chunk.write_bytes(chunk.read_bytes()[:200])
    with pytest.raises(IntegrityError):
        b[1]
    chunk.unlink()
    with pytest.raises(IntegrityError, match="missing"):
        load_batch(f)[1]
    g = _batch_copy(batch, "metrics", tmp_path)
    chunk = sorted(g.glob("metrics-*.parquet"))[0]
    chunk.write_bytes(chunk.read_bytes()[:-30])
    with pytest.raises(IntegrityError):
        load_metrics(g)


# ----------------------------------------------------------------------------- results
@pytest.fixture(scope="module")
def run_folder(tmp_path_factory):
    d = tmp_path_factory.mktemp("run")
    cfg = d / "s.toml"
    cfg.write_text('[sim]\nduration = 0.01\ndt = 2e-5\n[controller]\ntype = "BC"\n')
    assert main(["simulate", str(cfg), "--out", str(d / "out"), "--no-figures", "-q"]) == 0
    return d / "out"


def test_an_edited_result_file_is_refused_and_partial_marks_it(run_folder, tmp_path):
    from ehss.simulation.result import Result, load_result

    f = tmp_path / "out"
    shutil.copytree(run_folder, f)
    res = load_result(f / "result.npz")
    sig = dict(res.signals)
    sig["y"] = np.asarray(sig["y"]) + 1e-3
    Result(signals=sig, units=res.units, config=res.config, seed=res.seed,
           version=res.version, status=res.status, message=res.message,
           stats=res.stats).save(f / "result.npz")
    with pytest.raises(IntegrityError, match="changed since"):
        load_result(f / "result.npz")
    with pytest.warns(IncompleteWarning):
        marked = load_result(f / "result.npz", partial=True)
    assert "not verified" in marked.message
    # outside a run folder the same file is read as it is
    shutil.copy(f / "result.npz", tmp_path / "loose.npz")
    assert load_result(tmp_path / "loose.npz").status == "ok"


def test_a_result_the_journal_does_not_record_is_refused(run_folder, tmp_path):
    from ehss.simulation.result import load_result

    f = tmp_path / "out"
    shutil.copytree(run_folder, f)
    m = json.loads((f / MANIFEST).read_text())
    journal = {**m, "files": {k: v for k, v in m["files"].items() if k != "result.npz"}}
    (f / MANIFEST).unlink()
    (f / JOURNAL).write_text(json.dumps({**journal, "files": {**journal["files"],
                                                             "result.npz": None}}))
    with pytest.raises(IntegrityError, match="did not finish"):
        load_result(f / "result.npz")
