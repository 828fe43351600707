"""Reproduce the paper's simulation study (Sect. 4): the four controllers under one set of
conditions, Tables 2-3 next to the published values, Figs 3-7 and a report.

Usage (the same as ``ehss reproduce --out results/paper``; ``tests/test_reproduce.py`` runs
it)::

    from ehss.paper.reproduce import ReproduceSettings, format_tables, reproduce

    rep = reproduce(ReproduceSettings(), "results/paper")   # sensitivity='quick' by default
    print(format_tables(rep))                               # Tables 2-3: ours, paper, ratio

What the paper does not state, and what this module chooses by default (the study of the
unstated choices, :mod:`ehss.paper.unstated_choices`, measures the effect of each alternative
and the report shows it):

========================  ==================================================================
integration               RK4 at ``dt = 1e-6`` s, the law at every stage (one continuous ODE,
                          a Simulink ode4 model of continuous blocks)
virtual-control rates     ``derivative='simulink'`` for every controller: the backward
                          difference of alpha_1, alpha_2 at every RK4 stage (chained Simulink
                          Derivative blocks), ehss's 'numeric' mode before issue 12, kept so
                          the published numbers do not change; its alpha_2-dot carries a
                          bias alpha_1-ddot/(3 theta_1) that does not shrink with dt (use
                          ``'numeric'``, O(dt), or ``'analytic'`` for the derivative the
                          proof of (31), (49) differentiates)
signals fed               the true states x_1, x_2, x_3 to every law; the ESMO-based laws also
                          get Delta_hat_1, Delta_hat_2 (Sect. 4 iii-iv)
initial state             plant at rest on the reference, x = [y_d(0), 0, 0]; observer at
                          x_hat = [x_1(0), 0, 0, 0, 0]
run and metric window     5 s simulated, metrics on the last 2 s, [3, 5] s
samples                   logged at 1 kHz, so the window holds n = 2001 samples
valve                     off: Q_L is the plant input, as in the paper's simulation study
converged rows            each row also by the stiff integrator at rtol 1e-9
                          (:func:`converged_settings`), printed beside it with the difference
                          RK4 - converged: the study states its own discretisation error
========================  ==================================================================

Why these: every published row has PE = sqrt(2) RMSE and kurtosis 1.5 (a pure sinusoid: no
start-up transient in the scored record) and CI half-widths that imply n ~ 2000 samples for the
published sample standard deviations (see :func:`ehss.paper.unstated_choices.paper_consistency`).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ehss._version import __version__
from ehss.errors import ConfigError, ParameterError
from ehss.metrics import METRIC_KEYS
from ehss.paper import unstated_choices as sens
from ehss.paper import warmup
from ehss.paper.reproduction_report import write_report
from ehss.paper.runs import Run, RunStore, ratio, run_controller, run_from_file, score
from ehss.paper.scenarios import (
    CONTROLLER_TYPES,
    CONTROLLERS,
    KEY_LABELS,
    PAPER_KB_HELD,
    PAPER_TABLES,
    TABLE2_KEYS,
    TABLE3_KEYS,
    check_fields,
    paper_setup,
)
from ehss.reports.tables import fmt, json_num, text_table, write_csv, write_json
from ehss.signals import Signal, Sine
from ehss.simulation import InitialState, Scenario, SimSettings
from ehss.simulation.result import FORMATS, csv_sidecar

__all__ = [
    "DERIVATIVE_MODES",
    "FIGURE_NUMBERS",
    "INITIAL_MODES",
    "TABLE2_KEYS",
    "TABLE3_KEYS",
    "CONVERGED_RTOL",
    "Converged",
    "Reproduction",
    "ReproduceSettings",
    "converged_settings",
    "format_tables",
    "parse_derivative",
    "reproduce",
    "trajectory_initial_state",
]

#: The paper's figure of each controller's tracking performance (simulation study).
FIGURE_NUMBERS: dict[str, int] = {"BC": 3, "OCNCS": 4, "ESMO-RABC": 5, "ESMO-OCNCS": 6}
DERIVATIVE_MODES: tuple[str, ...] = ("analytic", "numeric", "filter", "simulink")
#: The reproduction's derivative mode (the chained Simulink Derivative blocks; see above).
DEFAULT_DERIVATIVE = "simulink"
#: ``'rest'``: x = [y_d(0), 0, 0]; ``'trajectory'``: on the reference trajectory (no transient).
INITIAL_MODES: tuple[str, ...] = ("rest", "trajectory")
DEFAULT_WINDOW_LENGTH = 2.0  # [s]: the last 2 s of the run are scored (n ~ 2000 at 1 kHz)
#: Relative tolerance of the converged continuous-time rows (Radau IIA, per-state absolute
#: tolerances from ``ehss.simulation.radau.default_atol``). At 1e-8 the integrator already
#: meets 1e-10 m on x_1 against scipy's Radau at 1e-10 (``benchmarks/bench_stiff.py``); 1e-9
#: leaves a factor of ten (the Tables 2-3 metrics of the four laws agree to 6 digits between
#: 1e-8, 1e-9 and 1e-10).
CONVERGED_RTOL = 1e-9
# the signals each law is given, per ``feed`` option, for the assumptions record
_FEED_TEXT = {
    "true": "true states x1, x2, x3",
    "observer": "ESMO estimates x_hat1, x_hat2, x_hat3",
    "measured": "measured x1, p_L and the differentiated x1",
}


def parse_derivative(text: str | Mapping[str, str]) -> str | dict[str, str]:
    """``'numeric'`` (every controller) or ``'BC=numeric,ESMO-OCNCS=analytic'`` (per controller,
    the others keep the default) into the form :class:`ReproduceSettings` takes."""
    if isinstance(text, Mapping):
        out = dict(text)
    elif "=" not in text:
        if text not in DERIVATIVE_MODES:
            raise ConfigError(
                f"derivative: unknown mode {text!r}; choose one of {', '.join(DERIVATIVE_MODES)}"
                " or give NAME=MODE pairs (e.g. BC=numeric,ESMO-OCNCS=analytic)",
                path="derivative",
            )
        return text
    else:
        out = {}
        for part in text.split(","):
            name, _, mode = part.partition("=")
            out[name.strip()] = mode.strip()
    for name, mode in out.items():
        if name not in CONTROLLERS:
            raise ConfigError(
                f"derivative: unknown controller {name!r}; choose from {', '.join(CONTROLLERS)}",
                path="derivative",
            )
        if mode not in DERIVATIVE_MODES:
            raise ConfigError(
                f"derivative: unknown mode {mode!r} for {name}; choose one of "
                f"{', '.join(DERIVATIVE_MODES)}",
                path="derivative",
            )
    return out


@dataclass(frozen=True)
class ReproduceSettings:
    """The conditions of one reproduction of Sect. 4 (defaults: see the module docstring).

    Parameters
    ----------
    controllers : sequence of str
        Subset of :data:`~ehss.paper.scenarios.CONTROLLERS`, run in this order.
    duration : float
        Simulated time per run [s].
    dt : float
        RK4 step [s].
    log_rate : float
        Logging rate [Hz]; sets the number of samples in the metric window.
    window : (float, float) or None
        Metric window [s]; ``None`` scores the last 2 s of the run (the whole run if shorter).
    derivative : str or mapping
        Virtual-control derivative mode for every controller, or per controller (missing ones
        use ``'simulink'``).
    initial : {'rest', 'trajectory'}
        Plant at rest on the reference, or on the reference trajectory
        (:func:`trajectory_initial_state`).
    result_format : {'npz', 'csv', 'parquet', 'mat'}
        File format of each run's saved :class:`~ehss.simulation.result.Result`.
    mode, Ts : str, float or None
        Simulator mode ('continuous' or 'sampled') and control period [s] (sensitivity only).
    delta2_sign : {1, -1}
        +1: Delta_2 enters x_3-dot with + as in (9), (47) (default); -1: with - as printed
        in the brace of (5).
    valve : bool
        Put the servo valve (3)-(4) between the law's Q_L and the plant.
    method, rtol : str, float
        The integrator of continuous mode, 'rk4' (default: the paper's fixed-step study) or
        'radau' (the adaptive stiff integrator at relative tolerance ``rtol``; it needs a
        derivative mode other than 'numeric' and 'simulink'), see
        :class:`~ehss.simulation.scenario.SimSettings`.
    converged : bool
        Also run each controller's continuous-time closed loop to convergence
        (:func:`converged_settings`: Radau IIA at :data:`CONVERGED_RTOL`, exact derivatives)
        and report its metrics beside the fixed-step RK4 rows, with the difference (issue 12).
        Applies to the default study (mode 'continuous', method 'rk4').
    overrides : mapping of str to mapping
        Controller fields replaced per controller name (``{'BC': {'k1': 130.0}}``) or for all
        (key ``'*'``); e.g. ``feed``, ``signs``, ``estimate_rate``, gains. A name that is not a
        controller, or a field the controller does not have, raises
        :class:`~ehss.errors.ConfigError` naming the valid ones.
    """

    controllers: tuple[str, ...] = CONTROLLERS
    duration: float = 5.0
    dt: float = 1e-6
    log_rate: float = 1000.0
    window: tuple[float, float] | None = None
    derivative: str | Mapping[str, str] = DEFAULT_DERIVATIVE
    initial: str = "rest"
    result_format: str = "npz"
    mode: str = "continuous"
    Ts: float | None = None
    delta2_sign: int = 1
    valve: bool = False
    method: str = "rk4"
    rtol: float = 1e-8
    converged: bool = True
    overrides: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)

    def __post_init__(self):
        ctrls = tuple(self.controllers)
        if not ctrls:
            raise ConfigError("controllers: choose at least one", path="controllers")
        for name in ctrls:
            if name not in CONTROLLERS:
                raise ConfigError(
                    f"controllers: unknown {name!r}; choose from {', '.join(CONTROLLERS)}",
                    path="controllers",
                )
        if len(set(ctrls)) != len(ctrls):
            raise ConfigError("controllers: each controller may appear once", path="controllers")
        object.__setattr__(self, "controllers", ctrls)
        object.__setattr__(self, "derivative", parse_derivative(self.derivative))
        if self.initial not in INITIAL_MODES:
            raise ConfigError(
                f"initial: choose one of {', '.join(INITIAL_MODES)}, got {self.initial!r}",
                path="initial",
            )
        if self.result_format not in FORMATS:
            raise ConfigError(
                f"format: choose one of {', '.join(FORMATS)}, got {self.result_format!r}",
                path="format",
            )
        if self.delta2_sign not in (1, -1):
            raise ConfigError("delta2_sign must be +1 or -1", path="delta2_sign")
        for name, value in (("duration", self.duration), ("dt", self.dt),
                            ("log_rate", self.log_rate)):
            if not isinstance(value, int | float) or not math.isfinite(value) or value <= 0:
                raise ConfigError(f"{name} must be a positive number, got {value!r}", path=name)
        if self.window is not None:
            w = tuple(float(v) for v in self.window)
            if len(w) != 2 or not all(math.isfinite(v) for v in w) or w[0] >= w[1]:
                raise ConfigError(
                    f"window must be two times t0 < t1 [s], got {self.window!r}", path="window"
                )
            if w[0] >= self.duration:
                raise ConfigError(
                    f"window starts at {w[0]:g} s, after the run ends ({self.duration:g} s); "
                    "lengthen the run (--duration) or move the window",
                    path="window",
                )
            object.__setattr__(self, "window", w)
        # a copy of the override tables, so that the caller's dicts can change afterwards
        overrides = {k: dict(v) for k, v in dict(self.overrides).items()}
        for key in overrides:
            if key != "*" and key not in CONTROLLERS:
                raise ConfigError(
                    f"overrides.{key}: unknown controller; choose '*' (all) or one of "
                    f"{', '.join(CONTROLLERS)}",
                    path=f"overrides.{key}",
                )
            for name in ctrls if key == "*" else (key,):
                check_fields(CONTROLLER_TYPES[name], overrides[key], f"overrides.{key}")
        object.__setattr__(self, "overrides", overrides)
        self.sim()  # validates dt/duration/mode/Ts together
        if self.method == "radau":
            numeric = [n for n in ctrls
                       if self.derivative_for(n) in ("numeric", "simulink")]
            if numeric:
                raise ConfigError(
                    f"method 'radau' integrates pure ODEs, but {', '.join(numeric)} would use "
                    "derivative 'simulink' (the reproduction's default) or 'numeric', a "
                    "difference against the last fixed step: add --derivative analytic (or "
                    "filter)",
                    path="derivative")

    # ------------------------------------------------------------------ derived
    def replace(self, **changes) -> ReproduceSettings:
        return dataclasses.replace(self, **changes)

    def derivative_for(self, name: str) -> str:
        if isinstance(self.derivative, str):
            return self.derivative
        return self.derivative.get(name, DEFAULT_DERIVATIVE)

    def metric_window(self) -> tuple[float, float]:
        """The scored window [s]: ``window``, or the last 2 s of the run."""
        if self.window is not None:
            return self.window
        return (max(0.0, self.duration - DEFAULT_WINDOW_LENGTH), self.duration)

    def sim(self) -> SimSettings:
        try:
            return SimSettings(duration=self.duration, dt=self.dt, log_rate=self.log_rate,
                               mode=self.mode, Ts=self.Ts, method=self.method, rtol=self.rtol)
        except ParameterError as exc:
            raise ConfigError(f"{exc.field or 'sim'}: {exc}", path=exc.field) from None

    def scenario(self, name: str) -> Scenario:
        """The scenario of controller ``name`` under these conditions."""
        try:
            sc = paper_setup(name, sim=self.sim(), derivative=self.derivative_for(name))
        except ParameterError as exc:  # e.g. method 'radau' with derivative 'numeric'
            raise ConfigError(f"{name}: {exc}", path=exc.field) from None
        changes = {**self.overrides.get("*", {}), **self.overrides.get(name, {})}
        if changes:  # field names checked in __post_init__, values here
            try:
                sc = sc.replace(controller=dataclasses.replace(sc.controller, **changes))
            except ParameterError as exc:
                raise ConfigError(f"overrides.{name}: {exc}", path=f"overrides.{name}") from None
        if self.delta2_sign < 0:
            d2 = Signal(tuple(Sine(-t.amplitude, t.frequency, t.phase)
                              for t in sc.uncertainty.delta2.terms))
            sc = sc.replace(uncertainty=dataclasses.replace(sc.uncertainty, delta2=d2))
        if self.valve:
            sc = sc.replace(plant=dataclasses.replace(sc.plant, input="valve"))
        if self.initial == "trajectory":
            sc = sc.replace(initial=trajectory_initial_state(sc))
        return sc

    def assumptions(self) -> dict:
        """The choices the paper leaves open, as recorded in results.json and the report."""
        w = self.metric_window()
        per = {name: self.scenario(name) for name in self.controllers}
        n_window = int(math.floor((w[1] - w[0]) * self.log_rate + 1e-9)) + 1
        first = next(iter(per.values()))
        return {
            "integration": {
                "method": "classical RK4, fixed step",
                "dt_s": self.dt,
                "mode": self.mode,
                "law_evaluation": ("at every RK4 stage (continuous)" if self.mode == "continuous"
                                   else f"sampled every Ts = {self.Ts} s, zero-order hold"),
                "Ts_s": self.Ts,
            },
            "duration_s": self.duration,
            "derivative": {name: self.derivative_for(name) for name in self.controllers},
            "signals_fed": {
                name: _FEED_TEXT[sc.controller.feed]
                + (" + Delta_hat1, Delta_hat2 from the ESMO" if sc.controller.use_estimates
                   else "")
                for name, sc in per.items()
            },
            "initial_state": {
                "mode": self.initial,
                "plant": _initial_text(first, plant=True),
                "observer": _initial_text(first, plant=False),
            },
            "metric_window_s": list(w),
            "log_rate_hz": self.log_rate,
            "sample_count": n_window,
            "valve": "on: u through (4), Q_L through (3)" if self.valve
            else "off: Q_L is the plant input",
            "delta2_sign": ("+ (as in (9), (47))" if self.delta2_sign > 0
                            else "- (as printed in (5))"),
            "kb_m": first.controller.kb,
            "controller_overrides": self.overrides,
            "converged_rows": converged_text(self),
        }


def _initial_text(sc: Scenario, *, plant: bool) -> str:
    x = sc.initial_state()
    if plant:
        return (f"x1 = {x[0]:.6g} m (y_d(0)), x2 = {x[1]:.6g} m/s, x3 = {x[2]:.6g} Pa")
    return (f"x_hat = [{x[3]:.6g} m, {x[4]:.6g} m/s, {x[5]:.6g} Pa], "
            f"Delta_hat = [{x[6]:.6g} m/s^2, {x[7]:.6g} Pa/s]")


def trajectory_initial_state(sc: Scenario) -> InitialState:
    """Start the plant on the reference trajectory so that z = 0 at t0 (no start-up transient).

    x_1 = y_d, x_2 = y_d-dot and, from (5) with x_2-dot = y_d-ddot,
    x_3 = (y_d-ddot + theta_2 x_2 - Delta_1)/theta_1 (true parameters); the observer starts at
    the true state with Delta_hat = Delta. Delta_1(t0) counts delta1 + mu - F_L/m; friction is
    left out (zero in the paper's study).
    """
    t0 = sc.sim.t0
    yd, dyd, ddyd, _ = (float(v) for v in sc.reference.derivatives(t0))
    true = sc.plant.true_params
    unc = sc.uncertainty
    d1 = float(unc.delta1(t0)) + float(unc.mu(t0)) - float(unc.load_force(t0)) / true.m
    d2 = float(unc.delta2(t0))
    x2 = dyd
    x3 = (ddyd + true.theta2 * x2 - d1) / true.theta1
    return InitialState(x1=yd, x2=x2, x3=x3, x_hat1=yd, x_hat2=x2, x_hat3=x3,
                        Delta_hat1=d1, Delta_hat2=d2)


# ------------------------------------------------------------------------- reproduction
def converged_settings(settings: ReproduceSettings) -> ReproduceSettings | None:
    """The settings of the converged continuous-time rows: the same scenarios integrated by
    the stiff integrator (Radau IIA, order 5, :mod:`ehss.simulation.radau`) at
    :data:`CONVERGED_RTOL`. Rows in derivative mode 'analytic' or 'filter' are pure ODEs and
    keep their mode: the difference is then the fixed-step RK4's discretisation error alone.
    'numeric' and 'simulink' difference the loop against its last fixed step, which no ODE
    does (:func:`ehss.simulation.radau.refusal`); their converged row is the continuous-time
    design with the analytic derivatives (the chain rule on the design model (5) that the
    proofs of (31), (49), (57) differentiate), so their difference is the discretisation
    error plus the effect of the derivative mode (the unknown Delta_1 that a difference sees
    and the design model does not, and the 'simulink' bias). None where the rows are not
    fixed-step continuous-time (mode 'sampled', or already method 'radau')."""
    if settings.mode != "continuous" or settings.method != "rk4":
        return None
    deriv = {}
    for name in settings.controllers:
        mode = settings.derivative_for(name)
        deriv[name] = "analytic" if mode in ("numeric", "simulink") else mode
    return settings.replace(method="radau", rtol=CONVERGED_RTOL, derivative=deriv,
                            converged=False)


def converged_text(settings: ReproduceSettings) -> str:
    """The converged rows' conditions, as the assumptions record and the report state them."""
    if not settings.converged:
        return "off (--no-converged)"
    if converged_settings(settings) is None:
        return ("not computed: the rows are not fixed-step continuous-time runs (mode "
                f"{settings.mode!r}, method {settings.method!r})")
    conv = converged_settings(settings)
    swapped = [n for n in settings.controllers
               if conv.derivative_for(n) != settings.derivative_for(n)]
    text = (f"Radau IIA(5) at rtol {CONVERGED_RTOL:g} (atol per state: rtol x its unit's "
            "typical magnitude), each row's own law")
    if swapped:
        text += (f"; {', '.join(swapped)} with analytic derivatives instead of "
                 f"{', '.join(sorted({settings.derivative_for(n) for n in swapped}))} (a "
                 "difference against the last fixed step has no ODE), so their difference "
                 "is the discretisation error plus the derivative mode's effect; with "
                 "--derivative analytic it is the discretisation error alone")
    return text


@dataclass
class Converged:
    """One controller's converged continuous-time run: the :class:`Run` and its metrics, or
    why there is none (``note``)."""

    run: Run | None
    metrics: dict | None
    note: str = ""

    def to_json(self, rk4: dict | None) -> dict:
        """results.json's ``converged`` entry of a row whose RK4 metrics are ``rk4``: the
        converged metrics and the difference RK4 - converged (the discretisation error of the
        published row's method, plus the bias of 'simulink' derivatives)."""
        m = self.metrics
        out: dict[str, Any] = {
            "metrics": {k: (json_num(m[k]) if m is not None else None) for k in METRIC_KEYS},
            "difference": {k: json_num(_difference(rk4, m, k)) for k in METRIC_KEYS},
            "method": "radau", "rtol": CONVERGED_RTOL, "note": self.note,
        }
        if self.run is not None:
            res = self.run.result
            out.update({
                "derivative": self.run.scenario.controller.derivative,
                "kb_held_whole_run": self.run.kb_held,
                "status": res.status if res is not None else "not_started",
                "message": self.run.error or "",
                "wall_time_s": round(self.run.wall_s, 4),
                "solver": {k: res.stats.get(k) for k in (
                    "accepted_steps", "rejected_steps", "jacobian_evaluations",
                    "lu_factorizations", "rhs_evaluations")} if res is not None else {},
            })
        return out


def _difference(a: dict | None, b: dict | None, key: str) -> float | None:
    if a is None or b is None or a.get(key) is None or b.get(key) is None:
        return None
    d = float(a[key]) - float(b[key])
    return d if math.isfinite(d) else None


def converged_runs(settings: ReproduceSettings, window: tuple[float, float],
                   say: Callable[[str], None]) -> dict[str, Converged]:
    """Run :func:`converged_settings` for every controller and score each on ``window``."""
    conv = converged_settings(settings)
    if conv is None or not settings.converged:
        return {}
    out: dict[str, Converged] = {}
    for name in settings.controllers:
        try:
            run = run_controller(conv, name)
        except (ConfigError, ParameterError) as exc:  # e.g. feed='measured': needs RK4
            out[name] = Converged(None, None, f"not computed: {exc}")
            say(f"{name}: no converged row ({exc})")
            continue
        m = score(run.result, window, run.scenario.controller.kb)
        out[name] = Converged(run, m, "" if run.ok else f"stopped early: {run.error}")
        pe = f"PE = {m['pe']:.6g} m" if m is not None else "no metrics"
        steps = run.result.stats.get("accepted_steps") if run.result is not None else None
        say(f"{name}: converged continuous-time run in {run.wall_s:.2f} s ({steps} Radau "
            f"steps), {pe}")
    return out


@dataclass
class Reproduction:
    """Everything one reproduction produced (see :func:`reproduce`)."""

    settings: ReproduceSettings
    runs: dict[str, Run]
    metrics: dict[str, dict | None]
    window: tuple[float, float]
    wall_s: float = 0.0
    sensitivity: sens.SensitivityStudy | None = None
    files: list[Path] = field(default_factory=list)
    figures: dict[str, list[Path]] = field(default_factory=dict)
    timings: dict[str, float] = field(default_factory=dict)
    command: str = ""
    #: per controller, the converged continuous-time run (:func:`converged_runs`)
    converged: dict[str, Converged] = field(default_factory=dict)

    @property
    def failed(self) -> list[str]:
        return [name for name, run in self.runs.items() if not run.ok]

    def row(self, name: str) -> dict:
        """results.json entry of controller ``name``."""
        run = self.runs[name]
        m = self.metrics.get(name)
        paper = PAPER_TABLES[name]
        metrics = {k: (json_num(m[k]) if m is not None else None) for k in METRIC_KEYS}
        extra = {}
        if m is not None:
            extra = {k: json_num(v) for k, v in m.items() if k not in METRIC_KEYS}
        return {
            "metrics": metrics,
            "paper": {k: json_num(paper.get(k)) for k in METRIC_KEYS},
            "ratio": {k: json_num(ratio(metrics[k], paper.get(k))) for k in METRIC_KEYS},
            "extra_metrics": extra,
            "kb_held_whole_run": run.kb_held,
            "kb_held_paper": PAPER_KB_HELD.get(name),
            "max_abs_z1_whole_run": json_num(run.max_abs_z1),
            "status": run.result.status if run.result is not None else "not_started",
            "message": run.error or "",
            "wall_time_s": round(run.wall_s, 4),
            "result_file": next((str(p.name) for p in self.files
                                 if p.stem == _slug(name) and p.parent.name == "runs"), None),
            "scenario": run.scenario.to_dict(),
            **({"converged": self.converged[name].to_json(metrics)}
               if name in self.converged else {}),
        }

    def to_json(self) -> dict:
        out: dict[str, Any] = {"version": __version__}
        for name in self.settings.controllers:
            out[name] = self.row(name)
        out["assumptions"] = self.settings.assumptions()
        out["window_s"] = list(self.window)
        out["wall_time_s"] = round(self.wall_s, 3)
        out["timings_s"] = {k: round(v, 3) for k, v in self.timings.items()}
        if self.sensitivity is not None:
            out["sensitivity"] = self.sensitivity.to_json()
        return out


def _slug(name: str) -> str:
    """The stem of a controller's saved run under ``runs/``."""
    return name.lower().replace("-", "_")


def figure_stem(number: int, what: str) -> str:
    """The one naming style of every figure file: ``fig<number>_<what>``, lower case, words
    joined by hyphens (``fig5_esmo-rabc``, ``fig7_esmo-estimates``), as the experimental
    study's ``fig11_esmo-rabc``."""
    return f"fig{number}_{what.lower().replace('_', '-').replace(' ', '-')}"


#: The stem of the overlay of every controller's tracking error (no figure number in the
#: paper; hyphens as in :func:`figure_stem`).
COMPARISON_STEM = "tracking-errors"


def reproduce(
    settings: ReproduceSettings | None = None,
    out: str | Path = "results/paper",
    *,
    sensitivity: str = "quick",
    figures: bool = True,
    report: bool = True,
    progress: Callable[[str], None] | None = None,
    command: str = "",
    txn=None,
) -> Reproduction:
    """Run the study, score it against Tables 2-3 and write every output file into ``out``.

    Writes ``results.json``, ``table2.csv``, ``table3.csv``, ``runs/<controller>.<format>``,
    the figures ``fig3_bc`` ... ``fig6_esmo-ocncs``, ``fig7_esmo-estimates`` and
    ``tracking-errors`` (PNG and SVG; :func:`figure_stem`), the sensitivity tables
    (``sensitivity.csv``) and ``report.html`` / ``report.md``. Runs that stop early are kept
    (partial results) and reported; use :attr:`Reproduction.failed` to see which.

    Parameters
    ----------
    sensitivity : {'none', 'quick', 'full'}
        How much of :mod:`ehss.paper.unstated_choices` to run and report.
    progress : callable, optional
        Called with one line of text per step (the CLI prints it to stderr).
    txn : ehss.outputs.OutputRun, optional
        The open output folder. When it resumes an unfinished run, the controller runs and
        sensitivity runs that run finished are loaded back instead of run again (the scratch
        checkpoints of the sensitivity runs go away with the commit).
    """
    settings = settings or ReproduceSettings()
    if sensitivity not in sens.LEVELS:
        raise ConfigError(
            f"sensitivity: choose one of {', '.join(sens.LEVELS)}, got {sensitivity!r}",
            path="sensitivity",
        )
    say = progress or (lambda _msg: None)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    window = settings.metric_window()
    runs: dict[str, Run] = {}
    metrics: dict[str, dict | None] = {}
    rep = Reproduction(settings, runs, metrics, window, command=command)
    # a cold cache: a second process compiles what only the sensitivity study runs
    from ehss import _cache

    cold = _cache.is_cold()
    second = warmup.start() if sensitivity != "none" else None
    try:
        _main_runs(settings, out, rep, say, txn)
    except BaseException:
        if second is not None:
            second.kill()
        raise
    rep.timings["simulation"] = time.perf_counter() - t_start

    # The order keeps both cores busy: the figures hold the GIL (matplotlib), the compiled
    # runs release it. Warm cache: the sensitivity study and the converged rows run in
    # threads beside the figures. Cold cache, with the second process compiling the other
    # kernels: the sensitivity study's runs that need only the continuous-time loop (compiled
    # by now) run in a thread beside the figures, the rest once the second process has
    # compiled the sampled loop and the filters (its ready line), and the converged rows once
    # it has compiled the integrator (its exit). Cold without a second process: figures,
    # sensitivity, then the converged rows (two compilations in one process share its GIL:
    # 92 s against 72 s cold with EHSS_WARMUP=0).
    pending = None
    converge = settings.converged and converged_settings(settings) is not None

    def converged_job() -> Any:
        say(f"converged continuous-time rows (Radau IIA, rtol {CONVERGED_RTOL:g}) ...")
        return converged_runs(settings, window, say)

    def sensitivity_job(before_others=None) -> Callable[[], Any]:
        def job():
            t0 = time.perf_counter()
            study = sens.run_sensitivity(
                settings, level=sensitivity, main=rep, progress=say,
                store=None if txn is None else RunStore(txn), before_others=before_others)
            rep.timings["sensitivity"] = time.perf_counter() - t0
            return study
        return job

    try:
        if converge and (not cold or second is not None):
            pending = _Background(converged_job,
                                  None if second is None else lambda: warmup.wait(second))
        early = None
        if sensitivity != "none" and (second is not None or not cold):
            early = _Background(sensitivity_job(
                None if second is None else lambda: warmup.wait_ready(second)))
        if figures:
            _draw_figures(rep, out, say)
        if sensitivity != "none":
            rep.sensitivity = early.result() if early is not None else sensitivity_job()()
            rep.files += rep.sensitivity.write(out)
    except BaseException:
        if second is not None:
            second.kill()
        raise
    if converge and pending is None:
        pending = _Background(converged_job)
    return _finish(rep, out, t_start, report=report, pending=pending)


def _draw_figures(rep: Reproduction, out: Path, say) -> None:
    t0 = time.perf_counter()
    say("drawing figures ...")
    rep.figures = make_figures(rep, out)
    rep.files += [p for paths in rep.figures.values() for p in paths]
    rep.timings["figures"] = time.perf_counter() - t0


class _Background:
    """A call run in a daemon thread (after ``wait_first()``, when given, which ``wall`` does
    not count); :meth:`result` waits for it in short slices, so Ctrl-C still reaches the main
    thread, and re-raises its error there."""

    def __init__(self, fn: Callable[[], Any], wait_first: Callable[[], Any] | None = None):
        import threading

        self.value: Any = None
        self.error: BaseException | None = None
        self.wall = 0.0
        self._done = threading.Event()

        def work():
            t0 = time.perf_counter()
            try:
                if wait_first is not None:
                    wait_first()
                    t0 = time.perf_counter()
                self.value = fn()
            except BaseException as exc:  # handed to the caller's thread
                self.error = exc
            finally:
                self.wall = time.perf_counter() - t0
                self._done.set()

        threading.Thread(target=work, name="ehss-background", daemon=True).start()

    def result(self) -> Any:
        while not self._done.wait(0.05):
            pass
        if self.error is not None:
            raise self.error
        return self.value


def _main_runs(settings: ReproduceSettings, out: Path, rep: Reproduction, say, txn) -> None:
    """The study's four runs, each saved before it is scored (or loaded back from the
    unfinished run ``txn`` resumes)."""
    runs, metrics, window = rep.runs, rep.metrics, rep.window
    n = len(settings.controllers)
    for i, name in enumerate(settings.controllers, 1):
        path = out / "runs" / f"{_slug(name)}.{settings.result_format}"
        run = None
        if txn is not None and txn.finished(path) and (
                path.suffix != ".csv" or txn.finished(csv_sidecar(path))):
            run = run_from_file(settings, name, path)
        if run is not None:
            say(f"[{i}/{n}] {name}: kept from the unfinished run ({path.name})")
        else:
            say(f"[{i}/{n}] {name}: simulating {settings.duration:g} s at dt = "
                f"{settings.dt:g} s ({settings.derivative_for(name)} derivatives) ...")
            run = run_controller(settings, name)
            if run.result is not None:  # saved before anything scores it
                run.result.save(path)
        runs[name] = run
        if run.result is not None:
            rep.files.append(path)
            if path.suffix == ".csv":  # its metadata sidecar
                rep.files.append(csv_sidecar(path))
        metrics[name] = score(run.result, window, run.scenario.controller.kb)
        m = metrics[name]
        pe = f"PE = {m['pe']:.4g} m" if m is not None else "no metrics"
        state = "ok" if run.ok else f"FAILED: {run.error}"
        say(f"[{i}/{n}] {name}: {state} in {run.wall_s:.2f} s, {pe}")


def _finish(rep: Reproduction, out: Path, t_start: float, *, report: bool,
            pending: _Background | None = None) -> Reproduction:
    """Tables, results.json and the report of a study that has run (``pending``: the
    converged rows, which may still be running)."""
    if pending is not None:
        rep.converged = pending.result()
        rep.timings["converged"] = pending.wall  # (in a thread: it overlaps other steps)
    rep.files += write_tables(rep, out)
    rep.wall_s = time.perf_counter() - t_start
    rep.files.append(write_results_json(rep, out))
    if report:
        t0 = time.perf_counter()
        rep.files += write_report(rep, out)
        rep.timings["report"] = time.perf_counter() - t0
        rep.wall_s = time.perf_counter() - t_start
        write_results_json(rep, out)  # again, with the final timings
    return rep


# ------------------------------------------------------------------------------ outputs
def write_results_json(rep: Reproduction, out: Path) -> Path:
    """``results.json``: :meth:`Reproduction.to_json`."""
    return write_json(out / "results.json", rep.to_json())


def write_tables(rep: Reproduction, out: Path) -> list[Path]:
    """table2.csv and table3.csv: one row per controller, ours / paper / ratio per metric."""
    paths = []
    for fname, keys in (("table2.csv", TABLE2_KEYS + ("kb_violations",)),
                        ("table3.csv", TABLE3_KEYS)):
        header = ["controller"]
        for k in keys:
            header += [k, f"{k}_paper", f"{k}_ratio"]
        header += ["n", "window_start_s", "window_end_s", "kb_held_whole_run", "status"]
        # the converged continuous-time value of each cell and ours - converged (empty when
        # not computed: --no-converged, or a sampled or Radau study)
        for k in keys:
            header += [f"{k}_converged", f"{k}_minus_converged"]
        lines = []
        for name in rep.settings.controllers:
            row = rep.row(name)
            line: list[Any] = [name]
            for k in keys:
                line += [row["metrics"][k], row["paper"][k], row["ratio"][k]]
            extra = row["extra_metrics"]
            line += [extra.get("n"), extra.get("t_start"), extra.get("t_end"),
                     row["kb_held_whole_run"], row["status"]]
            conv = row.get("converged")
            for k in keys:
                line += ([conv["metrics"][k], conv["difference"][k]] if conv else [None, None])
            lines.append(line)
        paths.append(write_csv(out / fname, header, lines))
    return paths


def make_figures(rep: Reproduction, out: Path) -> dict[str, list[Path]]:
    """Figs 3-6 (tracking and error with +-k_b, plus a zoom of the error), Fig 7 (ESMO
    estimates of the ESMO-based OCNCS) and an overlay of the four tracking errors."""
    from ehss.reports.figures import figure_comparison, figure_estimates, figure_tracking

    figs: dict[str, list[Path]] = {}
    results = {}
    for name, run in rep.runs.items():
        if run.result is None or len(run.result) < 2:
            continue
        results[name] = run.result
        num = FIGURE_NUMBERS[name]
        fig = figure_tracking(run.result, name, rep.window, figure_number=num,
                              paper_pe=PAPER_TABLES[name]["pe"])
        figs[f"fig{num}"] = _save(fig, out / figure_stem(num, name))
    est = rep.runs.get("ESMO-OCNCS")
    if est is not None and est.result is not None and len(est.result) >= 2:
        fig = figure_estimates(est.result, "ESMO-OCNCS", figure_number=7)
        figs["fig7"] = _save(fig, out / figure_stem(7, "esmo-estimates"))
    if len(results) > 1:
        count = "four" if len(results) == 4 else str(len(results))
        fig = figure_comparison(results, rep.window,
                                {n: PAPER_TABLES[n]["pe"] for n in results},
                                title=f"Tracking error magnitude of the {count} controllers")
        figs["comparison"] = _save(fig, out / COMPARISON_STEM)
    return figs


def _save(fig, stem: Path) -> list[Path]:
    from ehss.reports.plots import save_figure  # (matplotlib: only where figures are drawn)

    return save_figure(fig, stem, ("png", "svg"))


# ------------------------------------------------------------------------ console tables
def table_cells(rep: Reproduction, keys: Sequence[str]) -> list[tuple[str, list[list[str]]]]:
    """Per controller, three rows (ours, paper, ratio) of formatted cells for ``keys``, and
    two more (converged, difference = ours - converged) where the converged rows exist."""
    out = []
    for name in rep.settings.controllers:
        row = rep.row(name)
        ours = [fmt(row["metrics"][k], k) for k in keys]
        paper = [fmt(row["paper"][k], k) for k in keys]
        rat = [f"{row['ratio'][k]:.4g}" if row["ratio"][k] is not None else "-"
               for k in keys]
        rows = [ours, paper, rat]
        conv = row.get("converged")
        if conv is not None:
            rows.append([fmt(conv["metrics"][k], k) for k in keys])
            rows.append([f"{conv['difference'][k]:+.3g}" if conv["difference"][k] is not None
                         else "-" for k in keys])
        out.append((name, rows))
    return out


def format_tables(rep: Reproduction) -> str:
    """Tables 2 and 3 as text: each cell holds our value, the paper's and their ratio."""
    w = rep.window
    lines = []
    n_by = {name: (rep.metrics[name] or {}).get("n") for name in rep.settings.controllers}
    ns = sorted({v for v in n_by.values() if v is not None})
    n_txt = ", ".join(str(v) for v in ns) if ns else "-"
    for title, keys in (("Table 2: performance indicators", TABLE2_KEYS),
                        ("Table 3: statistics of the tracking error z1 = y - y_d",
                         TABLE3_KEYS)):
        lines.append(f"{title}  (window {w[0]:g}-{w[1]:g} s, n = {n_txt} samples)")
        head = ["controller", ""] + [KEY_LABELS[k] for k in keys]
        if keys is TABLE2_KEYS:
            head.append("|z1| < k_b whole run")
        rows = [head]
        per = 3
        for name, cells in table_cells(rep, keys):
            per = len(cells)
            extra = []
            if keys is TABLE2_KEYS:
                held = rep.runs[name].kb_held
                pk = PAPER_KB_HELD.get(name)
                conv = rep.converged.get(name)
                extra = [[fmt(held)], [fmt(pk)], [""],
                         [fmt(conv.run.kb_held if conv and conv.run else None)], [""]]
            for j, (label, part) in enumerate(zip(
                    ("ours", "paper", "ratio", "converged", "difference"), cells, strict=False)):
                rows.append([name if j == 0 else "", label] + part
                            + (extra[j] if extra else []))
        # a rule under the header and under each controller's rows
        lines += text_table(rows, rule_after=lambda j, per=per: j % per == 0)
        lines.append("")
    if rep.converged:
        lines.append("converged: the continuous-time closed loop, by "
                     f"{converged_text(rep.settings)}; difference: the fixed-step RK4 row "
                     "minus converged")
    for name in rep.failed:
        lines.append(f"{name} did not finish: {rep.runs[name].error}")
    return "\n".join(lines).rstrip() + "\n"
