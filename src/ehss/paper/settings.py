"""The conditions of one reproduction of the paper's simulation study (Sect. 4):
:class:`ReproduceSettings`, the derivative modes and initial states it accepts, and the settings
of the converged continuous-time rows (:func:`converged_settings`).

What the paper does not state, and what these settings choose by default (the study of the
unstated choices, :mod:`ehss.paper.unstated_choices`, measures the effect of each alternative
and the report shows it):

========================  ==================================================================
integration               RK4 at ``dt = 1e-6`` s, the law at every stage (one continuous ODE,
                          a Simulink ode4 model of continuous blocks)
virtual-control rates     ``derivative='simulink'`` for every controller: the backward
                          difference of alpha_1, alpha_2 at every RK4 stage (chained Simulink
                          Derivative blocks), the mode of the reproduction's recorded numbers;
                          its alpha_2-dot carries a bias alpha_1-ddot/(3 theta_1) that does
                          not shrink with dt (use ``'numeric'``, O(dt), or ``'analytic'`` for
                          the derivative the proof of (31), (49) differentiates)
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
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from ehss.errors import ConfigError, ParameterError
from ehss.paper.published import CONTROLLERS
from ehss.paper.scenarios import CONTROLLER_TYPES, check_fields, paper_setup
from ehss.signals import Signal, Sine
from ehss.simulation import InitialState, Scenario, SimSettings
from ehss.simulation.result_io import FORMATS

__all__ = [
    "CONVERGED_RTOL",
    "DEFAULT_DERIVATIVE",
    "DEFAULT_WINDOW_LENGTH",
    "DERIVATIVE_MODES",
    "INITIAL_MODES",
    "ReproduceSettings",
    "converged_settings",
    "converged_text",
    "parse_derivative",
    "trajectory_initial_state",
]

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
        Subset of :data:`~ehss.paper.published.CONTROLLERS`, run in this order.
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
        and report its metrics beside the fixed-step RK4 rows, with the difference.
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
