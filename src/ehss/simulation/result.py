"""The one result object every run returns: named signals with units, plus run metadata.

A :class:`Result` holds 1-D float signals of equal length (``'t'`` [s] is required), one unit
string per signal, the full JSON-serialisable configuration of the run, the random seed, the
ehss version, why the run stopped (``status``/``message``) and a few counters (``stats``).

It saves to and loads from four formats, chosen by suffix or by ``format=``; every round-trip is
exact (bit for bit for the signals):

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
``# ehss-result {json}`` line, as before, or a trailing one) turns a plain ``read_csv`` into a
wrong table or an error, and units in the column names (``t [s]``) make ``df['t']`` fail. So
the data file is what every CSV reader expects, and the metadata lives beside it. The pair is
written atomically file by file: both under temporary names, then the data file renamed into
place first and the sidecar last. The sidecar carries the digest over both, so it is the
record that completes the pair: whoever finds ``run.csv.json`` finds the data it describes in
place; a crash between the two renames leaves a new data file beside the old sidecar (or none),
which :meth:`Result.load` refuses (digest mismatch, or "no sidecar"), never a pair that loads
changed values. Copy or move both files together. CSV files of the former one-file layout
(first line ``# ehss-result {json}``, header ``name [unit],...``) still load.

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

Signal names must be identifiers (a letter, then letters, digits or ``_``; at most 63
characters) so that every format, MATLAB included, can hold them without renaming; ``units``
and ``ehss_meta`` are reserved by the ``.mat`` layout.
"""

from __future__ import annotations

import copy
import hashlib
import io
import itertools
import json
import math
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ehss.constraint import bound_of
from ehss.errors import ConfigError, EhssError
from ehss.outputs import atomic_file

__all__ = [
    "FORMATS",
    "SIGNAL_UNITS",
    "STATUSES",
    "Result",
    "csv_sidecar",
    "load_result",
]

#: Units of the signals the simulator produces (a Result may hold a subset, or extra names).
SIGNAL_UNITS: dict[str, str] = {
    "t": "s",
    "y_d": "m",
    "dy_d": "m/s",
    "y": "m",
    "z1": "m",  # y - y_d
    "x1": "m",
    "x2": "m/s",
    "x3": "Pa",
    "x_hat1": "m",
    "x_hat2": "m/s",
    "x_hat3": "Pa",
    "Delta1": "m/s^2",
    "Delta2": "Pa/s",
    "Delta_hat1": "m/s^2",
    "Delta_hat2": "Pa/s",
    "Q_L": "m^3/s",
    "u": "V",
    "alpha1": "m/s",
    "alpha2": "Pa",
    "dalpha1": "m/s^2",
    "dalpha2": "Pa/s",
    "barrier": "1/m",
    "z2": "m/s",
    "z3": "Pa",
    "inj1": "m/s",
    "inj2": "m/s^2",
    "inj3": "Pa/s",
    "inj_rate1": "m/s^3",
    "inj_rate2": "Pa/s^2",
    "theta_hat2": "1/s",
    "theta_hat3": "Pa/m",
    "theta_hat4": "1/s",
    "y_measured": "m",
    "p_L_measured": "Pa",
}

#: Allowed values of :attr:`Result.status`.
STATUSES: tuple[str, ...] = ("ok", "diverged", "constraint_violated", "interrupted")

#: Supported file formats (suffix without the dot).
FORMATS: tuple[str, ...] = ("npz", "csv", "parquet", "mat")

_FORMAT_TAG = "ehss-result"
_FORMAT_VERSION = 2  # 2: the file metadata holds 'samples' and 'sha256'
_META_KEY = "ehss_meta"  # npz entry and .mat variable holding the JSON metadata
_PARQUET_META_KEY = b"ehss"
_CSV_PREFIX = "# ehss-result "  # first line of the former one-file CSV layout (still read)
_SIDECAR_SUFFIX = ".json"  # run.csv -> run.csv.json
_UNIT_KEY = b"unit"  # Parquet field metadata key of a column's unit
_RESERVED_NAMES = frozenset({_META_KEY, "units"})
_NAME_RE = re.compile(r"[A-Za-z][A-Za-z0-9_]{0,62}")


def _json_default(obj: Any) -> Any:
    """Let numpy scalars and arrays through ``json.dumps`` as plain Python values."""
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"object of type {type(obj).__name__} is not JSON serialisable")


def _normalise_json(value: Any, what: str) -> Any:
    """Return ``value`` as it comes back from JSON (tuples -> lists, numpy -> Python).

    Storing the normalised form means a Result in memory equals the one loaded from disk.
    """
    try:
        text = json.dumps(value, default=_json_default, allow_nan=True)
    except (TypeError, ValueError) as exc:
        raise ConfigError(
            f"Result.{what} must be JSON-serialisable (dicts, lists, str, numbers, bool, None); "
            f"{exc}",
            path=what,
        ) from exc
    return json.loads(text)


def _check_format(fmt: str | None, path: Path) -> str:
    """Resolve the file format from ``fmt`` or the suffix of ``path``."""
    if fmt is None:
        fmt = path.suffix
        if not fmt:
            raise ConfigError(
                f"cannot tell the format of {str(path)!r}: it has no suffix; use one of "
                f"{', '.join('.' + f for f in FORMATS)} or pass format=",
                path="format",
            )
    key = fmt.lower().lstrip(".")
    if key not in FORMATS:
        raise ConfigError(
            f"unsupported result format {fmt!r} (for {str(path)!r}); supported: "
            f"{', '.join('.' + f for f in FORMATS)}",
            path="format",
        )
    return key


def csv_sidecar(path: str | os.PathLike) -> Path:
    """The metadata file that goes with the CSV result ``path``: ``run.csv`` -> ``run.csv.json``
    (see the module docstring)."""
    path = Path(path)
    return path.with_name(path.name + _SIDECAR_SUFFIX)


def _frame_units(units: Any, names, attrs_units: Any, where: str) -> dict[str, str]:
    """Units for the signals ``names`` of a frame: ``units`` (an argument) over the frame's own
    (``attrs_units``) over :data:`SIGNAL_UNITS`; names that have none are left out, so that the
    Result's validation names them."""
    table = dict(SIGNAL_UNITS)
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
    return {k: table[k] for k in names if k in table}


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
        h.update(np.ascontiguousarray(signals[k], dtype="<f8").tobytes())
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


@dataclass(eq=False)
class Result:
    """Named signals of one run, with units and the metadata needed to reproduce it.

    Parameters
    ----------
    signals : dict of str to array_like
        1-D float signals, all as long as ``signals['t']`` (time [s], finite, non-decreasing).
        Names must be identifiers (see module docstring). Arrays already of dtype float64 are
        kept without copying.
    units : dict of str to str
        Exactly one unit string per signal name (``''`` for dimensionless).
        :data:`SIGNAL_UNITS` lists those of the simulator's signals.
    config : dict
        Full JSON-serialisable configuration of the run. Stored in its JSON form (tuples become
        lists, numpy scalars Python numbers) so the in-memory and the loaded Result agree.
    seed : int or None
        Seed of the run's random generator.
    version : str
        ehss version that produced the run.
    status : {'ok', 'diverged', 'constraint_violated'}
        Why the run ended.
    message : str
        Explanation when ``status != 'ok'``.
    stats : dict
        JSON-serialisable counters (wall time, steps, ...).

    Raises
    ------
    ConfigError
        If any of the above does not hold; the message names the offending field.
    """

    signals: dict[str, np.ndarray]
    units: dict[str, str]
    config: dict
    seed: int | None
    version: str
    status: str = "ok"
    message: str = ""
    stats: dict = field(default_factory=dict)

    # Not iterable on purpose: len() counts samples while `in` looks at names; use `.names`.
    __iter__ = None  # type: ignore[assignment]

    def __post_init__(self) -> None:
        self.signals = self._validated_signals(self.signals)
        self.units = self._validated_units(self.units)
        if not isinstance(self.config, Mapping):
            raise ConfigError(
                f"Result.config must be a dict, got {type(self.config).__name__}", path="config"
            )
        self.config = _normalise_json(dict(self.config), "config")
        if self.stats is None:
            self.stats = {}
        if not isinstance(self.stats, Mapping):
            raise ConfigError(
                f"Result.stats must be a dict, got {type(self.stats).__name__}", path="stats"
            )
        self.stats = _normalise_json(dict(self.stats), "stats")
        if self.seed is not None:
            if isinstance(self.seed, bool) or not isinstance(self.seed, int | np.integer):
                raise ConfigError(
                    f"Result.seed must be an int or None, got {self.seed!r}", path="seed"
                )
            self.seed = int(self.seed)
        if not isinstance(self.version, str):
            raise ConfigError(
                f"Result.version must be a str, got {self.version!r}", path="version"
            )
        if self.status not in STATUSES:
            raise ConfigError(
                f"Result.status must be one of {', '.join(map(repr, STATUSES))}; "
                f"got {self.status!r}",
                path="status",
            )
        if not isinstance(self.message, str):
            raise ConfigError(
                f"Result.message must be a str, got {self.message!r}", path="message"
            )

    @staticmethod
    def _validated_signals(signals: Any) -> dict[str, np.ndarray]:
        if not isinstance(signals, Mapping):
            raise ConfigError(
                f"Result.signals must be a dict of name -> 1-D array, got "
                f"{type(signals).__name__}",
                path="signals",
            )
        if "t" not in signals:
            raise ConfigError(
                f"Result.signals needs a time signal 't' [s]; got {', '.join(signals) or 'none'}",
                path="signals.t",
            )
        out: dict[str, np.ndarray] = {}
        for name, values in signals.items():
            where = f"signals.{name}"
            if not isinstance(name, str) or not _NAME_RE.fullmatch(name):
                raise ConfigError(
                    f"signal name {name!r} is not allowed: use a letter followed by letters, "
                    "digits or '_' (at most 63 characters), so every file format can hold it",
                    path="signals",
                )
            if name in _RESERVED_NAMES:
                raise ConfigError(
                    f"signal name {name!r} is reserved by the .mat layout; rename the signal",
                    path=where,
                )
            if np.iscomplexobj(values):
                raise ConfigError(f"signal {name!r} is complex; signals must be real", path=where)
            try:
                arr = np.asarray(values, dtype=np.float64)
            except (TypeError, ValueError) as exc:
                raise ConfigError(
                    f"signal {name!r} cannot be converted to float: {exc}", path=where
                ) from exc
            if arr.ndim != 1:
                raise ConfigError(
                    f"signal {name!r} must be 1-D, got shape {arr.shape}", path=where
                )
            out[name] = arr
        t = out["t"]
        n = t.shape[0]
        for name, arr in out.items():
            if arr.shape[0] != n:
                raise ConfigError(
                    f"signal {name!r} has {arr.shape[0]} samples but 't' has {n}; "
                    "all signals must have the same length",
                    path=f"signals.{name}",
                )
        if not np.all(np.isfinite(t)):
            raise ConfigError("time signal 't' contains NaN or Inf", path="signals.t")
        if n > 1 and np.any(np.diff(t) < 0):
            k = int(np.argmax(np.diff(t) < 0))
            raise ConfigError(
                f"time signal 't' must be non-decreasing; t[{k + 1}] = {t[k + 1]!r} < "
                f"t[{k}] = {t[k]!r}",
                path="signals.t",
            )
        return out

    def _validated_units(self, units: Any) -> dict[str, str]:
        if not isinstance(units, Mapping):
            raise ConfigError(
                f"Result.units must be a dict of name -> unit string, got {type(units).__name__}",
                path="units",
            )
        missing = [name for name in self.signals if name not in units]
        if missing:
            hints = [f"{m} [{SIGNAL_UNITS[m]}]" for m in missing if m in SIGNAL_UNITS]
            hint = f" (known units: {', '.join(hints)})" if hints else ""
            raise ConfigError(
                f"missing unit for signal(s) {', '.join(missing)}{hint}; give one unit string "
                "per signal ('' if dimensionless)",
                path="units",
            )
        extra = [name for name in units if name not in self.signals]
        if extra:
            raise ConfigError(
                f"units given for name(s) that are not signals: {', '.join(map(str, extra))}",
                path="units",
            )
        out: dict[str, str] = {}
        for name in self.signals:  # keep the signals' order
            unit = units[name]
            if not isinstance(unit, str) or "\n" in unit or "\r" in unit:
                raise ConfigError(
                    f"unit of {name!r} must be a one-line str, got {unit!r}", path=f"units.{name}"
                )
            out[name] = unit
        return out

    @classmethod
    def from_signals(
        cls,
        signals: Mapping[str, Any],
        *,
        config: dict | None = None,
        seed: int | None = None,
        units: Mapping[str, str] | None = None,
        version: str | None = None,
        status: str = "ok",
        message: str = "",
        stats: dict | None = None,
    ) -> Result:
        """Build a Result taking units from :data:`SIGNAL_UNITS` and the installed version.

        ``units`` overrides or adds to :data:`SIGNAL_UNITS` (extra signal names need one).
        """
        if version is None:
            from ehss._version import __version__ as version
        table = {**SIGNAL_UNITS, **(units or {})}
        picked = {name: table[name] for name in signals if name in table}
        return cls(
            signals=dict(signals),
            units=picked,
            config=config or {},
            seed=seed,
            version=version,
            status=status,
            message=message,
            stats=stats or {},
        )

    # ------------------------------------------------------------------ access
    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.signals[name]
        except (KeyError, TypeError):
            raise KeyError(
                f"no signal {name!r} in this result; available: {', '.join(self.signals)}"
            ) from None

    def __contains__(self, name: object) -> bool:
        return name in self.signals

    def __len__(self) -> int:
        """Number of samples."""
        return int(self.signals["t"].shape[0])

    @property
    def names(self) -> tuple[str, ...]:
        """Signal names, in insertion order."""
        return tuple(self.signals)

    @property
    def t(self) -> np.ndarray:
        """Time [s]."""
        return self.signals["t"]

    @property
    def duration(self) -> float:
        """``t[-1] - t[0]`` [s] (0.0 with fewer than two samples)."""
        t = self.t
        return float(t[-1] - t[0]) if t.size > 1 else 0.0

    def __repr__(self) -> str:
        n = len(self)
        span = f"t=[{self.t[0]:.6g}, {self.t[-1]:.6g}] s" if n else "t=[] s"
        return (
            f"Result(status={self.status!r}, {len(self.signals)} signals, {n} samples, {span})"
        )

    def equals(self, other: object, *, equal_nan: bool = True) -> bool:
        """True if ``other`` holds the same signals (exactly), units and metadata."""
        if not isinstance(other, Result):
            return False
        if self.names != other.names:
            return False
        if not all(
            np.array_equal(self.signals[k], other.signals[k], equal_nan=equal_nan)
            for k in self.names
        ):
            return False
        return self._meta() == other._meta()

    def window(self, t0: float | None = None, t1: float | None = None) -> Result:
        """Copy of the samples with ``t0 <= t <= t1`` (``None``: open end).

        Metadata (config, seed, status, ...) is copied unchanged.
        """
        lo = -math.inf if t0 is None else float(t0)
        hi = math.inf if t1 is None else float(t1)
        if math.isnan(lo) or math.isnan(hi) or lo > hi:
            raise ConfigError(f"window needs t0 <= t1, got t0={t0!r}, t1={t1!r}", path="window")
        mask = (self.t >= lo) & (self.t <= hi)
        return Result(
            signals={k: v[mask].copy() for k, v in self.signals.items()},
            units=dict(self.units),
            config=copy.deepcopy(self.config),
            seed=self.seed,
            version=self.version,
            status=self.status,
            message=self.message,
            stats=copy.deepcopy(self.stats),
        )

    # ------------------------------------------------------------------ dict form
    def _meta(self) -> dict:
        return {
            "format": _FORMAT_TAG,
            "format_version": _FORMAT_VERSION,
            "names": list(self.signals),
            "units": dict(self.units),
            "config": self.config,
            "seed": self.seed,
            "version": self.version,
            "status": self.status,
            "message": self.message,
            "stats": self.stats,
        }

    def _meta_json(self) -> str:
        """The metadata a file holds: :meth:`_meta`, the sample count and the digest."""
        # the JSON form (tuples become lists...), exactly as a reader will see it
        meta = json.loads(json.dumps(self._meta(), allow_nan=True))
        meta["samples"] = len(self)
        meta["sha256"] = _digest(meta, self.signals)
        # ensure_ascii keeps the text 7-bit, which every container (MATLAB char included) holds.
        return json.dumps(meta, allow_nan=True, ensure_ascii=True)

    def to_dict(self, *, arrays: bool = True) -> dict:
        """Plain-dict form; ``arrays=False`` gives lists (JSON-serialisable, exact via repr)."""
        d = copy.deepcopy(self._meta())
        d["signals"] = {
            k: (v.copy() if arrays else v.tolist()) for k, v in self.signals.items()
        }
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Result:
        """Inverse of :meth:`to_dict` (accepts arrays or lists)."""
        if not isinstance(d, Mapping) or "signals" not in d:
            raise EhssError("not an ehss result dict: it has no 'signals' entry")
        tag = d.get("format", _FORMAT_TAG)
        if tag != _FORMAT_TAG:
            raise EhssError(f"not an ehss result dict: format is {tag!r}, not {_FORMAT_TAG!r}")
        names = d.get("names") or list(d["signals"])
        if sorted(names) != sorted(d["signals"]):
            raise EhssError("corrupt ehss result: 'names' does not match the signals")
        return cls(
            signals={k: d["signals"][k] for k in names},
            units=d.get("units", {}),
            config=d.get("config", {}),
            seed=d.get("seed"),
            version=d.get("version", ""),
            status=d.get("status", "ok"),
            message=d.get("message", ""),
            stats=d.get("stats", {}),
        )

    # ------------------------------------------------------------------ data frames
    def _run_attrs(self) -> dict:
        """The run metadata a frame carries (copies: editing them leaves the Result alone)."""
        return {
            "format": _FORMAT_TAG,
            "units": dict(self.units),
            "config": copy.deepcopy(self.config),
            "seed": self.seed,
            "version": self.version,
            "status": self.status,
            "message": self.message,
            "stats": copy.deepcopy(self.stats),
        }

    def to_pandas(self):
        """The signals as a :class:`pandas.DataFrame` indexed by time.

        The index is ``t`` (float64, named ``'t'``, unit s); every other signal is a float64
        column, in the Result's order, its values the Result's exactly (a copy). ``df.attrs``
        holds the metadata: ``units`` (one unit per column and for ``t``, in signal order),
        ``config``, ``seed``, ``version``, ``status``, ``message``, ``stats`` and
        ``format`` (``'ehss-result'``). pandas keeps ``attrs`` through most operations, so a
        derived frame may carry units of columns it no longer has; :meth:`from_pandas` uses
        those of the columns present. Needs pandas (``pip install ehss[frames]``).
        """
        import pandas as pd

        index = pd.Index(self.t.copy(), name="t")
        # a dict of arrays: pandas copies them (its default for dict input)
        df = pd.DataFrame({k: v for k, v in self.signals.items() if k != "t"}, index=index,
                          copy=True)
        df.attrs = self._run_attrs()
        return df

    @classmethod
    def from_pandas(
        cls,
        df,
        *,
        units: Mapping[str, str] | None = None,
        config: dict | None = None,
        seed: int | None = None,
        version: str | None = None,
        status: str | None = None,
        message: str | None = None,
        stats: dict | None = None,
    ) -> Result:
        """A Result from a DataFrame: the exact inverse of :meth:`to_pandas`.

        Time comes from the index if it is named ``'t'``, else from a column ``'t'``; every
        other column is a signal (converted to float64; nullable NA becomes NaN). The
        metadata comes from the keyword arguments, else from ``df.attrs`` (as
        :meth:`to_pandas` writes it), else from the defaults of :meth:`from_signals`: units
        from :data:`SIGNAL_UNITS` (a signal without a unit is an error), the installed
        version, status ``'ok'``. Signals keep the order of ``df.attrs['units']`` when it
        names exactly the frame's signals, else ``t`` comes first, then the columns.

        So ``Result.from_pandas(pd.read_csv('run.csv'))`` reads a plain table, and
        ``Result.from_pandas(df).save('run.parquet')`` saves a frame in any format.

        Raises
        ------
        ConfigError
            No time index or column, a column that is not numeric, a name that is not an
            identifier, a missing unit, or metadata that does not validate.
        """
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

        return cls(
            signals=signals,
            units=_frame_units(units, signals, attrs.get("units"), "from_pandas"),
            config=pick(config, "config", {}),
            seed=seed if seed is not None else attrs.get("seed"),
            version=version,
            status=pick(status, "status", "ok"),
            message=pick(message, "message", ""),
            stats=pick(stats, "stats", {}),
        )

    def to_xarray(self):
        """The signals as an :class:`xarray.Dataset` over the coordinate ``t``.

        ``ds['t']`` is the time coordinate, every other signal a float64 data variable along
        ``t``; each has ``attrs['units']``. ``ds.attrs`` holds the run metadata as netCDF
        can store it: ``format`` (``'ehss-result'``), ``version``, ``status``, ``message``,
        ``seed`` (left out when None), and ``config`` and ``stats`` as JSON strings
        (``json.loads(ds.attrs['config'])``). :meth:`from_xarray` is the inverse (``t``
        first, then the data variables). Needs xarray (``pip install ehss[frames]``).
        """
        import xarray as xr

        data_vars = {
            k: ("t", v.copy(), {"units": self.units[k]})
            for k, v in self.signals.items()
            if k != "t"
        }
        attrs: dict[str, Any] = {
            "format": _FORMAT_TAG,
            "version": self.version,
            "status": self.status,
            "message": self.message,
            "config": json.dumps(self.config, allow_nan=True, ensure_ascii=True),
            "stats": json.dumps(self.stats, allow_nan=True, ensure_ascii=True),
        }
        if self.seed is not None:
            attrs["seed"] = self.seed
        return xr.Dataset(
            data_vars,
            coords={"t": ("t", self.t.copy(), {"units": self.units["t"]})},
            attrs=attrs,
        )

    @classmethod
    def from_xarray(cls, ds) -> Result:
        """A Result from a Dataset written by :meth:`to_xarray` (or like it: a coordinate
        ``t`` and 1-D data variables along it, units in each one's ``attrs['units']``, else
        from :data:`SIGNAL_UNITS`).

        Raises
        ------
        ConfigError
            No coordinate ``t``, a data variable not 1-D along ``t``, a missing unit, or
            metadata that does not validate.
        """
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
        return cls(
            signals=signals,
            units=_frame_units(None, signals, units, "from_xarray"),
            config=_json_attr(attrs.get("config", "{}"), "config"),
            seed=None if seed is None else int(seed),
            version=str(version),
            status=str(attrs.get("status", "ok")),
            message=str(attrs.get("message", "")),
            stats=_json_attr(attrs.get("stats", "{}"), "stats"),
        )

    @classmethod
    def _from_meta(cls, meta_text: str | bytes, signals: Mapping[str, np.ndarray], src: str):
        try:
            meta = json.loads(meta_text)
        except (TypeError, ValueError) as exc:
            raise EhssError(f"{src}: the ehss metadata is not valid JSON ({exc})") from exc
        if not isinstance(meta, dict) or meta.get("format") != _FORMAT_TAG:
            raise EhssError(f"{src} is not an ehss result (its metadata has no ehss format tag)")
        if meta.get("format_version", 0) > _FORMAT_VERSION:
            raise EhssError(
                f"{src} was written by a newer ehss (result format "
                f"{meta['format_version']}, this one reads up to {_FORMAT_VERSION}); upgrade ehss"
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

    # ------------------------------------------------------------------ files
    def save(self, path: str | os.PathLike, format: str | None = None) -> Path:
        """Write the result to ``path`` and return it as a :class:`~pathlib.Path`.

        The format comes from ``format`` (``'npz'``, ``'csv'``, ``'parquet'``, ``'mat'``) or
        else from the suffix. Missing parent directories are created. The file is written
        under a temporary name and moved into place, so a failed save never leaves a
        truncated file (nor destroys an existing one). A CSV result is two files, ``path``
        and its sidecar :func:`csv_sidecar` (``path`` + ``.json``): both are written under
        temporary names, then the data file is moved into place first and the sidecar last
        (the module docstring says why); the returned path is the data file's.

        Raises
        ------
        ConfigError
            For an unknown or missing suffix/format.
        """
        path = Path(path)
        fmt = _check_format(format, path)
        if fmt == "csv":
            # data first, the sidecar (which completes the pair) last: the inner file is
            # renamed into place first
            with atomic_file(csv_sidecar(path)) as side_tmp, atomic_file(path) as tmp:
                self._save_csv(tmp, side_tmp)
            return path
        with atomic_file(path) as tmp:
            getattr(self, f"_save_{fmt}")(tmp)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike, format: str | None = None) -> Result:
        """Read a result written by :meth:`save`.

        Raises
        ------
        ConfigError
            For an unknown suffix/format.
        EhssError
            If the file is not an ehss result (or is corrupt).
        FileNotFoundError
            If there is no such file.
        """
        path = Path(path)
        fmt = _check_format(format, path)
        if not path.is_file():
            raise FileNotFoundError(f"no result file {str(path)!r}")
        try:
            return getattr(cls, f"_load_{fmt}")(path)
        except EhssError:
            raise
        except Exception as exc:  # a foreign or damaged file: say so, keep the cause
            raise EhssError(
                f"{str(path)!r} could not be read as an ehss .{fmt} result: "
                f"{type(exc).__name__}: {exc}"
            ) from exc

    # npz ------------------------------------------------------------------
    def _save_npz(self, path: Path) -> None:
        with open(path, "wb") as fh:  # a file object: numpy must not append '.npz'
            np.savez_compressed(fh, **self.signals, **{_META_KEY: np.array(self._meta_json())})

    @classmethod
    def _load_npz(cls, path: Path) -> Result:
        with np.load(path, allow_pickle=False) as data:
            if not hasattr(data, "files") or _META_KEY not in data.files:
                raise EhssError(
                    f"{str(path)!r} is not an ehss result: it has no {_META_KEY!r} entry "
                    "(it was not written by Result.save)"
                )
            meta = str(data[_META_KEY][()])
            signals = {k: data[k] for k in data.files if k != _META_KEY}
        return cls._from_meta(meta, signals, repr(str(path)))

    # csv ------------------------------------------------------------------
    def _save_csv(self, path: Path, sidecar: Path) -> None:
        """The data table to ``path``, the metadata (indented JSON) to ``sidecar``."""
        names = list(self.signals)
        columns = [self.signals[k].tolist() for k in names]  # Python floats: repr is shortest
        fmt = float.__repr__
        with open(path, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(",".join(names) + "\n")
            rows = zip(*columns, strict=True)
            while block := [",".join(map(fmt, row)) for row in itertools.islice(rows, 4096)]:
                fh.write("\n".join(block) + "\n")
        meta = json.loads(self._meta_json())
        with open(sidecar, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(json.dumps(meta, indent=1, allow_nan=True, ensure_ascii=True) + "\n")

    @classmethod
    def _load_csv(cls, path: Path) -> Result:
        with open(path, encoding="utf-8") as fh:
            header = fh.readline()
            body = fh.read()
        if header.startswith(_CSV_PREFIX):  # the former one-file layout
            return cls._load_csv_one_file(path, header, body)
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
        return cls._csv_rows(path, body, names, meta_text)

    @classmethod
    def _load_csv_one_file(cls, path: Path, first: str, body: str) -> Result:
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
        return cls._csv_rows(path, body, names, meta_text)

    @classmethod
    def _csv_rows(cls, path: Path, body: str, names: list, meta_text: str) -> Result:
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
        return cls._from_meta(meta_text, signals, repr(str(path)))

    # parquet ----------------------------------------------------------------
    def _save_parquet(self, path: Path) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        schema = pa.schema(
            [pa.field(k, pa.float64(), metadata={_UNIT_KEY: self.units[k].encode()})
             for k in self.signals],
            metadata={_PARQUET_META_KEY: self._meta_json().encode()},
        )
        # from the float64 buffers: pa.array() on an ndarray would import pandas, if installed
        arrays = [
            pa.Array.from_buffers(pa.float64(), v.size,
                                  [None, pa.py_buffer(np.ascontiguousarray(v, dtype="<f8"))])
            for v in self.signals.values()
        ]
        table = pa.Table.from_arrays(arrays, schema=schema)
        pq.write_table(table, str(path), write_page_checksum=True)

    @classmethod
    def _load_parquet(cls, path: Path) -> Result:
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
        result = cls._from_meta(meta.decode(), signals, repr(str(path)))
        for fld in table.schema:  # the columns' own units (files since they exist) must agree
            unit = (fld.metadata or {}).get(_UNIT_KEY)
            if unit is not None and result.units.get(fld.name) != unit.decode():
                raise EhssError(
                    f"corrupt ehss result {str(path)!r}: column {fld.name!r} says unit "
                    f"{unit.decode()!r}, its metadata {result.units.get(fld.name)!r}"
                )
        return result

    # mat ------------------------------------------------------------------
    def _save_mat(self, path: Path) -> None:
        from scipy.io import savemat

        mdict: dict[str, Any] = {k: v.reshape(-1, 1) for k, v in self.signals.items()}
        mdict[_META_KEY] = self._meta_json()
        mdict["units"] = dict(self.units)
        with open(path, "wb") as fh:  # a file object: scipy must not append '.mat'
            savemat(fh, mdict, do_compression=True, long_field_names=True, oned_as="column")

    @classmethod
    def _load_mat(cls, path: Path) -> Result:
        from scipy.io import loadmat

        data = loadmat(str(path), squeeze_me=False, chars_as_strings=True)
        if _META_KEY not in data:
            raise EhssError(
                f"{str(path)!r} is not an ehss result: it has no {_META_KEY!r} variable "
                "(it was not written by Result.save)"
            )
        meta = str(np.asarray(data[_META_KEY]).reshape(-1)[0])
        signals = {
            k: np.asarray(v, dtype=np.float64).reshape(-1)
            for k, v in data.items()
            if not k.startswith("__") and k not in _RESERVED_NAMES
        }
        return cls._from_meta(meta, signals, repr(str(path)))

    # ------------------------------------------------------------------ analysis
    def metrics(self, window: Any = None, kb: float | None = None) -> dict:
        """Tracking metrics of ``y`` against ``y_d`` (see :func:`ehss.metrics.compute_metrics`).

        ``kb`` [m] defaults to ``config['controller']['kb']`` when present.
        """
        from ehss.metrics import compute_metrics

        if kb is None:
            kb = bound_of(self.config)
        return compute_metrics(self["t"], self["y"], self["y_d"], kb=kb, window=window)

    def plot(self, kind: str = "overview", path: str | os.PathLike | None = None, **kw: Any):
        """Plot with :mod:`ehss.reports.plots`; returns a matplotlib Figure (headless).

        ``kind`` is one of ``'overview'``, ``'tracking'``, ``'error'``,
        ``'tracking_and_error'``, ``'estimates'``. ``path`` saves the figure (``.png``,
        ``.svg``, or no suffix for both).
        """
        from ehss.reports import plots

        kinds = {
            "overview": plots.plot_overview,
            "tracking": plots.plot_tracking,
            "error": plots.plot_error,
            "tracking_and_error": plots.plot_tracking_and_error,
            "estimates": plots.plot_estimates,
        }
        if kind not in kinds:
            raise ConfigError(
                f"unknown plot kind {kind!r}; choose one of {', '.join(kinds)}", path="kind"
            )
        return kinds[kind](self, path=path, **kw)


def load_result(path: str | os.PathLike, format: str | None = None) -> Result:
    """Read a result written by :meth:`Result.save` (same as :meth:`Result.load`)."""
    return Result.load(path, format=format)
