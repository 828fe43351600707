"""The file formats and data frames of a :class:`~ehss.simulation.result.Result`, one entry
each in a registry (:func:`register`, :func:`get`): a name, the suffix of a file format (none
for a frame), a writer and a reader. :meth:`Result.save` / :meth:`Result.load` pick the file
format by ``format=`` or by suffix (:func:`file_format`); :meth:`Result.to_pandas`,
:meth:`Result.to_xarray` and their inverses use the frame entries.

A Result saves to and loads from four file formats, chosen by suffix or by ``format=``; every
round-trip is exact (bit for bit for the signals):

============ =================================================================================
suffix       layout
============ =================================================================================
``.npz``     ``numpy.savez_compressed``: one array per signal, metadata as one JSON string
             under the key ``ehss_meta``
``.csv``     two files. ``run.csv`` is a plain table: one header row of the signal names
             (``t,y_d,dy_d,...``, ``t`` where the Result has it, first for every simulator
             run), then one row per sample, each value the shortest decimal that reads back
             to the same float64 (Python's ``repr``: ``0.001``, ``-0.0``, ``nan``, ``inf``).
             ``run.csv.json`` (the *sidecar*, the data file's name plus ``.json``) holds the
             metadata: units, config, seed, version, status, message, stats, sample count and
             digest. A plain ``pandas.read_csv('run.csv')`` gives the right columns and, with
             pandas >= 3, the exact values (pandas 2's default parser can be 1 ulp off: pass
             ``float_precision='round_trip'``); ``json.load`` of the sidecar gives the units
``.parquet`` one float64 column per signal, each column's unit in its field metadata
             (``{b'unit': b'm'}``), the JSON metadata in the schema metadata ``ehss``, page
             checksums on
``.mat``     ``scipy.io.savemat`` (MAT v5, compressed): one column vector per signal,
             ``ehss_meta`` (JSON string) and a ``units`` struct (see *MATLAB and Octave*)
============ =================================================================================

Why a sidecar for CSV: any line in the data file that is not the header or a row (a leading
``# ehss-result {json}`` line, or a trailing one) turns a plain ``read_csv`` into a
wrong table or an error, and units in the column names (``t [s]``) make ``df['t']`` fail. So
the data file is what every CSV reader expects, and the metadata lives beside it. The pair is
written atomically file by file: both under temporary names, then the data file renamed into
place first and the sidecar last. The sidecar carries the digest over both, so it is the
record that completes the pair: whoever finds ``run.csv.json`` finds the data it describes in
place; a crash between the two renames leaves a new data file beside the old sidecar (or none),
which :meth:`Result.load` refuses (digest mismatch, or "no sidecar"), never a pair that loads
changed values. Copy or move both files together. CSV files of the one-file layout
(first line ``# ehss-result {json}``, header ``name [unit],...``) load too.

Integrity: the metadata of every file (format 2) holds the number of samples and a SHA-256
over the metadata and every signal's float64 bytes (``samples``, ``sha256``);
:meth:`Result.load` recomputes both and refuses a file whose data or metadata changed (an
edited value, a flipped status, a truncated table, a CSV whose sidecar is missing or belongs to
another run, a Parquet column unit that disagrees with the metadata), whatever the format.
Parquet files also carry page checksums, npz its zip CRCs, the ``.mat`` file zlib's. Files of
format 1 (no digest) still load.

pandas and xarray (``pip install ehss[frames]``; imported only inside the methods, so
``import ehss`` never imports them): :meth:`Result.to_pandas` gives a DataFrame indexed by
``t`` with one float64 column per other signal and the metadata in ``df.attrs`` (``units``, one
per column and ``t``; ``config``, ``seed``, ``version``, ``status``, ``message``, ``stats``);
:meth:`Result.from_pandas` is its exact inverse, and ``Result.from_pandas(df).save(...)``
writes any of the formats. :meth:`Result.to_xarray` gives a Dataset with coordinate ``t``,
each signal a data variable with ``attrs['units']`` and the run metadata in ``ds.attrs``
(``config`` and ``stats`` as JSON strings, since netCDF attributes cannot be nested);
:meth:`Result.from_xarray` is its inverse.

MATLAB and Octave: ``S = load('run.mat')`` gives a struct with one double column vector per
signal, so ``plot(S.t, S.y)`` works as it is; ``S.units.y`` is the unit of ``y`` (``'m'``) and
``jsondecode(S.ehss_meta)`` (MATLAB R2016b+, Octave 7+) the whole metadata: config, seed,
status, stats. The signals are plain vectors rather than a struct of ``timeseries``-style
fields (``S.y.Time``, ``S.y.Data``, ``S.y.Units``): that is what ``load`` users index and plot
directly, it is the layout scipy, Octave and MATLAB all read the same way, and a second copy
would double the file with two truths to keep in step. MATLAB ``timeseries`` objects
themselves cannot be written outside MATLAB; one line makes one from the vectors:
``ts = timeseries(S.y, S.t, 'Name', 'y'); ts.DataInfo.Units = S.units.y;``.
``tests/test_octave.py`` loads a saved file in GNU Octave and checks names, values and units.
"""

from __future__ import annotations

import copy
import hashlib
import io
import itertools
import json
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from ehss.errors import ConfigError, EhssError
from ehss.outputs import atomic_file

__all__ = [
    "FORMATS",
    "FORMAT_TAG",
    "FORMAT_VERSION",
    "RESERVED_NAMES",
    "ResultFormat",
    "csv_sidecar",
    "file_format",
    "from_meta",
    "get",
    "meta_json",
    "register",
]

#: A Result class (:class:`~ehss.simulation.result.Result` or a subclass) a reader builds.
R = TypeVar("R")

FORMAT_TAG = "ehss-result"
FORMAT_VERSION = 2  # 2: the file metadata holds 'samples' and 'sha256'
META_KEY = "ehss_meta"  # npz entry and .mat variable holding the JSON metadata
_PARQUET_META_KEY = b"ehss"
_CSV_PREFIX = "# ehss-result "  # first line of the one-file CSV layout (still read)
_SIDECAR_SUFFIX = ".json"  # run.csv -> run.csv.json
_UNIT_KEY = b"unit"  # Parquet field metadata key of a column's unit
#: Names a signal may not have: the .mat layout's own variables.
RESERVED_NAMES = frozenset({META_KEY, "units"})


# ------------------------------------------------------------------------ the registry
@dataclass(frozen=True)
class ResultFormat:
    """One way to store a Result.

    A file format has a ``suffix`` (``'.npz'``); its ``write(result, path)`` writes the file
    (atomically: a failed write leaves no truncated file and keeps an existing one) and its
    ``read(cls, path)`` returns a ``cls`` (a Result class). A frame (pandas, xarray) has no
    suffix; its ``write(result)`` returns the frame and ``read(cls, frame, **options)`` the
    Result. ``needs`` names the optional package it imports when used.
    """

    name: str
    write: Callable[..., Any]
    read: Callable[..., Any]
    suffix: str | None = None
    needs: str = ""


_REGISTRY: dict[str, ResultFormat] = {}


def register(entry: ResultFormat) -> ResultFormat:
    """Add ``entry`` to the registry under its name (a second entry of a name replaces the
    first); returns it."""
    _REGISTRY[entry.name] = entry
    return entry


def get(name: str) -> ResultFormat:
    """The registered entry ``name`` (``'npz'``, ``'csv'``, ..., ``'pandas'``, ``'xarray'``)."""
    try:
        return _REGISTRY[name]
    except KeyError:
        raise ConfigError(
            f"no result format {name!r}; registered: {', '.join(_REGISTRY)}", path="format"
        ) from None


def _file_formats() -> tuple[str, ...]:
    return tuple(n for n, e in _REGISTRY.items() if e.suffix is not None)


def file_format(fmt: str | None, path: Path) -> ResultFormat:
    """The file format of ``path``: ``fmt`` (a name, with or without a leading dot), else the
    one whose suffix ``path`` has.

    Raises
    ------
    ConfigError
        For a path without a suffix (and no ``fmt``) or a format that is not registered.
    """
    name = _file_format_name(fmt, path)
    return next(e for e in _REGISTRY.values() if e.suffix == "." + name)


# ------------------------------------------------------------------------ helpers
def _file_format_name(fmt: str | None, path: Path) -> str:
    """Resolve the file format from ``fmt`` or the suffix of ``path``."""
    if fmt is None:
        fmt = path.suffix
        if not fmt:
            raise ConfigError(
                f"cannot tell the format of {str(path)!r}: it has no suffix; use one of "
                f"{', '.join('.' + f for f in _file_formats())} or pass format=",
                path="format",
            )
    key = fmt.lower().lstrip(".")
    if key not in _file_formats():
        raise ConfigError(
            f"unsupported result format {fmt!r} (for {str(path)!r}); supported: "
            f"{', '.join('.' + f for f in _file_formats())}",
            path="format",
        )
    return key


def csv_sidecar(path: str | os.PathLike) -> Path:
    """The metadata file that goes with the CSV result ``path``: ``run.csv`` -> ``run.csv.json``
    (see the module docstring)."""
    path = Path(path)
    return path.with_name(path.name + _SIDECAR_SUFFIX)


def _frame_units(units: Any, attrs_units: Any, where: str) -> dict[str, str]:
    """The units a frame gives: ``units`` (an argument) over the frame's own (``attrs_units``);
    :meth:`Result.from_signals` adds those of :data:`~ehss.simulation.result.SIGNAL_UNITS` for
    the rest and leaves out names that have none, so that the Result's validation names them."""
    table: dict[str, str] = {}
    for given in (attrs_units, units):
        if given is None:
            continue
        if not isinstance(given, Mapping):
            raise ConfigError(
                f"{where} units must be a dict of name -> unit string, got "
                f"{type(given).__name__}",
                path="units",
            )
        table.update(given)
    return table


def _json_attr(value: Any, what: str) -> Any:
    """A dataset attribute that holds JSON text (or, if someone set one, the object itself)."""
    if isinstance(value, bytes):
        value = value.decode()
    if isinstance(value, str):
        try:
            return json.loads(value)
        except ValueError as exc:
            raise ConfigError(f"ds.attrs[{what!r}] is not valid JSON: {exc}", path=what) from exc
    return value


def _float64_column(col, name: str, path: Path) -> np.ndarray:
    """A Parquet column of float64 without nulls (as Result.save writes it), as a new array."""
    import pyarrow as pa

    if col.type != pa.float64() or col.null_count:
        raise EhssError(
            f"corrupt ehss result {str(path)!r}: column {name!r} is not float64 without nulls"
        )
    parts = [np.frombuffer(ch.buffers()[1], dtype="<f8", count=len(ch), offset=ch.offset * 8)
             for ch in col.chunks if len(ch)]
    return np.concatenate(parts).astype(np.float64, copy=False) if parts else np.empty(0)


def _digest(meta: Mapping[str, Any], signals: Mapping[str, np.ndarray]) -> str:
    """SHA-256 over the metadata (canonical JSON, without the digest itself) and each signal's
    name and little-endian float64 bytes, in the order of ``meta['names']``."""
    h = hashlib.sha256()
    body = {k: v for k, v in meta.items() if k != "sha256"}
    h.update(json.dumps(body, sort_keys=True, allow_nan=True, ensure_ascii=True).encode())
    for k in meta.get("names", []):
        h.update(k.encode() + b"\0")
        # the array's own buffer (no copy of a long signal); the same bytes as tobytes()
        h.update(memoryview(np.ascontiguousarray(signals[k], dtype="<f8")).cast("B"))
    return h.hexdigest()


def _verify(meta: Mapping[str, Any], signals: Mapping[str, np.ndarray], names, src: str) -> None:
    """Refuse a file whose sample count or digest does not match what it holds."""
    n = meta.get("samples")
    if not isinstance(n, int) or isinstance(n, bool):
        raise EhssError(f"corrupt ehss result {src}: its metadata has no sample count")
    for k in names:
        if np.asarray(signals[k]).shape != (n,):
            raise EhssError(
                f"corrupt ehss result {src}: signal {k!r} holds {np.asarray(signals[k]).size} "
                f"samples, the metadata says {n} (a truncated or edited file)"
            )
    if meta.get("sha256") != _digest(meta, signals):
        raise EhssError(
            f"corrupt ehss result {src}: its data or metadata do not match the SHA-256 it was "
            "saved with (the file was edited or damaged)"
        )


def meta_json(result) -> str:
    """The metadata a file of ``result`` holds, as JSON text: that of
    :meth:`Result.to_dict` without the signals, the sample count and the digest."""
    # the JSON form (tuples become lists...), exactly as a reader will see it
    meta = json.loads(json.dumps(result._meta(), allow_nan=True))
    meta["samples"] = len(result)
    meta["sha256"] = _digest(meta, result.signals)
    # ensure_ascii keeps the text 7-bit, which every container (MATLAB char included) holds.
    return json.dumps(meta, allow_nan=True, ensure_ascii=True)


def _run_attrs(result) -> dict:
    """The run metadata a frame carries (copies: editing them leaves the Result alone)."""
    return {
        "format": FORMAT_TAG,
        "units": dict(result.units),
        "config": copy.deepcopy(result.config),
        "seed": result.seed,
        "version": result.version,
        "status": result.status,
        "message": result.message,
        "stats": copy.deepcopy(result.stats),
    }


def _to_pandas(result):
    """The frame of :meth:`Result.to_pandas` (its docstring gives the layout)."""
    import pandas as pd

    index = pd.Index(result.t.copy(), name="t")
    # a dict of arrays: pandas copies them (its default for dict input)
    df = pd.DataFrame({k: v for k, v in result.signals.items() if k != "t"}, index=index,
                      copy=True)
    df.attrs = _run_attrs(result)
    return df


def _from_pandas(
    cls: type[R],
    df,
    *,
    units: Mapping[str, str] | None = None,
    config: dict | None = None,
    seed: int | None = None,
    version: str | None = None,
    status: str | None = None,
    message: str | None = None,
    stats: dict | None = None,
) -> R:
    """The Result of :meth:`Result.from_pandas` (its docstring gives the rules)."""
    attrs = dict(getattr(df, "attrs", None) or {})
    columns = list(df.columns)
    if df.index.name == "t":
        if "t" in columns:
            raise ConfigError(
                "the frame has both an index and a column named 't'; keep one",
                path="signals.t",
            )
        signals: dict[str, Any] = {"t": df.index.to_numpy(dtype=np.float64)}
    elif "t" in columns:
        signals = {}
    else:
        raise ConfigError(
            f"the frame needs time [s] as its index named 't' or as a column 't'; it has "
            f"index {df.index.name!r} and columns {', '.join(map(str, columns)) or 'none'}",
            path="signals.t",
        )
    for k in columns:
        col = df[k]
        if getattr(col, "ndim", 1) != 1:
            raise ConfigError(f"column {k!r} appears more than once", path="signals")
        try:
            signals[k] = col.to_numpy(dtype=np.float64, na_value=np.nan)
        except (TypeError, ValueError) as exc:
            raise ConfigError(
                f"column {k!r} ({col.dtype}) cannot be converted to float: {exc}",
                path=f"signals.{k}",
            ) from exc
    if "t" in columns:  # time first, as the simulator's results have it
        signals = {"t": signals["t"], **signals}
    attr_units = attrs.get("units")
    order = list(attr_units) if isinstance(attr_units, Mapping) else []
    if sorted(order) == sorted(signals):
        signals = {k: signals[k] for k in order}
    if version is None:
        version = attrs.get("version")
        if version is None:
            from ehss._version import __version__ as version

    def pick(value, key, default):
        if value is not None:
            return value
        got = attrs.get(key, default)
        return default if got is None else got

    return cls.from_signals(
        signals,
        units=_frame_units(units, attrs.get("units"), "from_pandas"),
        config=pick(config, "config", {}),
        seed=seed if seed is not None else attrs.get("seed"),
        version=version,
        status=pick(status, "status", "ok"),
        message=pick(message, "message", ""),
        stats=pick(stats, "stats", {}),
    )


def _to_xarray(result):
    """The dataset of :meth:`Result.to_xarray` (its docstring gives the layout)."""
    import xarray as xr

    data_vars = {
        k: ("t", v.copy(), {"units": result.units[k]})
        for k, v in result.signals.items()
        if k != "t"
    }
    attrs: dict[str, Any] = {
        "format": FORMAT_TAG,
        "version": result.version,
        "status": result.status,
        "message": result.message,
        "config": json.dumps(result.config, allow_nan=True, ensure_ascii=True),
        "stats": json.dumps(result.stats, allow_nan=True, ensure_ascii=True),
    }
    if result.seed is not None:
        attrs["seed"] = result.seed
    return xr.Dataset(
        data_vars,
        coords={"t": ("t", result.t.copy(), {"units": result.units["t"]})},
        attrs=attrs,
    )


def _from_xarray(cls: type[R], ds) -> R:
    """The Result of :meth:`Result.from_xarray` (its docstring gives the rules)."""
    if "t" not in ds.coords and "t" not in ds.data_vars:
        raise ConfigError("the dataset has no time coordinate 't' [s]", path="signals.t")
    signals: dict[str, np.ndarray] = {}
    units: dict[str, str] = {}
    for k in ("t", *(str(v) for v in ds.data_vars if v != "t")):
        var = ds[k]
        if var.dims != ("t",):
            raise ConfigError(
                f"data variable {k!r} has dimensions {var.dims}, a signal needs ('t',)",
                path=f"signals.{k}",
            )
        signals[k] = np.asarray(var.values, dtype=np.float64)
        if "units" in var.attrs:
            units[k] = str(var.attrs["units"])
    attrs = dict(ds.attrs)
    seed = attrs.get("seed")
    version = attrs.get("version")
    if version is None:
        from ehss._version import __version__ as version
    return cls.from_signals(
        signals,
        units=_frame_units(None, units, "from_xarray"),
        config=_json_attr(attrs.get("config", "{}"), "config"),
        seed=None if seed is None else int(seed),
        version=str(version),
        status=str(attrs.get("status", "ok")),
        message=str(attrs.get("message", "")),
        stats=_json_attr(attrs.get("stats", "{}"), "stats"),
    )


def from_meta(cls: type[R], meta_text: str | bytes, signals: Mapping[str, np.ndarray], src: str):
    try:
        meta = json.loads(meta_text)
    except (TypeError, ValueError) as exc:
        raise EhssError(f"{src}: the ehss metadata is not valid JSON ({exc})") from exc
    if not isinstance(meta, dict) or meta.get("format") != FORMAT_TAG:
        raise EhssError(f"{src} is not an ehss result (its metadata has no ehss format tag)")
    if meta.get("format_version", 0) > FORMAT_VERSION:
        raise EhssError(
            f"{src} was written by a newer ehss (result format "
            f"{meta['format_version']}, this one reads up to {FORMAT_VERSION}); upgrade ehss"
        )
    names = meta.get("names", [])
    missing = [k for k in names if k not in signals]
    if missing:
        raise EhssError(f"corrupt ehss result {src}: signal(s) {', '.join(missing)} missing")
    if meta.get("format_version", 0) >= 2:
        _verify(meta, signals, names, src)
    d = dict(meta)
    d.pop("samples", None)
    d.pop("sha256", None)
    d["signals"] = {k: signals[k] for k in names}
    try:
        return cls.from_dict(d)
    except ConfigError as exc:
        raise EhssError(f"corrupt ehss result {src}: {exc}") from exc


def _write_npz(result, path: Path) -> None:
    with open(path, "wb") as fh:  # a file object: numpy must not append '.npz'
        np.savez_compressed(fh, **result.signals, **{META_KEY: np.array(meta_json(result))})


def _read_npz(cls: type[R], path: Path) -> R:
    with np.load(path, allow_pickle=False) as data:
        if not hasattr(data, "files") or META_KEY not in data.files:
            raise EhssError(
                f"{str(path)!r} is not an ehss result: it has no {META_KEY!r} entry "
                "(it was not written by Result.save)"
            )
        meta = str(data[META_KEY][()])
        signals = {k: data[k] for k in data.files if k != META_KEY}
    return from_meta(cls, meta, signals, repr(str(path)))


def _write_csv_pair(result, path: Path, sidecar: Path) -> None:
    """The data table to ``path``, the metadata (indented JSON) to ``sidecar``."""
    names = list(result.signals)
    columns = [result.signals[k].tolist() for k in names]  # Python floats: repr is shortest
    fmt = float.__repr__
    with open(path, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(",".join(names) + "\n")
        rows = zip(*columns, strict=True)
        while block := [",".join(map(fmt, row)) for row in itertools.islice(rows, 4096)]:
            fh.write("\n".join(block) + "\n")
    meta = json.loads(meta_json(result))
    with open(sidecar, "w", encoding="utf-8", newline="\n") as fh:
        fh.write(json.dumps(meta, indent=1, allow_nan=True, ensure_ascii=True) + "\n")


def _read_csv(cls: type[R], path: Path) -> R:
    with open(path, encoding="utf-8") as fh:
        header = fh.readline()
        body = fh.read()
    if header.startswith(_CSV_PREFIX):  # the one-file layout
        return _read_csv_one_file(cls, path, header, body)
    side = csv_sidecar(path)
    if not side.is_file():
        raise EhssError(
            f"{str(path)!r} is not an ehss result: it has no metadata file "
            f"{side.name!r} beside it (Result.save writes both; copy them together)"
        )
    meta_text = side.read_text(encoding="utf-8")
    if not meta_text.endswith("}\n"):  # as Result.save ends it: anything else is cut short
        raise EhssError(f"corrupt ehss result {str(path)!r}: {side.name!r} is cut short")
    meta = json.loads(meta_text)
    names = meta.get("names", []) if isinstance(meta, dict) else []
    if header != ",".join(names) + "\n":
        raise EhssError(
            f"corrupt ehss result {str(path)!r}: its header row does not match the signal "
            f"names in {side.name!r}"
        )
    return _csv_rows(cls, path, body, names, meta_text)


def _read_csv_one_file(cls: type[R], path: Path, first: str, body: str) -> R:
    """The layout before the sidecar: ``# ehss-result {json}``, ``name [unit],...``."""
    meta_text = first[len(_CSV_PREFIX):]
    header, _, body = body.partition("\n")
    meta = json.loads(meta_text)
    names = meta.get("names", []) if isinstance(meta, dict) else []
    units = meta.get("units", {}) if isinstance(meta, dict) else {}
    expected = ",".join(f"{k} [{units.get(k, '')}]" for k in names)
    if header != expected:
        raise EhssError(
            f"corrupt ehss result {str(path)!r}: its header row does not match its metadata"
        )
    return _csv_rows(cls, path, body, names, meta_text)


def _csv_rows(cls: type[R], path: Path, body: str, names: list, meta_text: str) -> R:
    if body and not body.endswith("\n"):  # every row Result.save writes ends a line
        raise EhssError(f"corrupt ehss result {str(path)!r}: its last row is cut short")
    if body.strip():
        rows = np.loadtxt(io.StringIO(body), delimiter=",", dtype=np.float64, ndmin=2)
    else:  # a run with no samples
        rows = np.empty((0, len(names)))
    if rows.shape[1] != len(names):
        raise EhssError(
            f"corrupt ehss result {str(path)!r}: {rows.shape[1]} columns for "
            f"{len(names)} signals"
        )
    signals = {k: np.ascontiguousarray(rows[:, i]) for i, k in enumerate(names)}
    return from_meta(cls, meta_text, signals, repr(str(path)))



def _write_parquet(result, path: Path) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    schema = pa.schema(
        [pa.field(k, pa.float64(), metadata={_UNIT_KEY: result.units[k].encode()})
         for k in result.signals],
        metadata={_PARQUET_META_KEY: meta_json(result).encode()},
    )
    # from the float64 buffers: pa.array() on an ndarray would import pandas, if installed
    arrays = [
        pa.Array.from_buffers(pa.float64(), v.size,
                              [None, pa.py_buffer(np.ascontiguousarray(v, dtype="<f8"))])
        for v in result.signals.values()
    ]
    table = pa.Table.from_arrays(arrays, schema=schema)
    pq.write_table(table, str(path), write_page_checksum=True)


def _read_parquet(cls: type[R], path: Path) -> R:
    import pyarrow.parquet as pq

    # ParquetFile and the column buffers, not read_table/to_numpy, which import pandas
    with pq.ParquetFile(str(path), page_checksum_verification=True) as fh:
        table = fh.read()
    meta = (table.schema.metadata or {}).get(_PARQUET_META_KEY)
    if meta is None:
        raise EhssError(
            f"{str(path)!r} is not an ehss result: its schema metadata has no 'ehss' key "
            "(it was not written by Result.save)"
        )
    signals = {k: _float64_column(table.column(k), k, path) for k in table.column_names}
    result = from_meta(cls, meta.decode(), signals, repr(str(path)))
    for fld in table.schema:  # the columns' own units, where a file has them, must agree
        unit = (fld.metadata or {}).get(_UNIT_KEY)
        if unit is not None and result.units.get(fld.name) != unit.decode():
            raise EhssError(
                f"corrupt ehss result {str(path)!r}: column {fld.name!r} says unit "
                f"{unit.decode()!r}, its metadata {result.units.get(fld.name)!r}"
            )
    return result


def _write_mat(result, path: Path) -> None:
    from scipy.io import savemat

    mdict: dict[str, Any] = {k: v.reshape(-1, 1) for k, v in result.signals.items()}
    mdict[META_KEY] = meta_json(result)
    mdict["units"] = dict(result.units)
    with open(path, "wb") as fh:  # a file object: scipy must not append '.mat'
        savemat(fh, mdict, do_compression=True, long_field_names=True, oned_as="column")


def _read_mat(cls: type[R], path: Path) -> R:
    from scipy.io import loadmat

    data = loadmat(str(path), squeeze_me=False, chars_as_strings=True)
    if META_KEY not in data:
        raise EhssError(
            f"{str(path)!r} is not an ehss result: it has no {META_KEY!r} variable "
            "(it was not written by Result.save)"
        )
    meta = str(np.asarray(data[META_KEY]).reshape(-1)[0])
    signals = {
        k: np.asarray(v, dtype=np.float64).reshape(-1)
        for k, v in data.items()
        if not k.startswith("__") and k not in RESERVED_NAMES
    }
    return from_meta(cls, meta, signals, repr(str(path)))


# ------------------------------------------------------------------------ the entries
def _atomic(write_to: Callable[[Any, Path], None]) -> Callable[[Any, Path], None]:
    """A one-file writer that writes under a temporary name and moves the file into place."""
    def write(result, path: Path) -> None:
        with atomic_file(path) as tmp:
            write_to(result, tmp)
    return write


def _write_csv(result, path: Path) -> None:
    """The data file and its sidecar :func:`csv_sidecar`, both under temporary names; the data
    file is moved into place first and the sidecar, which completes the pair, last (the
    module docstring says why)."""
    with atomic_file(csv_sidecar(path)) as side_tmp, atomic_file(path) as tmp:
        _write_csv_pair(result, tmp, side_tmp)


register(ResultFormat("npz", _atomic(_write_npz), _read_npz, suffix=".npz"))
register(ResultFormat("csv", _write_csv, _read_csv, suffix=".csv"))
register(ResultFormat("parquet", _atomic(_write_parquet), _read_parquet, suffix=".parquet",
                      needs="pyarrow"))
register(ResultFormat("mat", _atomic(_write_mat), _read_mat, suffix=".mat", needs="scipy"))
register(ResultFormat("pandas", _to_pandas, _from_pandas, needs="pandas"))
register(ResultFormat("xarray", _to_xarray, _from_xarray, needs="xarray"))

#: The built-in file formats (suffix without the dot).
FORMATS: tuple[str, ...] = _file_formats()
