"""The one result object every run returns: named signals with units, plus run metadata.

A :class:`Result` holds 1-D float signals of equal length (``'t'`` [s] is required), one unit
string per signal, the full JSON-serialisable configuration of the run, the random seed, the
ehss version, why the run stopped (``status``/``message``) and a few counters (``stats``).

It saves to and loads from four file formats (``.npz``, ``.csv``, ``.parquet``, ``.mat``),
chosen by suffix or by ``format=``, and converts to and from pandas and xarray frames; every
round-trip is exact (bit for bit for the signals), and :meth:`Result.load` checks the digest
every file carries. The layouts, readers and writers are the entries of the format registry
:mod:`ehss.simulation.result_io`.

Signal names must be identifiers (a letter, then letters, digits or ``_``; at most 63
characters) so that every format, MATLAB included, can hold them without renaming; ``units``
and ``ehss_meta`` are reserved by the ``.mat`` layout.
"""

from __future__ import annotations

import copy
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
from ehss.errors import ConfigError, EhssError, IntegrityError
from ehss.simulation.result_io import (
    FORMAT_TAG,
    FORMAT_VERSION,
    RESERVED_NAMES,
    file_format,
)
from ehss.simulation.result_io import get as result_format

__all__ = [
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
STATUSES: tuple[str, ...] = ("ok", "diverged", "constraint_violated", "interrupted")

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
            if name in RESERVED_NAMES:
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

    def _repr_html_(self) -> str:
        """A compact HTML summary for Jupyter: status, span, seed, version, and one row per
        signal with its unit and range (at most 24 rows; the rest counted)."""
        from ehss.metrics.display import fmt_value, html_table

        n = len(self)
        span = f"t = [{self.t[0]:.6g}, {self.t[-1]:.6g}] s" if n else "t = []"
        head = (f"Result: status {self.status!r}, {len(self.signals)} signals, {n} samples, "
                f"{span}, seed {self.seed}, ehss {self.version}")
        rows = []
        names = [k for k in self.names if k != "t"]
        for k in names[:24]:
            v = self.signals[k]
            lo, hi = (fmt_value(float(np.nanmin(v))), fmt_value(float(np.nanmax(v)))) \
                if v.size and np.isfinite(v).any() else ("", "")
            rows.append((k, self.units.get(k, ""), lo, hi))
        if len(names) > 24:
            rows.append((f"... {len(names) - 24} more", "", "", ""))
        out = html_table(["signal", "unit", "min", "max"], rows, caption=head)
        if self.message:
            import html as _html

            out += f"<p>{_html.escape(self.message)}</p>"
        return out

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
            "format": FORMAT_TAG,
            "format_version": FORMAT_VERSION,
            "names": list(self.signals),
            "units": dict(self.units),
            "config": self.config,
            "seed": self.seed,
            "version": self.version,
            "status": self.status,
            "message": self.message,
            "stats": self.stats,
        }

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
        tag = d.get("format", FORMAT_TAG)
        if tag != FORMAT_TAG:
            raise EhssError(f"not an ehss result dict: format is {tag!r}, not {FORMAT_TAG!r}")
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
        return result_format("pandas").write(self)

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
        return result_format("pandas").read(
            cls, df, units=units, config=config, seed=seed, version=version, status=status,
            message=message, stats=stats)

    def to_xarray(self):
        """The signals as an :class:`xarray.Dataset` over the coordinate ``t``.

        ``ds['t']`` is the time coordinate, every other signal a float64 data variable along
        ``t``; each has ``attrs['units']``. ``ds.attrs`` holds the run metadata as netCDF
        can store it: ``format`` (``'ehss-result'``), ``version``, ``status``, ``message``,
        ``seed`` (left out when None), and ``config`` and ``stats`` as JSON strings
        (``json.loads(ds.attrs['config'])``). :meth:`from_xarray` is the inverse (``t``
        first, then the data variables). Needs xarray (``pip install ehss[frames]``).
        """
        return result_format("xarray").write(self)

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
        return result_format("xarray").read(cls, ds)

    # ------------------------------------------------------------------ files
    def save(self, path: str | os.PathLike, format: str | None = None) -> Path:
        """Write the result to ``path`` and return it as a :class:`~pathlib.Path`.

        The format comes from ``format`` (``'npz'``, ``'csv'``, ``'parquet'``, ``'mat'``) or
        else from the suffix (:func:`ehss.simulation.result_io.file_format`). Missing parent
        directories are created. The file is written under a temporary name and moved into
        place, so a failed save never leaves a truncated file (nor destroys an existing one).
        A CSV result is two files, ``path`` and its sidecar
        :func:`~ehss.simulation.result_io.csv_sidecar` (``path`` + ``.json``): both are
        written under temporary names, then the data file is moved into place first and the
        sidecar last (:mod:`ehss.simulation.result_io` says why); the returned path is the
        data file's.

        Raises
        ------
        ConfigError
            For an unknown or missing suffix/format.
        """
        path = Path(path)
        file_format(format, path).write(self, path)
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
        fmt = file_format(format, path)
        if not path.is_file():
            raise FileNotFoundError(f"no result file {str(path)!r}")
        try:
            return fmt.read(cls, path)
        except EhssError:
            raise
        except Exception as exc:  # a foreign or damaged file: say so, keep the cause
            raise IntegrityError(
                f"{str(path)!r} could not be read as an ehss .{fmt.name} result: "
                f"{type(exc).__name__}: {exc}", path=str(path)
            ) from exc

    # ------------------------------------------------------------------ analysis
    def metrics(self, window: Any = None, kb: float | None = None) -> dict:
        """Tracking metrics of ``y`` against ``y_d`` (see :func:`ehss.metrics.compute_metrics`).

        ``kb`` [m] defaults to ``config['controller']['kb']`` when present. The value is a
        :class:`~ehss.metrics.display.Metrics`, a plain ``dict`` that Jupyter shows as a table.
        """
        from ehss.metrics import compute_metrics
        from ehss.metrics.display import Metrics

        if kb is None:
            kb = bound_of(self.config)
        return Metrics(compute_metrics(self["t"], self["y"], self["y_d"], kb=kb, window=window))

    def plot(self, kind: str = "overview", path: str | os.PathLike | None = None, **kw: Any):
        """Draw plot kind ``kind`` of the registry :mod:`ehss.reports.plot_kinds`; returns a
        matplotlib Figure (headless).

        The built-in kinds are ``'overview'``, ``'tracking'``, ``'error'``,
        ``'tracking_and_error'`` and ``'estimates'`` (:mod:`ehss.reports.plots`);
        :func:`ehss.reports.plot_kinds.register_plot_kind` adds others. ``path`` saves the
        figure (``.png``, ``.svg``, or no suffix for both).
        """
        # the registry is looked up when a figure is drawn: ehss.simulation stays below
        # ehss.reports and never imports matplotlib (tests/test_layering.py, ALLOWED)
        from ehss.reports.plot_kinds import plot_kind

        return plot_kind(kind)(self, path=path, **kw)


def load_result(path: str | os.PathLike, format: str | None = None, *,
                partial: bool = False) -> Result:
    """Read a result written by :meth:`Result.save` (as :meth:`Result.load`), checked against
    the run folder it lies in.

    A result inside an ehss run folder (``ehss simulate``/``compare``/``reproduce``: the
    folder itself, or up to two levels above, holds ``manifest.json`` or the journal of an
    unfinished run) is checked against the size and SHA-256 the folder recorded for it: a
    file that changed since, or that the journal does not record as written whole, is refused
    with an :class:`~ehss.errors.IntegrityError`, unless ``partial=True``: then it is read
    with an :class:`~ehss.errors.IncompleteWarning` and its ``message`` says what did not
    match. A file that cannot be read is always an EhssError (never a raw numpy, zipfile or
    pyarrow exception). A result saved elsewhere is read as it is."""
    problem = _folder_check(Path(path))
    if problem is not None and not partial:
        raise IntegrityError(f"{problem}; load_result(..., partial=True) reads it anyway",
                             path=str(path))
    res = Result.load(path, format=format)
    if problem is not None:
        import dataclasses
        import warnings

        from ehss.errors import IncompleteWarning

        warnings.warn(problem, IncompleteWarning, stacklevel=2)
        res = dataclasses.replace(res, message=(res.message + " " if res.message else "")
                                  + f"[not verified: {problem}]")
    return res


def _folder_check(path: Path) -> str | None:
    """What is wrong with ``path`` as its run folder recorded it (None: it verifies, or it is
    in no run folder)."""
    import json

    from ehss.outputs import JOURNAL, MANIFEST, sha256_file

    if not path.is_file():
        return None  # Result.load says so
    here = path.resolve()
    for folder in list(here.parents)[:3]:
        journal, manifest = folder / JOURNAL, folder / MANIFEST
        if not (journal.is_file() or manifest.is_file()):
            continue
        doc_path = journal if journal.is_file() else manifest
        try:
            doc = json.loads(doc_path.read_text(encoding="utf-8"))
            files = doc["files"]
        except (OSError, ValueError, KeyError, TypeError):
            return f"{doc_path} is damaged: the file cannot be checked against it"
        rel = here.relative_to(folder).as_posix()
        entry = files.get(rel) if isinstance(files, dict) else None
        if entry is None:
            if rel not in files and doc_path == manifest:
                return None  # a file the run did not list (not one of its results)
            return (f"{path}: the run that wrote {folder} did not finish writing it (not "
                    f"recorded whole in {doc_path.name})")
        try:
            same = (path.stat().st_size == entry["bytes"]
                    and sha256_file(path) == entry["sha256"])
        except (KeyError, TypeError):
            return f"{doc_path} is damaged: no size or SHA-256 for {rel}"
        if not same:
            return (f"{path}: changed since the run wrote it (size or SHA-256 differ from "
                    f"{doc_path.name}): edited, cut or damaged")
        return None
    return None
