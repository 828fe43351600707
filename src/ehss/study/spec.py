"""What a study varies and how: distributions over dotted scenario paths, the design (its
draws), and the scenarios of every draw for every controller.

A study is a set of labelled base scenarios (the controllers compared; everything else
shared), a list of :class:`Parameter` s, each a distribution over one scenario field named by
its dotted path (``plant.mismatch.beta_e``, ``uncertainty.delta1[0].amplitude``), and a design
``kind``:

``montecarlo``
    ``n`` independent draws (numpy's PCG64 seeded by ``seed``).
``lhs``
    ``n`` points of a scrambled Latin hypercube (:class:`scipy.stats.qmc.LatinHypercube`).
``sobol``
    SALib's Saltelli/Sobol design (:func:`SALib.sample.sobol.sample`, first-order and total
    indices): ``n (d + 2)`` draws for ``d`` parameters, ``n`` a power of two.
``morris``
    SALib's Morris design (:func:`SALib.sample.morris.sample`): ``n`` one-at-a-time
    trajectories of ``d + 1`` draws each for ``d`` parameters, on a grid of ``morris_levels``
    levels (even, default 4). SALib's levels ``i / (p - 1)`` are taken as the quantiles
    ``(i + 1/2) / p`` of each distribution, the centres of ``p`` equal-probability bins, so an
    unbounded (normal) distribution has finite levels; the elementary effects are per unit of
    SALib's level coordinate (0 is the first level, 1 the last).
``sweep``
    The full factorial grid of every parameter's ``values`` (or ``levels`` points from
    ``low`` to ``high``).
``tune``
    No design: :mod:`ehss.study.tune` searches a controller's gains with optuna.

Every sampler draws points ``u`` in the unit cube; each parameter turns its coordinate into a
value by its inverse CDF (:meth:`Parameter.value`), so the same ``u`` gives the same values
whatever the distribution's shape. Every controller runs the same draws (and the same noise
seed per draw), so the comparison is paired.

Values are SI (the config loader converts quantities with units); ``relative = true`` makes
every number of a distribution a factor on the field's nominal value (the base scenario's).
"""

from __future__ import annotations

import copy
import dataclasses
import math
import re
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ehss.errors import ConfigError, EhssError
from ehss.simulation import Scenario

__all__ = ["DISTRIBUTIONS", "KINDS", "Parameter", "StudySpec", "get_path", "set_path",
           "split_path"]

KINDS = ("montecarlo", "lhs", "sobol", "morris", "sweep", "tune")
DISTRIBUTIONS = ("normal", "truncnormal", "uniform", "loguniform", "choice")
#: Tail probed on each side of an unbounded (normal) distribution when its range is checked:
#: the draws lie inside mean +- 6 sd with probability 1 - 2e-9.
NORMAL_PROBE_SD = 6.0
#: Unit-cube coordinates are kept inside [U_EPS, 1 - U_EPS] before an inverse CDF (a Sobol or
#: LHS point may be exactly 0).
U_EPS = 1e-12
#: Bytes a row of a study's table takes in memory beyond its 8-byte columns (the controller
#: label, pandas' index): what :meth:`StudySpec.check_size` counts per run.
TABLE_ROW_OVERHEAD = 64
#: Copies of an LHS, Sobol or Morris design's points held at once while it is drawn.
DESIGN_COPIES = 4

#: Columns of the metrics table that are not metrics (no worst case is ranked by them).
_NOT_METRICS = ("index", "name", "seed", "status", "message")

_TOKEN = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)$")


def split_path(path: str) -> list[str | int]:
    """``'uncertainty.delta1[0].amplitude'`` -> ['uncertainty', 'delta1', 0, 'amplitude']."""
    if not isinstance(path, str) or not path:
        raise ConfigError(f"parameter path must be a dotted field name, got {path!r}",
                          path="path")
    out: list[str | int] = []
    for part in path.split("."):
        m = _TOKEN.match(part)
        if not m:
            raise ConfigError(f"{path!r}: cannot read {part!r} (write fields as "
                              "'plant.params.beta_e', list items as 'delta1[0]')", path=path)
        out.append(m.group(1))
        out += [int(i) for i in re.findall(r"\[(\d+)\]", m.group(2))]
    return out


def _walk(data: Any, keys: list[str | int], path: str) -> Any:
    node = data
    done = []
    for k in keys:
        here = ".".join(str(x) for x in done) or "scenario"
        if isinstance(k, int):
            if not isinstance(node, list) or k >= len(node):
                n = len(node) if isinstance(node, list) else 0
                raise ConfigError(f"unknown path {path!r}: {here} has {n} item(s), no [{k}]",
                                  path=path)
            node = node[k]
        else:
            if node is None:
                raise ConfigError(f"unknown path {path!r}: {here} is not set in the scenario "
                                  f"(give a [{here}] table to vary its fields)", path=path)
            if not isinstance(node, dict) or k not in node:
                valid = ", ".join(sorted(node)) if isinstance(node, dict) else "none"
                raise ConfigError(f"unknown path {path!r}: {here} has no field {k!r}; valid "
                                  f"fields: {valid}", path=path)
            node = node[k]
        done.append(k)
    return node


def get_path(data: dict, path: str) -> Any:
    """The value at dotted ``path`` of a scenario mapping (``Scenario.to_dict()``)."""
    return _walk(data, split_path(path), path)


def set_path(data: dict, path: str, value: Any) -> None:
    """Set the value at dotted ``path`` of a scenario mapping in place."""
    keys = split_path(path)
    parent = _walk(data, keys[:-1], path)
    last = keys[-1]
    _walk(parent, [last], path)  # the field must exist
    parent[last] = value


@dataclass(frozen=True)
class Parameter:
    """One varied scenario field.

    Parameters
    ----------
    path : str
        Dotted path of the field in the scenario (``plant.mismatch.beta_e``).
    dist : {'normal', 'truncnormal', 'uniform', 'loguniform', 'choice'}
        Distribution (a ``sweep`` takes ``values`` and ignores it).
    mean, sd : float or None
        normal, truncnormal: mean (default: the nominal, 1 if relative) and standard deviation.
    low, high : float or None
        uniform, loguniform (low > 0), truncnormal: the bounds; sweep: the grid's ends.
    values : tuple or None
        choice: the values; sweep: the grid (instead of low/high/levels).
    weights : tuple or None
        choice: the probabilities (default equal; normalised).
    levels : int or None
        sweep: points from low to high (geometric with ``log = true``).
    log : bool
        sweep with levels: geometric spacing.
    relative : bool
        Every number above is a factor on the nominal value of the field.
    name : str
        Column name in the study table (default: the path).
    """

    path: str
    dist: str = "uniform"
    mean: float | None = None
    sd: float | None = None
    low: float | None = None
    high: float | None = None
    values: tuple | None = None
    weights: tuple | None = None
    levels: int | None = None
    log: bool = False
    relative: bool = False
    name: str = ""

    def __post_init__(self):
        split_path(self.path)
        if not self.name:
            object.__setattr__(self, "name", self.path)
        if self.values is not None:
            object.__setattr__(self, "values", tuple(self.values))
        if self.weights is not None:
            object.__setattr__(self, "weights", tuple(self.weights))

    # ------------------------------------------------------------------ checks
    def check(self, kind: str, where: str) -> None:
        """One-line ConfigErrors for a distribution that cannot be drawn from, and for any
        field given with the wrong type (even one this ``dist`` does not use)."""
        for key in ("mean", "sd", "low", "high"):
            v = getattr(self, key)
            if v is not None and (isinstance(v, bool) or not isinstance(v, int | float)
                                  or not math.isfinite(v)):
                raise ConfigError(f"{where}.{key}: expected a finite number, got {v!r}",
                                  path=f"{where}.{key}")
        if self.levels is not None and (isinstance(self.levels, bool)
                                        or not isinstance(self.levels, int)
                                        or self.levels < 1):
            raise ConfigError(f"{where}.levels: an integer >= 1 (points from low to high), "
                              f"got {self.levels!r}", path=f"{where}.levels")
        for key in ("log", "relative"):
            if not isinstance(getattr(self, key), bool):
                raise ConfigError(f"{where}.{key}: expected true or false, got "
                                  f"{getattr(self, key)!r}", path=f"{where}.{key}")
        if self.values is not None:
            for k, v in enumerate(self.values):
                scalar = isinstance(v, int | float | str) and not (
                    isinstance(v, float) and not math.isfinite(v))
                if not scalar or (self.relative and (isinstance(v, bool | str))):
                    want = ("a finite number (relative = true: a factor on the nominal)"
                            if self.relative else "a finite number, true/false or a string")
                    raise ConfigError(f"{where}.values[{k}]: expected {want}, got {v!r}",
                                      path=f"{where}.values")
        if self.weights is not None:
            for k, w in enumerate(self.weights):
                if isinstance(w, bool) or not isinstance(w, int | float):
                    raise ConfigError(f"{where}.weights[{k}]: expected a number, got {w!r}",
                                      path=f"{where}.weights")

        def num(key):
            v = getattr(self, key)
            if v is None:
                raise ConfigError(f"{where}: {self.dist} needs {key}", path=f"{where}.{key}")
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ConfigError(f"{where}.{key}: expected a finite number, got {v!r}",
                                  path=f"{where}.{key}")
            return float(v)

        if kind == "sweep":
            if self.values is not None:
                if not self.values:
                    raise ConfigError(f"{where}.values: empty", path=f"{where}.values")
                return
            lo, hi = num("low"), num("high")
            if (isinstance(self.levels, bool) or not isinstance(self.levels, int)
                    or self.levels < 1):
                raise ConfigError(f"{where}.levels: a sweep without values needs levels >= 1 "
                                  f"(points from low to high), got {self.levels!r}",
                                  path=f"{where}.levels")
            if self.log and (lo <= 0 or hi <= 0):
                raise ConfigError(f"{where}: log = true needs low, high > 0",
                                  path=f"{where}.low")
            return
        if self.dist not in DISTRIBUTIONS:
            raise ConfigError(f"{where}.dist: unknown {self.dist!r}; choose one of "
                              f"{', '.join(DISTRIBUTIONS)}", path=f"{where}.dist")
        if self.dist in ("uniform", "loguniform", "truncnormal"):
            lo, hi = num("low"), num("high")
            if not lo < hi:
                raise ConfigError(f"{where}: {self.dist} needs low < high, got low = {lo!r}, "
                                  f"high = {hi!r}", path=f"{where}.low")
            if self.dist == "loguniform" and lo <= 0:
                raise ConfigError(f"{where}.low: loguniform needs low > 0, got {lo!r}",
                                  path=f"{where}.low")
        if self.dist in ("normal", "truncnormal"):
            if self.mean is not None:
                num("mean")
            if num("sd") <= 0:
                raise ConfigError(f"{where}.sd: must be > 0, got {self.sd!r}",
                                  path=f"{where}.sd")
        if self.dist == "choice":
            if not self.values:
                raise ConfigError(f"{where}.values: choice needs a non-empty list of values",
                                  path=f"{where}.values")
            if self.weights is not None:
                w = np.asarray(self.weights, dtype=float)
                if (w.shape != (len(self.values),) or not np.all(np.isfinite(w))
                        or np.any(w < 0) or w.sum() <= 0):
                    raise ConfigError(f"{where}.weights: one non-negative weight per value, "
                                      "not all zero", path=f"{where}.weights")

    # ------------------------------------------------------------------ values
    def _scale(self, nominal: Any) -> float:
        if not self.relative:
            return 1.0
        if isinstance(nominal, bool) or not isinstance(nominal, int | float):
            raise ConfigError(f"{self.path}: relative = true needs a numeric nominal value, "
                              f"the scenario has {nominal!r}", path=self.path)
        if nominal == 0 or not math.isfinite(nominal):
            raise ConfigError(f"{self.path}: relative = true scales the nominal value, which "
                              f"is {nominal!r} in the scenario: every draw would be "
                              f"{nominal!r}; give absolute values (relative = false)",
                              path=self.path)
        return float(nominal)

    def _mean(self, nominal: Any) -> float:
        if self.mean is not None:
            return float(self.mean)
        if self.relative:
            return 1.0
        if isinstance(nominal, bool) or not isinstance(nominal, int | float):
            raise ConfigError(f"{self.path}: give mean (the nominal is {nominal!r})",
                              path=self.path)
        return float(nominal)

    def grid(self, nominal: Any) -> list:
        """The sweep's values (SI; relative ones times the nominal)."""
        s = self._scale(nominal)
        if self.values is not None:
            return [v * s if self.relative else v for v in self.values]
        space = np.geomspace if self.log else np.linspace
        return [float(v) * s for v in space(self.low, self.high, self.levels)]

    def value(self, u: np.ndarray, nominal: Any) -> np.ndarray | list:
        """Values at unit-cube coordinates ``u`` (the inverse CDF), SI."""
        from scipy import stats

        s = self._scale(nominal)
        u = np.clip(np.asarray(u, dtype=float), U_EPS, 1.0 - U_EPS)
        d = self.dist
        if d == "uniform":
            x = self.low + u * (self.high - self.low)
        elif d == "loguniform":
            x = np.exp(np.log(self.low) + u * (np.log(self.high) - np.log(self.low)))
        elif d == "normal":
            x = stats.norm.ppf(u, loc=self._mean(nominal), scale=self.sd)
        elif d == "truncnormal":
            m = self._mean(nominal)
            a, b = (self.low - m) / self.sd, (self.high - m) / self.sd
            x = stats.truncnorm.ppf(u, a, b, loc=m, scale=self.sd)
        else:  # choice
            w = (np.ones(len(self.values)) if self.weights is None
                 else np.asarray(self.weights, dtype=float))
            cum = np.cumsum(w / w.sum())
            idx = np.minimum(np.searchsorted(cum, u, side="right"), len(self.values) - 1)
            return [self.values[i] * s if self.relative else self.values[i] for i in idx]
        return x * s

    def support(self, nominal: Any) -> list:
        """The values whose validity bounds every draw: the ends of a bounded distribution,
        mean +- :data:`NORMAL_PROBE_SD` sd of a normal, every value of a choice or sweep."""
        s = self._scale(nominal)
        if self.dist == "choice" and self.values is not None:
            return [v * s if self.relative else v for v in self.values]
        if self.dist == "normal":
            m = self._mean(nominal)
            return [(m - NORMAL_PROBE_SD * self.sd) * s, (m + NORMAL_PROBE_SD * self.sd) * s]
        return [self.low * s, self.high * s]

    def describe(self) -> str:
        rel = " x nominal" if self.relative else ""
        if self.dist == "normal":
            return f"normal(mean={self.mean if self.mean is not None else 'nominal'}, " \
                   f"sd={self.sd}){rel}"
        if self.dist == "truncnormal":
            return (f"truncnormal(mean={self.mean if self.mean is not None else 'nominal'}, "
                    f"sd={self.sd}, [{self.low}, {self.high}]){rel}")
        if self.dist == "choice":
            return f"choice({list(self.values)}){rel}"
        return f"{self.dist}[{self.low}, {self.high}]{rel}"


def _plain(v: Any) -> Any:
    if isinstance(v, np.generic):
        return v.item()
    return v


@dataclass(frozen=True)
class StudySpec:
    """A whole study: base scenarios per controller label, parameters, design, run options.

    ``scenarios`` maps each controller label to its base scenario (``Scenario.to_dict()``
    form, SI), in the order the table lists them. ``window`` is the metrics window [s]
    (``None``: the whole run). ``chunk_draws`` draws (times every controller) make one chunk,
    the unit of writing, resuming and distributing. ``worst`` worst runs per controller are
    written as scenario files. ``tune`` holds the tuning options (:mod:`ehss.study.tune`).

    Parameters
    ----------
    kind : {'montecarlo', 'lhs', 'sobol', 'morris', 'sweep', 'tune'}
        The design: random draws, a Latin hypercube, Saltelli's design for Sobol indices,
        Morris trajectories, a full grid, or a tuning of gains.
    scenarios : dict
        Controller label -> base scenario (above).
    parameters : tuple of Parameter
        The varied fields.
    n : int
        Draws (sobol: a power of two, n (d + 2) draws; morris: trajectories of d + 1 draws;
        sweep: the grid; tune: the scenario set's draws).
    seed : int
        Seed of the design and of every run's noise.
    window : tuple of float or None
        Metrics window [t0, t1] [s].
    chunk_draws : int
        Draws per chunk (times every controller).
    worst : int
        Worst runs per controller written as scenario files.
    worst_metric : str
        The metric column that ranks the worst runs (``pe``, ``rmse``, ``max_abs_z1``, ...).
    heatmap : tuple of str or None
        The two parameters (by name) of the robustness map in the report.
    morris_levels : int
        Morris: the grid's levels (even).
    tune : dict
        The tuning options (:mod:`ehss.study.tune`).
    name : str
        The study's name (default: the study file's stem).
    """

    kind: str
    scenarios: dict[str, dict]
    parameters: tuple[Parameter, ...] = ()
    n: int = 0
    seed: int = 0
    window: tuple[float, float] | None = None
    chunk_draws: int = 32
    worst: int = 3
    worst_metric: str = "pe"
    heatmap: tuple[str, str] | None = None
    morris_levels: int = 4
    tune: dict = field(default_factory=dict)
    name: str = "study"

    # ------------------------------------------------------------------ (de)serialising
    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["parameters"] = [
            {k: (list(v) if isinstance(v, tuple) else v) for k, v in p.items()}
            for p in d["parameters"]
        ]
        d["window"] = list(self.window) if self.window is not None else None
        d["heatmap"] = list(self.heatmap) if self.heatmap is not None else None
        return d

    @classmethod
    def from_dict(cls, d: dict) -> StudySpec:
        d = dict(d)
        d["parameters"] = tuple(Parameter(**p) for p in d.get("parameters", ()))
        if d.get("window") is not None:
            d["window"] = tuple(d["window"])
        if d.get("heatmap") is not None:
            d["heatmap"] = tuple(d["heatmap"])
        return cls(**d)

    @property
    def labels(self) -> tuple[str, ...]:
        return tuple(self.scenarios)

    # ------------------------------------------------------------------ validation
    def nominal(self, p: Parameter, label: str | None = None) -> Any:
        label = label or self.labels[0]
        return get_path(self.scenarios[label], p.path)

    def check(self) -> None:
        """Refuse, before anything runs, a spec that cannot run: an unknown kind, N < 1, an
        unknown path, a distribution that cannot be drawn from or whose range leaves the
        field's valid range (checked by building the scenario at the distribution's bounds,
        :meth:`Parameter.support`, with every controller). One-line ConfigErrors."""
        if self.kind not in KINDS:
            raise ConfigError(f"study.kind: unknown {self.kind!r}; choose one of "
                              f"{', '.join(KINDS)}", path="study.kind")
        if not self.scenarios:
            raise ConfigError("study.controllers: no controller to run", path="study.controllers")
        if self.kind != "sweep":
            if isinstance(self.n, bool) or not isinstance(self.n, int) or self.n < 1:
                raise ConfigError(f"study.n: the number of draws must be an integer >= 1, got "
                                  f"{self.n!r}", path="study.n")
        if self.kind == "sobol" and self.n & (self.n - 1):
            raise ConfigError(f"study.n: a Sobol design needs a power of two, got {self.n} "
                              f"(e.g. {1 << max(0, self.n.bit_length() - 1)})", path="study.n")
        if self.kind == "morris" and (isinstance(self.morris_levels, bool)
                                      or not isinstance(self.morris_levels, int)
                                      or self.morris_levels < 2 or self.morris_levels % 2):
            raise ConfigError(f"study.morris_levels: an even integer >= 2, got "
                              f"{self.morris_levels!r}", path="study.morris_levels")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f"study.seed: a non-negative integer, got {self.seed!r}",
                              path="study.seed")
        if (isinstance(self.chunk_draws, bool) or not isinstance(self.chunk_draws, int)
                or self.chunk_draws < 1):
            raise ConfigError(f"study.chunk_draws: an integer >= 1, got {self.chunk_draws!r}",
                              path="study.chunk_draws")
        if isinstance(self.worst, bool) or not isinstance(self.worst, int) or self.worst < 0:
            raise ConfigError(f"study.worst: the number of worst runs per controller to write "
                              f"as scenario files, an integer >= 0, got {self.worst!r}",
                              path="study.worst")
        from ehss.simulation.batch_store import METRIC_COLUMNS

        if not isinstance(self.worst_metric, str) or self.worst_metric not in METRIC_COLUMNS \
                or self.worst_metric in _NOT_METRICS:
            raise ConfigError(f"study.worst_metric: unknown {self.worst_metric!r}; choose a "
                              "metric column such as pe, rmse, max_abs_z1",
                              path="study.worst_metric")
        if not isinstance(self.name, str) or not self.name.strip():
            raise ConfigError(f"study.name: a non-empty string, got {self.name!r}",
                              path="study.name")
        if not isinstance(self.tune, dict):
            raise ConfigError(f"study.tune: expected a table, got {self.tune!r}",
                              path="study.tune")
        if self.tune and self.kind != "tune":
            raise ConfigError(f"study.tune: applies only with kind = 'tune' (this study is "
                              f"{self.kind!r}); remove the [study.tune] table",
                              path="study.tune")
        for label, base in self.scenarios.items():
            if self.window is not None:
                sim = base.get("sim", {})
                t0 = float(sim.get("t0", 0.0))
                t1 = t0 + float(sim.get("duration", 0.0))
                if self.window[1] < t0 or self.window[0] > t1:
                    raise ConfigError(
                        f"study.metrics.window: {list(self.window)} does not overlap the run of "
                        f"{label} (t = [{t0}, {t1}] s); set [study.metrics] window inside it",
                        path="study.metrics.window")
        if self.kind != "tune" and not self.parameters:
            raise ConfigError("study.parameters: a study varies at least one parameter; add "
                              "[[study.parameters]] tables", path="study.parameters")
        names = [p.name for p in self.parameters]
        dup = sorted({x for x in names if isinstance(x, str) and names.count(x) > 1})
        if dup:
            raise ConfigError(f"study.parameters: {dup[0]!r} is varied twice",
                              path="study.parameters")
        # One parameter per field: two distributions on one path would both be columns of
        # the table while only the last is applied (the table would lie), and no rule to
        # combine them (sum, product, override) is obvious enough to apply silently.
        seen: dict[tuple, tuple[int, Parameter]] = {}
        for i, p in enumerate(self.parameters):
            key = tuple(split_path(p.path))
            if key in seen:
                j, q = seen[key]
                raise ConfigError(
                    f"study.parameters[{i}] ({p.name}): {p.path} is varied twice (also by "
                    f"study.parameters[{j}], {q.name}); only one value can be applied to a "
                    "field: remove one of them or merge them into one distribution",
                    path=f"study.parameters[{i}].path")
            seen[key] = (i, p)
        for i, p in enumerate(self.parameters):
            where = f"study.parameters[{i}] ({p.path})"
            p.check(self.kind, where)
            for label, base in self.scenarios.items():
                nominal = get_path(base, p.path)
                values = p.grid(nominal) if self.kind == "sweep" else p.support(nominal)
                for v in values:
                    d = copy.deepcopy(base)
                    set_path(d, p.path, _plain(v))
                    try:
                        Scenario.from_dict(d, path="scenario")
                    except EhssError as exc:
                        what = ("value" if self.kind == "sweep" or p.dist == "choice"
                                else "range")
                        raise ConfigError(
                            f"{where}: {p.describe()} reaches {v!r}, outside the valid "
                            f"{what} of {p.path} (controller {label}): {exc}",
                            path=p.path) from None
        if self.heatmap is not None:
            if (not isinstance(self.heatmap, tuple | list) or len(self.heatmap) != 2
                    or any(not isinstance(h, str) or h not in names for h in self.heatmap)
                    or self.heatmap[0] == self.heatmap[1]):
                raise ConfigError(f"study.heatmap: two varied parameters' names, got "
                                  f"{self.heatmap!r}; varied: {', '.join(names)}",
                                  path="study.heatmap")

    # ------------------------------------------------------------------ the design
    def unit_design(self) -> np.ndarray:
        """The draws as unit-cube points, shape (n_draws, d) (not for sweeps)."""
        d = len(self.parameters)
        if self.kind == "montecarlo":
            return np.random.default_rng(self.seed).random((self.n, d))
        if self.kind == "lhs":
            from scipy.stats import qmc

            return qmc.LatinHypercube(d, seed=np.random.default_rng(self.seed)).random(self.n)
        if self.kind == "sobol":
            from SALib.sample import sobol

            return sobol.sample(self.salib_problem(unit=True), self.n,
                                calc_second_order=False, scramble=True, seed=self.seed)
        if self.kind == "morris":
            p = self.morris_levels
            return (self.morris_grid() * (p - 1) + 0.5) / p
        raise EhssError(f"a {self.kind} study has no unit-cube design")

    def morris_grid(self) -> np.ndarray:
        """SALib's Morris trajectories on its level grid {0, 1/(p-1), ..., 1}, shape
        (n (d + 1), d): what :func:`SALib.analyze.morris.analyze` takes as ``X``."""
        from SALib.sample import morris

        return morris.sample(self.salib_problem(unit=True), self.n,
                             num_levels=self.morris_levels, seed=self.seed)

    def salib_problem(self, unit: bool = False) -> dict:
        return {"num_vars": len(self.parameters), "names": [p.name for p in self.parameters],
                "bounds": [[0.0, 1.0]] * len(self.parameters)}

    def design(self) -> tuple[dict[str, list], np.ndarray]:
        """(columns, seeds): the value of every parameter at every draw (SI, one list per
        parameter name) and each draw's noise seed (shared by all controllers). The whole
        design at once: :meth:`design_chunks` streams it (what a study runs)."""
        cols: dict[str, list] = {p.name: [] for p in self.parameters}
        seeds = []
        for _first, c, s in self.design_chunks(max(1, self.draws())):
            for k, v in c.items():
                cols[k] += v
            seeds.append(s)
        return cols, (np.concatenate(seeds) if seeds else np.zeros(0, dtype=np.int64))

    def design_chunks(self, chunk_draws: int | None = None):
        """The design streamed: ``(first, columns, seeds)`` for draws ``first .. first + k -
        1``, ``chunk_draws`` (default the spec's) at a time, in order; the concatenation is
        :meth:`design`, bit for bit, whatever the chunking. A Monte Carlo design and a sweep
        are drawn chunk by chunk (memory does not grow with ``n``); an LHS, Sobol or Morris
        design is one whole set of points (``n x d`` floats, counted by :meth:`check_size`)
        whose values are made chunk by chunk."""
        k = int(chunk_draws or self.chunk_draws)
        n = self.draws()
        d = len(self.parameters)
        seed_rng = np.random.default_rng([self.seed, 1])
        nominals = [self.nominal(p) for p in self.parameters]
        if self.kind == "sweep":
            grids = [p.grid(nom) for p, nom in zip(self.parameters, nominals, strict=True)]
            sizes = [len(g) for g in grids]
        elif self.kind == "montecarlo":
            rng = np.random.default_rng(self.seed)
        else:
            U = self.unit_design()
        for a in range(0, n, k):
            b = min(n, a + k)
            if self.kind == "sweep":  # itertools.product order: the last varies fastest
                idx = np.arange(a, b, dtype=np.int64)
                digits = []
                for size in reversed(sizes):
                    digits.append(idx % size)
                    idx = idx // size
                digits.reverse()
                cols = {p.name: [_plain(grids[i][j]) for j in digits[i]]
                        for i, p in enumerate(self.parameters)}
            else:
                u = rng.random((b - a, d)) if self.kind == "montecarlo" else U[a:b]
                cols = {p.name: [_plain(v) for v in p.value(u[:, i], nominals[i])]
                        for i, p in enumerate(self.parameters)}
            seeds = seed_rng.integers(0, 2**31 - 1, size=b - a)
            yield a, cols, seeds

    def draws(self) -> int:
        if self.kind == "sweep":
            return math.prod(len(p.values) if p.values is not None else int(p.levels)
                             for p in self.parameters)
        if self.kind == "sobol":
            return self.n * (len(self.parameters) + 2)
        if self.kind == "morris":
            return self.n * (len(self.parameters) + 1)
        return self.n

    def check_size(self, *, threads: int | None = None, shard: tuple[int, int] | None = None,
                   max_run_seconds: float | None = None,
                   max_bytes: float | None = None) -> dict:
        """Refuse, before the design is built, a study larger than ``simulate`` allows: every
        run is checked as ``simulate`` checks it (its log within ``EHSS_MAX_LOG_BYTES``, its
        estimated time within ``EHSS_MAX_RUN_SECONDS``,
        :func:`~ehss.simulation.simulator.check_log_size`,
        :func:`~ehss.simulation.simulator.check_run_time`); then the whole study (this
        shard's share) is estimated at
        :data:`~ehss.simulation.simulator.STEP_SECONDS_ESTIMATE` a step on ``threads`` cores
        (default numba's) against the same run-time limit, and what it holds in memory (the
        table the report and worst cases read, a row per run; an LHS, Sobol or Morris design's
        points) against the same memory limit. The environment variables (or the arguments)
        raise the limits. Returns the estimates (``runs``, ``seconds``, ``bytes``); raises a
        one-line ParameterError (exit 2)."""
        from ehss.errors import ParameterError
        from ehss.simulation.simulator import (
            STEP_SECONDS_ESTIMATE,
            check_log_size,
            check_run_time,
            log_byte_limit,
            run_seconds_limit,
        )

        byte_limit = log_byte_limit(max_bytes)
        time_limit = run_seconds_limit(max_run_seconds)
        steps = 0
        for label, base in self.scenarios.items():
            sc = Scenario.from_dict(base, path="scenario")
            try:
                check_log_size(sc, byte_limit)
                check_run_time(sc, time_limit)
            except ParameterError as exc:
                raise ParameterError(f"study: controller {label}: each run: {exc}",
                                     field=exc.field, value=exc.value) from None
            steps += sc.sim.steps
        draws = self.draws()
        if shard is not None:
            draws = -(-draws // int(shard[1]))
        if threads is None:
            import numba

            threads = numba.get_num_threads()
        threads = max(1, int(threads))
        runs = draws * len(self.scenarios)
        seconds = draws * steps * STEP_SECONDS_ESTIMATE / threads
        where = f"{draws} draws x {len(self.scenarios)} controller(s) = {runs} runs"
        if seconds > time_limit:
            raise ParameterError(
                f"study: {where} would take about {seconds / 3600:.3g} h ({steps} steps a draw "
                f"at ~{STEP_SECONDS_ESTIMATE * 1e9:.0f} ns each on {threads} thread(s)) against "
                f"a limit of {time_limit / 3600:.3g} h: lower study.n (-n), shorten the runs "
                "(--duration), split the study (--shard K/N, --dask) or raise the limit "
                "(EHSS_MAX_RUN_SECONDS)", field="study.n", value=self.n)
        from ehss.simulation.batch_store import METRIC_COLUMNS

        # the columns of ehss.study.run.study_columns: run, draw, controller, seed, the
        # parameters, the metrics (less index, name, seed) and kb_held
        ncols = 4 + len(self.parameters) + len(METRIC_COLUMNS) - 3 + 1
        table = runs * (8 * ncols + TABLE_ROW_OVERHEAD)
        points = (draws * len(self.parameters) * 8 * DESIGN_COPIES
                  if self.kind in ("lhs", "sobol", "morris") else 0)
        if self.kind == "sweep":  # each grid, as a list of Python floats
            points = 40 * sum(len(p.values) if p.values is not None else int(p.levels)
                              for p in self.parameters)
        need = table + points
        if need > byte_limit:
            what = f"its table of {runs} rows (read whole by the report and worst cases)"
            if points:
                what += f" and its {self.kind} design's {draws} x {len(self.parameters)} points"
            raise ParameterError(
                f"study: {where} would hold about {need / 2**30:.3g} GiB in memory ({what}) "
                f"against a limit of {byte_limit / 2**30:.3g} GiB: lower study.n (-n), split "
                "the study (--shard K/N) or raise the limit (EHSS_MAX_LOG_BYTES)",
                field="study.n", value=self.n)
        return {"runs": runs, "seconds": seconds, "bytes": need}

    def scenario_dict(self, label: str, values: dict[str, Any], seed: int) -> dict:
        """The scenario mapping of controller ``label`` at one draw."""
        d = copy.deepcopy(self.scenarios[label])
        for p in self.parameters:
            set_path(d, p.path, _plain(values[p.name]))
        d["seed"] = int(seed)
        d["name"] = label
        return d

    def scenario(self, label: str, values: dict[str, Any], seed: int) -> Scenario:
        return Scenario.from_dict(self.scenario_dict(label, values, seed), path="scenario")
