"""The on-disk store of a batch (:func:`ehss.simulation.batch.simulate_batch` with ``out``):
the chunk files, the manifest that lists them, resuming a batch from them, and the loaders that
read a batch back (:func:`load_batch`, :func:`load_metrics`) and tabulate it.

On-disk layout under ``out``
----------------------------
``manifest.json``
    What the batch holds: ``kind`` ('results' or 'metrics'), the number of scenarios, the chunk
    files, the window, the ehss version.
``metrics-00000.parquet`` ... (``metrics_only=True``)
    One row per scenario, the columns of :data:`METRIC_COLUMNS`, in scenario order.
``results-00000.npz`` ... (``metrics_only=False``)
    ``rows`` (all logged rows of the chunk, kernel log layout, float64), ``offsets``
    (row offsets per scenario), ``index`` (scenario numbers) and ``meta`` (a JSON list of each
    result's config, seed, version, status, message and stats). Read back with
    :func:`load_batch` (a lazy sequence of Results); every round trip is exact.

Tables as pandas DataFrames (``pip install ehss[frames]``; pandas is imported only by these):
``simulate_batch(..., metrics_only=True, as_frame=True)`` and ``load_metrics(path,
as_frame=True)`` give the metrics table as a frame (:func:`metrics_frame`), one row per
scenario; :func:`results_frame` (``BatchResults.to_pandas()`` for a streamed batch) gives one
row per Result: name, seed, version, status, message, samples, first and last time, stats.
Each frame is indexed by the scenario number (``index``) and carries its columns' units in
``df.attrs['units']``. The signals of a run are ``results[k].to_pandas()``; all of them in one
long frame: ``pandas.concat({k: r.to_pandas() for k, r in enumerate(results)},
names=['index'])``. The default return types stay plain dicts and lists.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import warnings
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ehss._version import __version__
from ehss.core import layout as L
from ehss.errors import ConfigError, EhssError, IntegrityError, ParameterError
from ehss.metrics import METRIC_UNITS
from ehss.outputs import atomic_file, sha256_file, write_json_atomic
from ehss.simulation.result import Result
from ehss.simulation.scenario import Scenario
from ehss.simulation.simulator import log_to_signals

__all__ = [
    "BatchIncompleteWarning",
    "BatchResults",
    "COMPUTED_METRICS",
    "INT_COLUMNS",
    "METRIC_COLUMNS",
    "chunk_file_entry",
    "concat_tables",
    "load_batch",
    "load_metrics",
    "metrics_frame",
    "metrics_table",
    "read_metrics_chunk",
    "results_frame",
    "resumable_chunks",
    "scenarios_digest",
    "write_manifest",
    "write_metrics_chunk",
    "write_results_chunk",
]

COMPUTED_METRICS = (
    "pe", "rmse", "r2", "nse", "rsr", "rsr_hydrology", "mean", "median", "skewness",
    "kurtosis", "cv", "ci_low", "ci_high", "kb_violations", "kb_violation_episodes",
    "kb_violation_time", "kb_first_violation", "n", "t_start", "t_end",
)
#: Columns of the metrics table of ``simulate_batch(..., metrics_only=True)``: the scenario's
#: number, name and seed, why the run ended, the kernel's counters over *every* integration
#: step (``steps``, ``max_abs_z1`` [m], ``kb_violation_steps``, ``kb_first_violation_step_time``
#: [s], NaN if none) and the keys of :func:`ehss.compute_metrics` on the logged samples (NaN,
#: or -1 for the counts, where fewer than 3 samples are left to score: a run that stopped early,
#: a very short run or a window that selects too little).
METRIC_COLUMNS: tuple[str, ...] = (
    "index", "name", "seed", "status", "steps", "max_abs_z1", "kb_violation_steps",
    "kb_first_violation_step_time", *COMPUTED_METRICS,
)
INT_COLUMNS = frozenset({"index", "seed", "steps", "kb_violation_steps", "kb_violations",
                          "kb_violation_episodes", "n"})
_STR_COLUMNS = frozenset({"name", "status"})
#: Units of the metrics table's columns ('-' for counts and ratios, '' for labels).
_METRIC_COLUMN_UNITS: dict[str, str] = {
    "index": "", "name": "", "seed": "", "status": "", "steps": "-", "max_abs_z1": "m",
    "kb_violation_steps": "-", "kb_first_violation_step_time": "s", **METRIC_UNITS,
}



def write_manifest(outdir: Path, *, kind: str, n: int, complete: bool, digest: str,
                   bounds: Sequence[tuple[int, int]], files: list[dict],
                   window: tuple[float, float] | None) -> None:
    """``manifest.json`` of the batch in ``outdir`` (rewritten atomically after every chunk):
    its kind, size, scenarios' digest, chunking, the chunk files written so far and whether
    it finished."""
    write_json_atomic(outdir / "manifest.json", {
        "format": "ehss-batch", "format_version": 2, "version": __version__,
        "kind": kind, "n": n, "complete": complete,
        "scenarios_sha256": digest, "chunks": [[a, b] for a, b in bounds],
        "files": files, "window": list(window) if window is not None else None,
    })


# ----------------------------------------------------------------------------- chunk files
def metrics_table(rows: list[dict]) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    for col in METRIC_COLUMNS:
        vals = [r[col] for r in rows]
        if col in _STR_COLUMNS:
            out[col] = np.array(vals, dtype=str) if vals else np.zeros(0, dtype=str)
        elif col in INT_COLUMNS:
            out[col] = np.array(vals, dtype=np.int64)
        else:
            out[col] = np.array(vals, dtype=np.float64)
    return out


def concat_tables(tables: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    if not tables:
        return metrics_table([])
    return {c: np.concatenate([t[c] for t in tables]) for c in METRIC_COLUMNS}


def write_metrics_chunk(path: Path, table: dict[str, np.ndarray]) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    with atomic_file(path) as tmp:
        pq.write_table(pa.table({c: table[c] for c in METRIC_COLUMNS}), str(tmp),
                       write_page_checksum=True)


def read_metrics_chunk(path: Path) -> dict[str, np.ndarray]:
    import pyarrow.parquet as pq

    t = pq.read_table(str(path))
    out = {}
    for c in METRIC_COLUMNS:
        a = t.column(c).to_numpy(zero_copy_only=False)
        out[c] = a.astype(str) if c in _STR_COLUMNS else np.asarray(a)
    return out


def write_results_chunk(path: Path, first: int, logs: list[np.ndarray],
                        results: list[Result]) -> None:
    """One chunk file: the kernel log rows of each result, their offsets and the metadata."""
    offsets = np.zeros(len(logs) + 1, dtype=np.int64)
    offsets[1:] = np.cumsum([lg.shape[0] for lg in logs])
    meta = [
        {"config": r.config, "seed": r.seed, "version": r.version, "status": r.status,
         "message": r.message, "stats": r.stats}
        for r in results
    ]
    rows = np.concatenate(logs) if logs else np.zeros((0, L.NL))
    with atomic_file(path) as tmp, open(tmp, "wb") as fh:  # numpy must not append '.npz'
        np.savez(
            fh, rows=rows, offsets=offsets,
            index=np.arange(first, first + len(results), dtype=np.int64),
            meta=np.array(json.dumps(meta, allow_nan=True)),
        )


def chunk_file_entry(path: Path) -> dict:
    return {"name": path.name, "bytes": path.stat().st_size, "sha256": sha256_file(path)}


def scenarios_digest(items: list[Scenario]) -> str:
    """What a resumed batch must match: every scenario's configuration, in order."""
    h = hashlib.sha256()
    for sc in items:
        h.update(json.dumps(sc.to_dict(), sort_keys=True, default=str).encode())
        h.update(b"\n")
    return h.hexdigest()


def resumable_chunks(outdir: Path, kind: str, n: int, win, digest: str):
    """The chunking and the whole chunk files of the batch in ``outdir`` that a resume keeps;
    refuses a batch of other scenarios, kind or window. Chunk files after the first one that
    is missing or changed, and temporary files, are removed."""
    m = _manifest(outdir)
    mine = {"kind": kind, "n": n, "scenarios_sha256": digest,
            "window": list(win) if win is not None else None}
    for key, want in mine.items():
        if m.get(key) != want:
            what = "scenarios" if key in ("n", "scenarios_sha256") else key
            raise ParameterError(
                f"{str(outdir)!r} holds a batch of other {what}; resume continues only the same "
                "batch (same scenarios, metrics_only and window)", field="out",
                value=str(outdir),
            )
    kept = []
    for entry in _entries(outdir, m):
        p = outdir / entry["name"]
        if not (p.is_file() and p.stat().st_size == entry["bytes"]
                and sha256_file(p) == entry["sha256"]):
            break
        kept.append(entry)
    names = {e["name"] for e in kept}
    for p in outdir.iterdir():
        if p.is_file() and p.name not in names and (
                re.fullmatch(r"(metrics|results)-\d{5}\.(parquet|npz)", p.name)
                or re.fullmatch(r"\..+\.tmp", p.name)):
            p.unlink()
    return [tuple(x) for x in m["chunks"]], kept



# ----------------------------------------------------------------------------- reading back
def _manifest(path: Path) -> dict:
    f = path / "manifest.json"
    if not f.is_file():
        raise EhssError(f"{str(path)!r} is not an ehss batch directory (no manifest.json)")
    try:
        m = json.loads(f.read_text())
    except ValueError as exc:
        raise EhssError(f"{str(f)!r} is not valid JSON: {exc}") from exc
    if not isinstance(m, dict) or m.get("format") != "ehss-batch":
        raise EhssError(f"{str(f)!r} is not an ehss batch manifest")
    _check_manifest(f, m)
    return m


def _check_manifest(f: Path, m: dict) -> None:
    """The manifest's counts agree with each other: ``n`` scenarios in contiguous chunks
    ``[0, a), [a, b), ... [., n)``, no more chunk files than chunks, a known kind; else an
    IntegrityError (an edited or damaged manifest, which a loader must not trust)."""
    def bad(why: str):
        raise IntegrityError(f"{str(f)!r}: damaged batch manifest: {why}; it no longer "
                             "describes the files beside it (rerun the batch)", path=str(f))

    n, chunks, files = m.get("n"), m.get("chunks"), m.get("files", [])
    if m.get("kind") not in ("results", "metrics"):
        bad(f"kind {m.get('kind')!r} is neither 'results' nor 'metrics'")
    if isinstance(n, bool) or not isinstance(n, int) or n < 0:
        bad(f"n = {n!r} is not a number of scenarios")
    if not isinstance(chunks, list) or not isinstance(files, list):
        bad("chunks or files is not a list")
    edge = 0
    for c in chunks:
        if (not isinstance(c, list) or len(c) != 2 or c[0] != edge
                or any(isinstance(v, bool) or not isinstance(v, int) for v in c) or c[1] <= c[0]):
            bad(f"chunk {c!r} does not follow [{edge}, ...)")
        edge = c[1]
    if edge != n:
        bad(f"n = {n} but its chunks cover {edge} scenarios")
    if len(files) > len(chunks):
        bad(f"{len(files)} chunk files for {len(chunks)} chunks")
    if not isinstance(m.get("complete", True), bool):
        bad(f"complete = {m.get('complete')!r}")


def _entries(path: Path, m: dict) -> list[dict]:
    """The manifest's chunk files, in order, each a plain file name inside ``path`` (format 1
    listed bare names; format 2 adds each file's size and SHA-256)."""
    out = []
    for e in m.get("files", []):
        entry = {"name": e} if isinstance(e, str) else dict(e)
        name = entry.get("name")
        if not isinstance(name, str) or Path(name).name != name or name in ("", ".", ".."):
            raise EhssError(f"{str(path)!r}: its manifest lists {name!r}, which is not a file "
                            "in the batch folder")
        out.append(entry)
    return out


def _check_entry(path: Path, entry: dict) -> Path:
    """The chunk file of ``entry``, refused when missing or not what the manifest recorded."""
    p = path / entry["name"]
    if not p.is_file():
        raise IntegrityError(f"{str(path)!r}: chunk file {entry['name']} is missing",
                             path=str(p))
    if p.resolve().parent != path.resolve():  # a link out of the folder
        raise EhssError(f"{str(path)!r}: chunk file {entry['name']} links outside the batch "
                        "folder")
    if "sha256" in entry and (p.stat().st_size != entry["bytes"]
                              or sha256_file(p) != entry["sha256"]):
        raise IntegrityError(f"{str(path)!r}: chunk file {entry['name']} changed since the "
                             "batch wrote it (size or SHA-256 differ from the manifest)",
                             path=str(p))
    return p


def _complete(path: Path, m: dict, entries: list[dict]) -> tuple[bool, int]:
    """Whether the batch finished, and how many scenarios its finished chunks hold (a warning
    says so when it did not finish)."""
    bounds = [tuple(x) for x in m["chunks"]]
    done = bounds[len(entries) - 1][1] if entries else 0
    complete = bool(m.get("complete", True)) and len(entries) == len(bounds)
    if not complete:
        warnings.warn(
            f"{str(path)!r} holds an incomplete batch: {done} of {m['n']} scenarios "
            f"({len(entries)} of {len(bounds)} chunks) finished; simulate_batch(..., "
            "resume=True) continues it", BatchIncompleteWarning, stacklevel=3,
        )
    return complete, done


class BatchIncompleteWarning(UserWarning):
    """A batch folder was read that its run did not finish (killed or interrupted)."""


class BatchResults(Sequence):
    """The Results of a batch streamed to ``path``, loaded from their chunk file on access.

    ``len(b)``, ``b[k]`` (a :class:`Result`), iteration and slicing work like a list; the
    chunk last read stays cached, so iterating reads every file once. Each chunk file is
    checked against the size and SHA-256 the manifest records when it is read. A batch that
    did not finish (a kill) holds the scenarios of its finished chunks, ``0 .. len(b) - 1``;
    then ``b.complete`` is False, ``b.planned`` is the number of scenarios it was to run, and
    opening it warns (:class:`BatchIncompleteWarning`).
    """

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        m = _manifest(self.path)
        if m["kind"] != "results":
            raise EhssError(
                f"{str(self.path)!r} holds a metrics table, not results; use load_metrics()"
            )
        self._entries = _entries(self.path, m)
        self.planned = int(m["n"])
        self.complete, self._n = _complete(self.path, m, self._entries)
        self._bounds = [tuple(x) for x in m["chunks"]][: len(self._entries)]
        self._cached: tuple[int, Any] | None = None

    def __len__(self) -> int:
        return self._n

    def _chunk(self, c: int):
        if self._cached is None or self._cached[0] != c:
            f = _check_entry(self.path, self._entries[c])
            try:
                with np.load(f, allow_pickle=False) as z:
                    data = (z["rows"], z["offsets"], json.loads(str(z["meta"][()])))
            except Exception as exc:  # zipfile, numpy, JSON: a damaged file, one error
                raise IntegrityError(f"{str(f)!r}: damaged chunk file ({type(exc).__name__}: "
                                     f"{exc})", path=str(f)) from None
            a, b = self._bounds[c]
            rows, offsets, meta = data
            if (offsets.ndim != 1 or offsets.shape[0] != b - a + 1 or len(meta) != b - a
                    or offsets[0] != 0 or offsets[-1] != rows.shape[0]
                    or np.any(np.diff(offsets) < 0)):
                raise IntegrityError(f"{str(f)!r}: holds {len(meta)} results where the "
                                     f"manifest's chunk [{a}, {b}) has {b - a}", path=str(f))
            self._cached = (c, data)
        return self._cached[1]

    def __getitem__(self, k):
        if isinstance(k, slice):
            return [self[i] for i in range(*k.indices(self._n))]
        if isinstance(k, bool) or not isinstance(k, int | np.integer):
            raise TypeError(f"batch indices must be integers or slices, not {type(k).__name__}")
        if k < 0:
            k += self._n
        if not 0 <= k < self._n:
            raise IndexError(f"batch index {k} out of range (the batch holds {self._n} results)")
        c = next(i for i, (a, b) in enumerate(self._bounds) if a <= k < b)
        rows, offsets, meta = self._chunk(c)
        j = k - self._bounds[c][0]
        log = rows[offsets[j] : offsets[j + 1]]
        m = meta[j]
        signals, units = log_to_signals(log, Scenario.from_dict(m["config"]))
        return Result.from_signals(
            signals, config=m["config"], seed=m["seed"], version=m["version"], units=units,
            status=m["status"], message=m["message"], stats=m["stats"],
        )

    def __repr__(self) -> str:
        more = "" if self.complete else f" of {self.planned}, incomplete"
        return f"BatchResults({str(self.path)!r}, {self._n} results{more})"

    def to_pandas(self):
        """One row per Result, as :func:`results_frame` gives it, read from the chunk files'
        metadata and time column (the signals are not rebuilt). Needs pandas."""
        rows = []
        for c, (a, _b) in enumerate(self._bounds):
            log, offsets, meta = self._chunk(c)
            for j, m in enumerate(meta):
                t = log[offsets[j] : offsets[j + 1], L.L_T]
                rows.append(_summary_row(a + j, m["config"], m["seed"], m["version"],
                                         m["status"], m["message"], m["stats"], t))
        return _summary_frame(rows)


def load_batch(path: str | os.PathLike) -> BatchResults:
    """Reopen the Results a batch streamed to ``path`` (``simulate_batch(..., out=path)``)."""
    return BatchResults(path)


def load_metrics(path: str | os.PathLike, *, as_frame: bool = False):
    """Read the metrics table a batch streamed to ``path``
    (``simulate_batch(..., metrics_only=True, out=path)``): a dict of arrays, one per column
    of :data:`METRIC_COLUMNS`, or with ``as_frame=True`` a pandas DataFrame
    (:func:`metrics_frame`). Every chunk file is checked against its size and SHA-256; an
    incomplete batch gives the rows of its finished chunks, with a
    :class:`BatchIncompleteWarning`."""
    path = Path(path)
    m = _manifest(path)
    if m["kind"] != "metrics":
        raise ConfigError(
            f"{str(path)!r} holds results, not a metrics table; use load_batch()", path="out"
        )
    entries = _entries(path, m)
    _complete(path, m, entries)
    bounds = [tuple(x) for x in m["chunks"]]
    parts = []
    for (a, b), e in zip(bounds, entries, strict=False):
        f = _check_entry(path, e)
        try:
            part = read_metrics_chunk(f)
        except Exception as exc:  # pyarrow: a damaged file, one error
            raise IntegrityError(f"{str(f)!r}: damaged chunk file ({type(exc).__name__}: "
                                 f"{exc})", path=str(f)) from None
        rows = len(next(iter(part.values()))) if part else 0
        if rows != b - a:
            raise IntegrityError(f"{str(f)!r}: holds {rows} rows where the manifest's chunk "
                                 f"[{a}, {b}) has {b - a}", path=str(f))
        parts.append(part)
    table = concat_tables(parts)
    return metrics_frame(table) if as_frame else table


def metrics_frame(table: dict[str, np.ndarray]):
    """The metrics table of a batch (``simulate_batch(..., metrics_only=True)``, or
    :func:`load_metrics`) as a pandas DataFrame: one row per scenario, indexed by the
    scenario number ``index``, the other columns of :data:`METRIC_COLUMNS` in order with the
    table's dtypes (int64, float64, str), their units in ``df.attrs['units']``
    (:data:`ehss.metrics.METRIC_UNITS` and the kernel counters'). ``df.reset_index()`` has
    exactly the table's columns and values."""
    import pandas as pd

    missing = [c for c in METRIC_COLUMNS if c not in table]
    if missing:
        raise ConfigError(
            f"not a batch metrics table: it lacks column(s) {', '.join(missing)}", path="table"
        )
    df = pd.DataFrame({c: table[c] for c in METRIC_COLUMNS if c != "index"},
                      index=pd.Index(np.asarray(table["index"], dtype=np.int64), name="index"))
    df.attrs = {"units": dict(_METRIC_COLUMN_UNITS)}
    return df


def _summary_row(k, config, seed, version, status, message, stats, t) -> dict[str, Any]:
    row: dict[str, Any] = {
        "index": int(k), "name": config.get("name"), "seed": seed, "version": version,
        "status": status, "message": message, "samples": int(t.shape[0]),
        "t_start": float(t[0]) if t.size else math.nan,
        "t_end": float(t[-1]) if t.size else math.nan,
    }
    for key, v in stats.items():  # the run's counters, one column each
        row[f"stats_{key}" if key in row else key] = v
    return row


def _summary_frame(rows: list[dict[str, Any]]):
    import pandas as pd

    df = pd.DataFrame(rows)
    if "index" in df.columns:
        df = df.set_index("index")
    else:  # no rows
        df.index.name = "index"
    units = {"samples": "-", "t_start": "s", "t_end": "s", "steps": "-",
             "kb_violation_steps": "-", "kb_first_violation": "s", "kb_violation_time": "s",
             "max_abs_z1": "m", "wall_time_s": "s", "ns_per_step": "ns"}
    df.attrs = {"units": {c: units[c] for c in df.columns if c in units}}
    return df


def results_frame(results: Iterable[Result]):
    """A pandas DataFrame of Results (a batch's, or any), one row per Result: its ``name``
    (``config['name']``), ``seed``, ``version``, ``status``, ``message``, ``samples``, first
    and last time ``t_start``/``t_end`` [s], and one column per ``stats`` counter (``steps``,
    ``max_abs_z1`` [m], ...; a counter named like another column gets a ``stats_`` prefix),
    indexed by position ``index``; units in ``df.attrs['units']``. The signals stay in the
    Results (``results[k].to_pandas()``)."""
    rows = [
        _summary_row(k, r.config, r.seed, r.version, r.status, r.message, r.stats, r.t)
        for k, r in enumerate(results)
    ]
    return _summary_frame(rows)

