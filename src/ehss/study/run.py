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

import contextlib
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
from ehss.core.notice import display
from ehss.errors import ConfigError, EhssError, IncompleteWarning, IntegrityError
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
    """SIGINT/SIGTERM: stop at once; the chunk in flight is dropped (a chunk is recorded only
    whole, so the folder keeps the finished chunks and ``--resume`` runs the rest)."""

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
        self.say("stopping: the chunk in flight is dropped (its runs are not recorded); "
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
        No progress bar. On a cold cache the loops the study compiles are announced either
        way, once, after the spec is validated and before they compile, through
        :mod:`logging` (logger ``'ehss'``, INFO; :mod:`ehss.core.notice`), and shown in the
        bar while they compile.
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
        chunks = len(chunk_bounds(spec))
        if k > chunks:  # it would run nothing, and its folder could hold no table
            raise ConfigError(f"--shard {k}/{n}: the study has {chunks} chunk(s) of "
                              f"{spec.chunk_draws} draws, so shard {k} would have none: use "
                              f"at most {chunks} shards (or a smaller study.chunk_draws)",
                              path="shard")
    spec.check_size(threads=threads, shard=shard)
    from ehss.simulation.scenario import Scenario
    from ehss.simulation.simulator import check_compiles

    for base in spec.scenarios.values():  # a plug-in law compiles before anything is written
        check_compiles(Scenario.from_dict(base, path="scenario"))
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
    design = _DesignStream(spec)
    nl = len(spec.labels)
    total = sum((bounds[c][1] - bounds[c][0]) * nl for c in mine)
    (folder / CHUNKS).mkdir(exist_ok=True)
    bar = _bar(total, total - sum((bounds[c][1] - bounds[c][0]) * nl for c in todo), quiet)

    def args_of(c):
        a, cols, seeds = design.chunk(c)
        return a, cols, [int(s) for s in seeds]

    def finish(c, table):
        name = f"{CHUNKS}/chunk-{c:05d}.parquet"
        sha = _write_parquet_atomic(folder / name, table)
        journal.add(c, name, table.num_rows, sha)
        bar.update(table.num_rows)

    ran = 0
    _unless_stopped.abandoned = False
    # a loop the first chunk compiles is announced through logging (logger 'ehss') by
    # simulate_batch, once, and shown in the study's bar rather than on a line of its own
    show = contextlib.nullcontext() if quiet else display(
        lambda text: bar.set_postfix_str(text or "", refresh=True))
    with _StopFlag(say) as stop, show:
        try:
            if dask is None:
                for c in todo:
                    if stop.signal or (max_chunks is not None and ran >= max_chunks):
                        break
                    table = _unless_stopped(
                        lambda c=c: run_chunk(spec, *args_of(c), threads=threads), stop)
                    if table is None:  # interrupted: the chunk in flight is dropped
                        break
                    finish(c, table)
                    ran += 1
            else:
                ran = _run_dask(spec, dask, todo, args_of, finish, stop, max_chunks)
        finally:
            bar.close()
    left = [c for c in mine if str(c) not in journal.chunks]
    if left:
        dropped = " (the chunk in flight was dropped)" if _unless_stopped.abandoned else ""
        raise StudyInterrupted(
            f"stopped with {len(mine) - len(left)} of {len(mine)} chunks done{dropped}; "
            "continue with --resume", stop.signal or 2)
    _finalise(spec, folder, journal, mine, signals=signals, report=report and shard is None,
              worst=shard is None, say=say)
    return folder


def _unless_stopped(fn, stop):
    """``fn()``, run in a worker thread while the main thread watches ``stop`` (a signal
    handler sets it), so a Ctrl-C is answered within 50 ms instead of after the chunk; returns
    None when stopped first (the worker is left to finish in the background, its table
    unused: ``ehss study`` then exits without waiting for it). Off the main thread (no
    signals there) ``fn`` runs directly."""
    if threading.current_thread() is not threading.main_thread():
        return fn()
    box: list = []
    done = threading.Event()

    def work():
        try:
            box.append((True, fn()))
        except BaseException as exc:  # handed to the caller's thread
            box.append((False, exc))
        finally:
            done.set()

    threading.Thread(target=work, name="ehss-study-chunk", daemon=True).start()
    while not done.wait(0.05):
        if stop.signal:
            _unless_stopped.abandoned = True
            return None
    ok, value = box[0]
    if not ok:
        raise value
    return value


_unless_stopped.abandoned = False


class _DesignStream:
    """The design of ``spec`` chunk by chunk (:meth:`StudySpec.design_chunks`), asked for in
    increasing chunk order (the chunks a run still has to do): memory holds one chunk,
    whatever ``n``."""

    def __init__(self, spec: StudySpec):
        self._it = enumerate(spec.design_chunks())
        self._last = -1

    def chunk(self, c: int):
        if c <= self._last:
            raise EhssError(f"internal: design chunk {c} asked for after {self._last}")
        for i, item in self._it:
            self._last = i
            if i == c:
                return item
        raise EhssError(f"internal: the design has no chunk {c}")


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
    try:
        doc = json.loads(sf.read_text(encoding="utf-8"))
        StudySpec.from_dict(doc["spec"])
    except (ValueError, KeyError, TypeError, UnicodeDecodeError) as exc:
        raise IntegrityError(f"{sf}: damaged: not the study file ehss wrote ({type(exc).__name__}"
                             f": {exc}); rerun the study into a new folder", path=str(sf)) from None
    if not isinstance(doc, dict):
        raise IntegrityError(f"{sf}: damaged: not the study file ehss wrote", path=str(sf))
    return doc


def _read_checked(path: Path, entry: dict | None, what: str):
    """The Parquet table at ``path``, checked against ``entry`` (its size and SHA-256 as the
    manifest or journal recorded them); any mismatch or unreadable file is an
    :class:`~ehss.errors.IntegrityError` (never a raw pyarrow exception)."""
    if not path.is_file():
        raise IntegrityError(f"{path}: missing ({what} lists it)", path=str(path))
    if entry is None:
        raise IntegrityError(f"{path}: not listed by {what}: it was not written whole",
                             path=str(path))
    size = entry.get("bytes")
    if (size is not None and path.stat().st_size != size) or \
            sha256_file(path) != entry.get("sha256"):
        raise IntegrityError(f"{path}: changed since the study wrote it (size or SHA-256 "
                             f"differ from {what}): it was edited, cut or damaged",
                             path=str(path))
    try:
        return _read_table(path)
    except Exception as exc:  # pyarrow's ArrowInvalid, OSError, ...
        raise IntegrityError(f"{path}: cannot be read as Parquet ({type(exc).__name__}: "
                             f"{exc})", path=str(path)) from None


def _read_json(path: Path) -> dict | None:
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None
    except (ValueError, UnicodeDecodeError) as exc:
        raise IntegrityError(f"{path}: damaged: not valid JSON ({exc})", path=str(path)) from None
    if not isinstance(doc, dict):
        raise IntegrityError(f"{path}: damaged: not what ehss writes", path=str(path))
    return doc


def load_study(path: str | os.PathLike, *, partial: bool = False):
    """The table of the study in folder ``path`` as a pandas DataFrame (a row per run, the
    columns of the module docstring; ``df.attrs`` names the study, its kind, controllers and
    parameters, and says whether the table is ``complete``; the whole study is in
    ``study.json``).

    Every file read is checked first: a finished study's ``study.json`` and
    ``results.parquet`` against the sizes and SHA-256 of ``manifest.json``, an unfinished
    one's chunk files against its journal, and the table's rows against the design (every run
    once, in order). A study still running or interrupted, or whose files do not match, is
    refused with an :class:`~ehss.errors.IntegrityError` (EhssError) unless
    ``partial=True``: then what verifies is returned (the finished chunks that match; a
    changed table is read as it is, if it can be), with an
    :class:`~ehss.errors.IncompleteWarning` and ``df.attrs['complete'] = False``,
    ``df.attrs['problems']`` saying what did not match. A file that cannot be read at all is
    refused even then. Reading while the study finishes (the chunks merged into the table and
    removed) reads the finished table."""
    folder = Path(path)
    for _attempt in range(5):
        try:
            return _load_study_once(folder, partial)
        except _Moved:  # the final merge ran meanwhile: read again
            continue
    raise IntegrityError(f"{folder}: the study's files kept changing while they were read; "
                         "read it again when it has finished", path=str(folder))


class _Moved(Exception):
    """The folder changed while it was read (the study's final merge)."""


def _load_study_once(folder: Path, partial: bool):
    import warnings

    import pandas as pd

    doc = _study_doc(folder)
    spec = StudySpec.from_dict(doc["spec"])
    problems: list[str] = []
    journal = _read_json(folder / JOURNAL)
    manifest = _read_json(folder / MANIFEST) if journal is None else None
    if journal is None and manifest is not None:
        files = manifest.get("files", {})
        try:
            _check_study_file(folder, files.get(STUDY_FILE))
        except IntegrityError as exc:
            if not partial:
                raise
            problems.append(str(exc))
        try:
            table = _read_checked(folder / RESULTS, files.get(RESULTS), MANIFEST)
        except IntegrityError as exc:
            if not partial or not (folder / RESULTS).is_file():
                raise
            problems.append(str(exc))
            try:
                table = _read_table(folder / RESULTS)
            except Exception as exc2:
                raise IntegrityError(f"{folder / RESULTS}: cannot be read as Parquet "
                                     f"({type(exc2).__name__}: {exc2})",
                                     path=str(folder / RESULTS)) from None
        df = table.to_pandas()
        want = spec.draws() * len(spec.labels)
        shard = doc.get("shard")
        if shard is None and (len(df) != want or "run" not in df
                              or not np.array_equal(df["run"].to_numpy(), np.arange(want))):
            msg = (f"{folder / RESULTS}: holds {len(df)} rows where the study has {want} runs "
                   "(each once, in order)")
            if not partial:
                raise IntegrityError(msg, path=str(folder / RESULTS))
            problems.append(msg)
    else:
        if journal is None:
            raise EhssError(f"{folder}: neither a manifest nor a journal: not a folder ehss "
                            "finished or is writing")
        if not partial:
            raise EhssError(f"{folder}: the study is not finished (continue it with --resume, "
                            "or load_study(..., partial=True) for its finished chunks)")
        problems.append("the study is not finished")
        chunks = journal.get("study", {}).get("chunks", {})
        parts = []
        for c in sorted(chunks, key=int):
            entry = chunks[c]
            p = folder / str(entry.get("file", ""))
            try:
                parts.append(_read_checked(p, entry, JOURNAL).to_pandas())
            except IntegrityError as exc:
                if not p.exists() and (folder / MANIFEST).exists():
                    raise _Moved() from None  # merged into results.parquet meanwhile
                problems.append(str(exc))
        df = (pd.concat(parts, ignore_index=True) if parts
              else pd.DataFrame(columns=study_columns(spec)))
    if problems:
        warnings.warn(f"{folder}: partial study: " + "; ".join(problems), IncompleteWarning,
                      stacklevel=3)
    sd = doc["spec"]  # small labels only: pandas copies attrs on every operation
    df.attrs = {"study": sd.get("name"), "kind": sd.get("kind"),
                "controllers": list(sd.get("scenarios", {})),
                "parameters": [p.get("name") or p["path"] for p in sd.get("parameters", [])],
                "shard": doc.get("shard"), "complete": not problems, "problems": problems}
    return df


def _check_study_file(folder: Path, entry: dict | None) -> None:
    p = folder / STUDY_FILE
    if entry is None or p.stat().st_size != entry.get("bytes") or \
            sha256_file(p) != entry.get("sha256"):
        raise IntegrityError(f"{p}: changed since the study wrote it (size or SHA-256 differ "
                             f"from {MANIFEST})", path=str(p))


def merge_studies(shards: Sequence[str | os.PathLike], out: str | os.PathLike, *,
                  overwrite: bool = False, signals: bool = False, report: bool = True,
                  command: str = "ehss study merge", progress=None) -> Path:
    """Join the folders of the shards of one study (``--shard K/N``, each complete) into
    folder ``out``, as if the study had run in one piece: its table (identical, row for
    row), worst cases and report. ``progress`` (a callable taking one line, e.g. ``print``)
    is told each step once the shards are checked (``ehss study merge`` shows them)."""
    say = progress if progress is not None else (lambda message: None)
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
    df = pd.concat([load_study(s) for s in shards],  # each shard's files verified
                   ignore_index=True).sort_values("run", kind="stable").reset_index(drop=True)
    df.attrs = {}
    if not np.array_equal(df["run"].to_numpy(), np.arange(spec.draws() * len(spec.labels))):
        raise EhssError("ehss study merge: the shards' rows do not make the whole study once")
    folder = Path(out)
    run = open_output(folder, command=command, config=spec.to_dict(), overwrite=overwrite)
    say(f"merging {len(shards)} shards ({len(df)} runs) into {folder}: the table ...")
    journal = _Journal(run, folder)
    write_json_atomic(folder / STUDY_FILE, {**docs[0], "shard": None})
    journal.set_files([STUDY_FILE])
    _write_parquet_atomic(folder / RESULTS, pa.Table.from_pandas(df, preserve_index=False))
    journal.set_files([RESULTS])
    say("worst cases" + (" and the report ..." if report else " ..."))
    written = _after(spec, folder, signals=signals, report=report, say=say)
    journal.set_files(written)
    run.commit()
    return folder
