"""Running a study: chunks of draws through :func:`~ehss.simulation.simulate_batch` (local
cores, or the workers of a dask.distributed cluster), one Parquet table appended chunk by
chunk, resumable after a kill.

Folder layout (an :mod:`ehss.outputs` transaction)
-------------------------------------------------
``study.json``
    The study as run (:meth:`~ehss.study.spec.StudySpec.to_dict`, SI), its hash, the ehss
    version: what ``--resume`` and ``ehss study merge`` check against.
``chunks/chunk-00000.parquet`` ...
    While the study runs: one file per finished chunk, each written under a temporary name,
    fsync'ed and renamed. The journal ``.ehss-incomplete.json`` lists the finished chunks
    (file, rows, SHA-256) and is rewritten atomically after each one, so a kill at any moment
    leaves a folder whose listed chunks are whole; a chunk file the journal does not list (the
    kill fell between its rename and the journal's) is removed and run again on ``--resume``.
``results.parquet``
    When every chunk is done: the table, a row per run in run order (draw-major, the
    controllers of a draw side by side); the chunk files are then removed.
``worst/<controller>/rank1-draw<k>.toml`` ...
    The worst runs of each controller as ready-to-run scenario files (``ehss simulate``);
    with ``signals`` also their full results (``.parquet``).
``report/``
    :mod:`ehss.study.report` (HTML, Markdown, figures as PNG and SVG).
``manifest.json``
    Written last (:meth:`ehss.outputs.OutputRun.commit`).

Table columns: ``run``, ``draw``, ``controller``, ``seed`` (the draw's noise seed, shared by
the controllers), one column per varied parameter (by name, SI), then the metrics table of
``simulate_batch(..., metrics_only=True)`` (``status``, the kernel's counters over every step
and the Tables 2-3 metrics on the window, :data:`~ehss.simulation.batch.METRIC_COLUMNS`)
and ``kb_held`` (status ok and no step with |z1| >= k_b).

The rows do not depend on the chunking, the shard, the number of threads or workers, or on
an interruption and resume: every run equals its single run bit for bit.
"""

from __future__ import annotations

import hashlib
import json
import os
import signal
import sys
import threading
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ehss._version import __version__
from ehss.errors import ConfigError, EhssError
from ehss.outputs import (
    JOURNAL,
    MANIFEST,
    OutputRun,
    atomic_file,
    open_output,
    sha256_file,
    write_json_atomic,
)
from ehss.study.spec import StudySpec

__all__ = ["StudyInterrupted", "load_study", "merge_studies", "run_chunk", "run_study",
           "study_columns"]

STUDY_FILE = "study.json"
RESULTS = "results.parquet"
CHUNKS = "chunks"
_METRIC_SKIP = ("index", "name", "seed")


class StudyInterrupted(KeyboardInterrupt):
    """A study stopped by Ctrl-C or SIGTERM after its chunk in flight; ``--resume``
    continues it."""

    def __init__(self, message: str, signal_number: int = 2):
        super().__init__(message)
        self.signal_number = signal_number


def spec_hash(spec: StudySpec) -> str:
    return hashlib.sha256(json.dumps(spec.to_dict(), sort_keys=True, default=str)
                          .encode()).hexdigest()


def study_columns(spec: StudySpec) -> list[str]:
    from ehss.simulation.batch_store import METRIC_COLUMNS

    return (["run", "draw", "controller", "seed"] + [p.name for p in spec.parameters]
            + [c for c in METRIC_COLUMNS if c not in _METRIC_SKIP] + ["kb_held"])


def chunk_bounds(spec: StudySpec) -> list[tuple[int, int]]:
    n = spec.draws()
    return [(a, min(n, a + spec.chunk_draws)) for a in range(0, n, spec.chunk_draws)]


# ----------------------------------------------------------------------------- one chunk
def run_chunk(spec: StudySpec | dict, first: int, values: dict[str, list], seeds: Sequence[int],
              threads: int | None = None):
    """Run draws ``first`` to ``first + len(seeds) - 1`` of ``spec`` (their parameter ``values``,
    one list per parameter, and noise ``seeds``) for every controller in one
    :func:`~ehss.simulation.simulate_batch` call, metrics only; returns the rows as a
    :class:`pyarrow.Table` (columns :func:`study_columns`). This is what a dask worker runs."""
    import pyarrow as pa

    from ehss.simulation import simulate_batch

    if isinstance(spec, dict):
        spec = StudySpec.from_dict(spec)
    labels = spec.labels
    scenarios = []
    meta: dict[str, list] = {"run": [], "draw": [], "controller": [], "seed": []}
    names = [p.name for p in spec.parameters]
    pcols: dict[str, list] = {n: [] for n in names}
    for j, seed in enumerate(seeds):
        draw = first + j
        vals = {n: values[n][j] for n in names}
        for c, label in enumerate(labels):
            scenarios.append(spec.scenario(label, vals, int(seed)))
            meta["run"].append(draw * len(labels) + c)
            meta["draw"].append(draw)
            meta["controller"].append(label)
            meta["seed"].append(int(seed))
            for n in names:
                pcols[n].append(vals[n])
    table = simulate_batch(scenarios, metrics_only=True, window=spec.window, threads=threads)
    cols: dict[str, Any] = {k: np.asarray(v, dtype=np.int64) if k != "controller" else v
                            for k, v in meta.items()}
    cols.update(pcols)
    for k, v in table.items():
        if k not in _METRIC_SKIP:
            cols[k] = v
    cols["kb_held"] = (np.asarray(table["status"]) == "ok") & (
        np.asarray(table["kb_violation_steps"]) == 0)
    return pa.table({k: cols[k] for k in study_columns(spec)})


def _write_parquet_atomic(path: Path, table) -> str:
    import pyarrow.parquet as pq

    with atomic_file(path) as tmp:  # named in the journal before it is written
        pq.write_table(table, tmp)
    return sha256_file(path)


# ----------------------------------------------------------------------------- the journal
class _Journal:
    """The folder's journal, with the finished chunks (see the module docstring)."""

    def __init__(self, run: OutputRun, folder: Path):
        self.run, self.folder = run, folder
        self.run.extra.setdefault("study", {}).setdefault("chunks", {})

    @property
    def chunks(self) -> dict[str, dict]:
        return self.run.extra["study"]["chunks"]

    def add(self, c: int, file: str, rows: int, sha: str) -> None:
        """Record a finished chunk file: one atomic journal write names it whole (size and
        SHA-256, :meth:`ehss.outputs.OutputRun.record`) and lists it among the chunks."""
        self.chunks[str(c)] = {"file": file, "rows": rows, "sha256": sha}
        self.run.record(self.folder / file)

    def set_files(self, files: Sequence[str]) -> None:
        for f in files:
            self.run.record(self.folder / f)


def _open(spec: StudySpec, folder: Path, *, resume: bool, overwrite: bool, command: str,
          shard: tuple[int, int] | None) -> tuple[_Journal | None, bool]:
    """(journal, done): open the folder for a new study, or reopen an interrupted one."""
    h = spec_hash(spec)
    if resume:
        sf = folder / STUDY_FILE
        if not sf.is_file():
            raise ConfigError(f"--resume {folder}: no {STUDY_FILE}: not a study folder; start "
                              "it without --resume", path="out")
        try:
            prev = json.loads(sf.read_text())
        except ValueError:
            raise ConfigError(f"--resume {folder}: {STUDY_FILE} is not valid JSON",
                              path="out") from None
        if prev.get("config_sha256") != h:
            raise ConfigError(f"--resume {folder}: the folder holds another study (its "
                              f"configuration differs from this one); resume it with the "
                              "configuration it was started with", path="out")
        if (prev.get("shard") or None) != (list(shard) if shard else None):
            raise ConfigError(f"--resume {folder}: started as shard {prev.get('shard')}, not "
                              f"{list(shard) if shard else None}", path="out")
        journal = folder / JOURNAL
        if not journal.is_file():
            if (folder / MANIFEST).is_file():
                return None, True  # complete already
            raise ConfigError(f"--resume {folder}: no journal and no manifest", path="out")
        run = open_output(folder, command=command, config=spec.to_dict(), resume=True)
        if run.complete:
            return None, True
        return _Journal(run, folder), False
    if overwrite and (folder / CHUNKS).is_dir():  # a chunk a kill left half-written
        for p in (folder / CHUNKS).glob(".chunk-*.parquet.*.tmp"):
            p.unlink()
    run = open_output(folder, command=command, config=spec.to_dict(), overwrite=overwrite)
    j = _Journal(run, folder)
    write_json_atomic(folder / STUDY_FILE, {
        "format": "ehss-study", "format_version": 1, "version": __version__,
        "config_sha256": h, "shard": list(shard) if shard else None, "spec": spec.to_dict()})
    j.set_files([STUDY_FILE])
    return j, False


def _clean(j: _Journal) -> None:
    """Drop chunk files the journal does not list, or whose contents changed."""
    folder = j.folder / CHUNKS
    listed = {v["file"] for v in j.chunks.values()}
    for c, v in list(j.chunks.items()):
        p = j.folder / v["file"]
        if not p.is_file() or sha256_file(p) != v["sha256"]:
            del j.chunks[c]
            listed.discard(v["file"])
    if folder.is_dir():
        for p in folder.iterdir():
            if f"{CHUNKS}/{p.name}" not in listed:
                p.unlink()


class _StopFlag:
    """SIGINT/SIGTERM: stop after the chunk in flight (a second Ctrl-C aborts at once)."""

    def __init__(self, say: Callable[[str], None]):
        self.signal = 0
        self.say = say
        self.previous: dict[int, Any] = {}

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for s in (signal.SIGINT, signal.SIGTERM):
                self.previous[s] = signal.signal(s, self._handle)
        return self

    def _handle(self, signum, frame):
        if self.signal:
            raise StudyInterrupted("interrupted again: stopped at once", signum)
        self.signal = signum
        self.say("stopping after the chunk in flight (Ctrl-C again to stop at once); "
                 "--resume continues the study")

    def __exit__(self, *exc):
        for s, h in self.previous.items():
            signal.signal(s, h)
        return False


# ----------------------------------------------------------------------------- the study
def run_study(spec: StudySpec, out: str | os.PathLike, *, resume: bool = False,
              overwrite: bool = False, shard: tuple[int, int] | None = None,
              dask: str | Any | None = None, threads: int | None = None,
              signals: bool = False, report: bool = True, quiet: bool = True,
              command: str = "ehss study", max_chunks: int | None = None) -> Path:
    """Run ``spec`` into folder ``out`` (layout in the module docstring) and return it.

    Parameters
    ----------
    resume : bool
        Continue an interrupted study in ``out`` (same spec): its finished chunks are kept,
        the rest run; the table equals that of an uninterrupted run row for row.
    overwrite : bool
        Replace a previous ehss run in ``out`` (:func:`ehss.outputs.open_output`).
    shard : (k, n) or None
        Run only chunks ``c`` with ``c % n == k - 1`` (1 <= k <= n); ``merge_studies`` joins
        the shards' folders.
    dask : str, distributed.Client or None
        A scheduler address (``tcp://host:8786``) or a Client: each chunk runs as one task
        on a worker (:func:`run_chunk`), results streamed back and written here.
    threads : int or None
        Threads of each local ``simulate_batch`` call (default numba's).
    signals : bool
        Also write the full results of the worst runs.
    report : bool
        Write the report. A shard writes neither the report nor the worst cases: ``ehss
        study merge`` does, from the whole table.
    quiet : bool
        No progress bar.
    max_chunks : int or None
        Stop (as if interrupted) after this many chunks: for tests and trial runs.
    """
    spec.check()
    if spec.kind == "tune":
        raise ConfigError("a tune study runs with ehss.study.tune.run_tune", path="study.kind")
    if shard is not None:
        k, n = shard
        if not (isinstance(k, int) and isinstance(n, int) and 1 <= k <= n):
            raise ConfigError(f"--shard K/N needs 1 <= K <= N, got {k}/{n}", path="shard")
    folder = Path(out)
    say = (lambda m: None) if quiet else (lambda m: print(f"ehss study: {m}", file=sys.stderr))
    journal, done = _open(spec, folder, resume=resume, overwrite=overwrite, command=command,
                          shard=shard)
    if done:
        say(f"{folder} is complete already")
        return folder
    _clean(journal)
    bounds = chunk_bounds(spec)
    mine = [c for c in range(len(bounds)) if shard is None or c % shard[1] == shard[0] - 1]
    todo = [c for c in mine if str(c) not in journal.chunks]
    cols, seeds = spec.design()
    nl = len(spec.labels)
    total = sum((bounds[c][1] - bounds[c][0]) * nl for c in mine)
    (folder / CHUNKS).mkdir(exist_ok=True)
    bar = _bar(total, total - sum((bounds[c][1] - bounds[c][0]) * nl for c in todo), quiet)

    def args_of(c):
        a, b = bounds[c]
        return a, {k: v[a:b] for k, v in cols.items()}, [int(s) for s in seeds[a:b]]

    def finish(c, table):
        name = f"{CHUNKS}/chunk-{c:05d}.parquet"
        sha = _write_parquet_atomic(folder / name, table)
        journal.add(c, name, table.num_rows, sha)
        bar.update(table.num_rows)

    ran = 0
    with _StopFlag(say) as stop:
        try:
            if dask is None:
                for c in todo:
                    if stop.signal or (max_chunks is not None and ran >= max_chunks):
                        break
                    finish(c, run_chunk(spec, *args_of(c), threads=threads))
                    ran += 1
            else:
                ran = _run_dask(spec, dask, todo, args_of, finish, stop, max_chunks)
        finally:
            bar.close()
    left = [c for c in mine if str(c) not in journal.chunks]
    if left:
        raise StudyInterrupted(
            f"stopped with {len(mine) - len(left)} of {len(mine)} chunks done; continue with "
            f"--resume", stop.signal or 2)
    _finalise(spec, folder, journal, mine, signals=signals, report=report and shard is None,
              worst=shard is None, say=say)
    return folder


def _bar(total: int, initial: int, quiet: bool):
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, unit="run", file=sys.stderr, disable=quiet,
                desc="ehss study", dynamic_ncols=True, smoothing=0.1)


def _run_dask(spec, address, todo, args_of, finish, stop, max_chunks) -> int:
    from distributed import Client, as_completed

    client = address if isinstance(address, Client) else Client(address, timeout="30s")
    try:
        workers = max(1, len(client.scheduler_info().get("workers", {})))
        d = spec.to_dict()
        queue = list(todo)
        limit = len(queue) if max_chunks is None else min(len(queue), max_chunks)
        queue = queue[:limit]
        pending = {}

        def submit():
            c = queue.pop(0)
            f = client.submit(run_chunk, d, *args_of(c), threads=1, pure=False,
                              key=f"ehss-chunk-{spec_hash(spec)[:12]}-{c}")
            pending[f] = c

        for _ in range(min(len(queue), 2 * workers)):
            submit()
        ac = as_completed(list(pending))
        ran = 0
        for f in ac:
            c = pending.pop(f)
            finish(c, f.result())
            ran += 1
            if queue and not stop.signal:
                submit()
                ac.add(list(pending)[-1])
        return ran
    finally:
        if not isinstance(address, Client):
            client.close()


def _read_table(path: Path):
    import pyarrow.parquet as pq

    return pq.read_table(path)


def _finalise(spec: StudySpec, folder: Path, journal: _Journal, mine: list[int], *,
              signals: bool, report: bool, worst: bool, say) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    files = [folder / journal.chunks[str(c)]["file"] for c in mine]
    schema = _read_table(files[0]).schema if files else None
    with atomic_file(folder / RESULTS) as tmp, pq.ParquetWriter(tmp, schema) as w:
        for f in files:
            w.write_table(pa.Table.from_batches(_read_table(f).to_batches(), schema))
    written = _after(spec, folder, signals=signals, report=report, say=say) if worst else []
    journal.set_files(written)
    journal.run.commit([folder / f for f in (STUDY_FILE, RESULTS, *written)])
    for f in files:  # the table holds them now; the manifest does not list them
        f.unlink()
    (folder / CHUNKS).rmdir()


def _after(spec, folder: Path, *, signals: bool, report: bool, say) -> list[str]:
    """Worst cases and the report of a finished table; returns the files written
    (relative)."""
    import pyarrow.parquet as pq

    from ehss.study.worst import write_worst

    df = pq.read_table(folder / RESULTS).to_pandas()
    written = write_worst(spec, df, folder / "worst", signals=signals)
    if report:
        from ehss.study.report import write_report

        written += write_report(spec, df, folder / "report")
        say(f"report: {folder / 'report' / 'report.html'}")
    return [Path(p).relative_to(folder).as_posix() for p in written]


# ----------------------------------------------------------------------------- reading back
def _study_doc(folder: Path) -> dict:
    sf = folder / STUDY_FILE
    if not sf.is_file():
        raise EhssError(f"{folder}: not an ehss study folder (no {STUDY_FILE})")
    return json.loads(sf.read_text())


def load_study(path: str | os.PathLike, *, partial: bool = False):
    """The table of the study in folder ``path`` as a pandas DataFrame (a row per run, the
    columns of the module docstring; ``df.attrs`` names the study, its kind, controllers and
    parameters; the whole study is in ``study.json``). A study still
    running or interrupted is refused unless ``partial=True`` (then: its finished chunks)."""
    import pandas as pd

    folder = Path(path)
    doc = _study_doc(folder)
    if (folder / RESULTS).is_file() and not (folder / JOURNAL).is_file():
        df = _read_table(folder / RESULTS).to_pandas()
    else:
        if not partial:
            raise EhssError(f"{folder}: the study is not finished (continue it with --resume, "
                            "or load_study(..., partial=True) for its finished chunks)")
        j = json.loads((folder / JOURNAL).read_text())
        chunks = j.get("study", {}).get("chunks", {})
        parts = [_read_table(folder / chunks[c]["file"]).to_pandas()
                 for c in sorted(chunks, key=int)]
        df = (pd.concat(parts, ignore_index=True) if parts
              else pd.DataFrame(columns=study_columns(StudySpec.from_dict(doc["spec"]))))
    spec = doc["spec"]  # small labels only: pandas copies attrs on every operation
    df.attrs = {"study": spec.get("name"), "kind": spec.get("kind"),
                "controllers": list(spec.get("scenarios", {})),
                "parameters": [p.get("name") or p["path"] for p in spec.get("parameters", [])],
                "shard": doc.get("shard")}
    return df


def merge_studies(shards: Sequence[str | os.PathLike], out: str | os.PathLike, *,
                  overwrite: bool = False, signals: bool = False, report: bool = True,
                  command: str = "ehss study merge") -> Path:
    """Join the folders of the shards of one study (``--shard K/N``, each complete) into
    folder ``out``, as if the study had run in one piece: its table (identical, row for
    row), worst cases and report."""
    import pandas as pd
    import pyarrow as pa

    docs = [_study_doc(Path(s)) for s in shards]
    if not docs:
        raise ConfigError("ehss study merge: give the shards' folders", path="shards")
    hashes = {d["config_sha256"] for d in docs}
    if len(hashes) != 1:
        raise ConfigError("ehss study merge: the folders hold different studies", path="shards")
    n = {(d.get("shard") or [1, 1])[1] for d in docs}
    ks = sorted((d.get("shard") or [1, 1])[0] for d in docs)
    if len(n) != 1 or ks != list(range(1, next(iter(n)) + 1)):
        raise ConfigError(f"ehss study merge: need shards 1..N of one study exactly once, got "
                          f"{ks} of {sorted(n)}", path="shards")
    for s in shards:
        if (Path(s) / JOURNAL).exists() or not (Path(s) / RESULTS).is_file():
            raise ConfigError(f"ehss study merge: {s} is not finished (run it with --resume)",
                              path="shards")
    spec = StudySpec.from_dict(docs[0]["spec"])
    df = pd.concat([_read_table(Path(s) / RESULTS).to_pandas() for s in shards],
                   ignore_index=True).sort_values("run", kind="stable").reset_index(drop=True)
    if not np.array_equal(df["run"].to_numpy(), np.arange(spec.draws() * len(spec.labels))):
        raise EhssError("ehss study merge: the shards' rows do not make the whole study once")
    folder = Path(out)
    run = open_output(folder, command=command, config=spec.to_dict(), overwrite=overwrite)
    journal = _Journal(run, folder)
    write_json_atomic(folder / STUDY_FILE, {**docs[0], "shard": None})
    journal.set_files([STUDY_FILE])
    _write_parquet_atomic(folder / RESULTS, pa.Table.from_pandas(df, preserve_index=False))
    journal.set_files([RESULTS])
    written = _after(spec, folder, signals=signals, report=report, say=lambda m: None)
    journal.set_files(written)
    run.commit()
    return folder
