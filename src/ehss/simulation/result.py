"""The one result object every run returns: named signals with units, plus run metadata.

A :class:`Result` holds 1-D float signals of equal length (``'t'`` [s] is required), one unit
string per signal, the full JSON-serialisable configuration of the run, the random seed, the
ehss version, why the run stopped (``status``/``message``) and a few counters (``stats``).

It saves to and loads from four formats, chosen by suffix or by ``format=``; every round-trip is
exact (bit for bit for the signals):

========== ===================================================================================
suffix     layout
========== ===================================================================================
``.npz``   ``numpy.savez_compressed``: one array per signal, metadata as one JSON string
           under the key ``ehss_meta``
``.csv``   line 1 ``# ehss-result <json metadata>``, line 2 header ``name [unit],...``, then
           one row per sample written with ``%.17g`` (enough digits to round-trip float64)
``.parquet`` one float64 column per signal, the JSON metadata in the schema metadata ``ehss``
``.mat``   ``scipy.io.savemat``: one column vector per signal, ``ehss_meta`` (JSON string) and
           a ``units`` struct, for MATLAB users (``S = load('run.mat'); plot(S.t, S.y)``)
========== ===================================================================================

Integrity: the metadata of every file (format 2) holds the number of samples and a SHA-256
over the metadata and every signal's float64 bytes (``samples``, ``sha256``);
:meth:`Result.load` recomputes both and refuses a file whose data or metadata changed (an
edited value, a flipped status, a truncated table), whatever the format. Parquet files also
carry page checksums, npz its zip CRCs, the ``.mat`` file zlib's. Files of format 1 (no digest)
still load.

Signal names must be identifiers (a letter, then letters, digits or ``_``; at most 63
characters) so that every format, MATLAB included, can hold them without renaming; ``units``
and ``ehss_meta`` are reserved by the ``.mat`` layout.
"""

from __future__ import annotations

import copy
import hashlib
import io
import json
import math
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ehss.errors import ConfigError, EhssError

__all__ = [
    "FORMATS",
    "SIGNAL_UNITS",
    "STATUSES",
    "Result",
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
STATUSES: tuple[str, ...] = ("ok", "diverged", "constraint_violated")

#: Supported file formats (suffix without the dot).
FORMATS: tuple[str, ...] = ("npz", "csv", "parquet", "mat")

_FORMAT_TAG = "ehss-result"
_FORMAT_VERSION = 2  # 2: the file metadata holds 'samples' and 'sha256'
_META_KEY = "ehss_meta"  # npz entry and .mat variable holding the JSON metadata
_PARQUET_META_KEY = b"ehss"
_CSV_PREFIX = "# ehss-result "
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
        truncated file (nor destroys an existing one).

        Raises
        ------
        ConfigError
            For an unknown or missing suffix/format.
        """
        path = Path(path)
        fmt = _check_format(format, path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        try:
            getattr(self, f"_save_{fmt}")(tmp)
            os.replace(tmp, path)
        finally:
            if tmp.exists():
                tmp.unlink()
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
    def _save_csv(self, path: Path) -> None:
        names = list(self.signals)
        header = ",".join(f"{k} [{self.units[k]}]" for k in names)
        data = np.column_stack([self.signals[k] for k in names])
        with open(path, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(_CSV_PREFIX + self._meta_json() + "\n")
            fh.write(header + "\n")
            np.savetxt(fh, data, fmt="%.17g", delimiter=",")

    @classmethod
    def _load_csv(cls, path: Path) -> Result:
        with open(path, encoding="utf-8") as fh:
            first = fh.readline()
            if not first.startswith(_CSV_PREFIX):
                raise EhssError(
                    f"{str(path)!r} is not an ehss result: its first line does not start with "
                    f"{_CSV_PREFIX.strip()!r}"
                )
            meta_text = first[len(_CSV_PREFIX):]
            header = fh.readline()  # the header row, for people and pandas
            meta = json.loads(meta_text)
            names = meta.get("names", []) if isinstance(meta, dict) else []
            units = meta.get("units", {}) if isinstance(meta, dict) else {}
            body = fh.read()
        expected = ",".join(f"{k} [{units.get(k, '')}]" for k in names) + "\n"
        if header != expected:
            raise EhssError(
                f"corrupt ehss result {str(path)!r}: its header row does not match its metadata"
            )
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

        table = pa.table({k: pa.array(v, type=pa.float64()) for k, v in self.signals.items()})
        table = table.replace_schema_metadata({_PARQUET_META_KEY: self._meta_json().encode()})
        pq.write_table(table, str(path), write_page_checksum=True)

    @classmethod
    def _load_parquet(cls, path: Path) -> Result:
        import pyarrow.parquet as pq

        table = pq.read_table(str(path), page_checksum_verification=True)
        meta = (table.schema.metadata or {}).get(_PARQUET_META_KEY)
        if meta is None:
            raise EhssError(
                f"{str(path)!r} is not an ehss result: its schema metadata has no 'ehss' key "
                "(it was not written by Result.save)"
            )
        signals = {
            k: np.array(table.column(k).to_numpy(), dtype=np.float64) for k in table.column_names
        }
        return cls._from_meta(meta.decode(), signals, repr(str(path)))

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
            controller = self.config.get("controller", {})
            kb = controller.get("kb") if isinstance(controller, Mapping) else None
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
