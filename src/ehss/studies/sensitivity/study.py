r"""Which unstated choices bring each row of Tables 2-3 closest to the paper, and why the rest
cannot be brought close.

The paper does not state its integration step, initial state, metric window, sample count or
how it differentiated the virtual controls. :func:`run_sensitivity` reruns the study with one
choice changed at a time and scores every run on the same steady-state window; three analyses
explain what the numbers show:

* :func:`paper_consistency` reads the published rows against each other: PE/RMSE (sqrt(2) for a
  pure sinusoid), kurtosis (1.5 for a sinusoid), the sample count n implied by the CI half-width
  and the standard deviation CV * mean (half-width = t sigma / sqrt(n)), the in-phase error
  implied by RSR - 1, and the RMSE implied by the NSE.
* :func:`linear_prediction` is the steady-state response of the linearised tracking-error
  dynamics at the reference frequency, the lumped uncertainties (or the ESMO's estimation errors)
  as input. For the BC/RABC (quadratic Lyapunov function) and the OCNCS (31) (barrier
  linearised at z_1 = 0, where alpha_1 = -k_1 k_b^2 z_1 + y_d-dot and the barrier term is
  z_1/k_b^2) with exact virtual-control derivatives:

  .. math::

      \dot z_1 = -c_1 z_1 + z_2, \quad
      \dot z_2 = -c_2 z_1 - k_2 z_2 + \theta_1 z_3 + \tilde\Delta_1, \quad
      \dot z_3 = -\theta_1 z_2 - k_3 z_3 + \tilde\Delta_2 + e_\alpha

  with :math:`(c_1, c_2) = (k_1, 1)` (BC) or :math:`(k_1 k_b^2, 1/k_b^2)` (OCNCS). The analytic
  chain rule evaluates x_2-dot on the design model, without the unknown
  :math:`\tilde\Delta_1`, which leaves :math:`e_\alpha = (k_2 + k_1 g - \theta_2)
  \tilde\Delta_1/\theta_1` (g = 1, or k_b^2 for the OCNCS), plus
  :math:`\dot{\hat\Delta}_1/\theta_1` when ``estimate_rate`` is off; numeric and filtered
  derivatives give :math:`e_\alpha \approx 0`.
* :func:`conclusions` turns the computed numbers into the report's sentences; nothing there is
  typed in by hand.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ehss.errors import ConfigError
from ehss.studies.paper import CONTROLLERS, PAPER_REFERENCE, PAPER_TABLES

__all__ = [
    "CLOSE_FACTOR",
    "LEVELS",
    "VARIANTS",
    "SensitivityRow",
    "SensitivityStudy",
    "Variant",
    "conclusions",
    "fit_phasor",
    "has_paper_shape",
    "linear_prediction",
    "paper_consistency",
    "run_sensitivity",
]

LEVELS = ("none", "quick", "full")
#: A value "matches" the paper when ours/paper lies within [1/CLOSE_FACTOR, CLOSE_FACTOR].
CLOSE_FACTOR = 1.5
#: Sensitivity runs are this long [s] and scored on their last 2 s (steady state, n = 2001 at
#: 1 kHz); the first 3 s of a longer default run are the same run, so the default row is scored
#: on the default runs themselves.
SENS_DURATION = 3.0
ESMO_CONTROLLERS = ("ESMO-RABC", "ESMO-OCNCS")


@dataclass(frozen=True)
class Variant:
    """One alternative to the default conditions.

    ``changes`` replaces fields of :class:`~ehss.studies.reproduce.ReproduceSettings` (``None``:
    no rerun, the default runs are scored differently); ``window`` is ``'sens'`` (the
    sensitivity window), ``'main'`` (the report's window), ``'whole'`` or ``(t0, t1)``;
    ``decimate`` keeps every k-th logged sample (a lower log rate, exactly); ``only`` limits the
    controllers it applies to; ``duration`` overrides the run length [s].
    """

    key: str
    label: str
    probes: str
    changes: Mapping[str, Any] | None = None
    window: str | tuple[float, float] = "sens"
    decimate: int = 1
    only: tuple[str, ...] | None = None
    level: str = "quick"
    duration: float | None = None

    def applies(self, name: str) -> bool:
        return self.only is None or name in self.only


VARIANTS: tuple[Variant, ...] = (
    Variant("default", "default conditions", "-"),
    Variant("report_window", "default, scored on the report's window", "metric window",
            window="main"),
    Variant("whole_run", "default, whole run scored (start-up transient inside)",
            "metric window", window="whole"),
    Variant("first_2s", "default, first 2 s scored (start-up transient inside)",
            "metric window", window=(0.0, 2.0)),
    Variant("trajectory_first_2s", "start on the reference trajectory, first 2 s scored",
            "initial state", changes={"initial": "trajectory"}, window=(0.0, 2.0)),
    Variant("analytic", "analytic virtual-control derivatives", "derivative",
            changes={"derivative": "analytic"}),
    Variant("filter", "command-filtered derivatives (omega_f = 1e4 rad/s)", "derivative",
            changes={"derivative": "filter"}),
    Variant("analytic_no_rate", "analytic derivatives without d(Delta_hat_1)/dt",
            "derivative", changes={"derivative": "analytic",
                                   "overrides": {"*": {"estimate_rate": False}}},
            only=ESMO_CONTROLLERS),
    Variant("dt_1e-5", "RK4 step dt = 1e-5 s", "integration step", changes={"dt": 1e-5}),
    Variant("dt_1e-7", "RK4 step dt = 1e-7 s", "integration step", changes={"dt": 1e-7},
            level="full"),
    Variant("log_500hz", "logged at 500 Hz (half the samples)", "sample count", decimate=2),
    Variant("log_250hz", "logged at 250 Hz (a quarter of the samples)", "sample count",
            decimate=4),
    Variant("log_10khz", "logged at 10 kHz (ten times the samples)", "sample count",
            changes={"log_rate": 10000.0}, level="full"),
    Variant("delta2_minus", "Delta_2 with the sign printed in (5)", "model sign",
            changes={"delta2_sign": -1}),
    Variant("feed_observer", "law fed the ESMO's x_hat instead of the true states",
            "signals fed", changes={"overrides": {"*": {"feed": "observer"}}},
            only=ESMO_CONTROLLERS),
    Variant("signs_paper", "control law with the printed signs (Sect. 4 i, (58))", "law signs",
            changes={"overrides": {"*": {"signs": "paper"}}}, only=("BC", "ESMO-RABC")),
    Variant("bc_experiment_gains", "BC with the experiment's gains k = 130, 125, 110",
            "gains", changes={"overrides": {"BC": {"k1": 130.0, "k2": 125.0, "k3": 110.0}}},
            only=("BC",)),
    Variant("valve", "servo valve (3)-(4) in the loop", "valve", changes={"valve": True}),
    Variant("sampled_1ms", "law sampled at Ts = 1 ms (the bench's rate), zero-order hold",
            "law evaluation", changes={"mode": "sampled", "Ts": 1e-3}),
)


# ------------------------------------------------------------------------------ analysis
def fit_phasor(t: np.ndarray, x: np.ndarray, frequency: float) -> complex:
    """Least-squares a sin(w t) + b cos(w t) + c fit; returns a + j b, so that the fundamental
    is Im((a + j b) e^{j w t}) (the phasor of a sine is 1, of a cosine j)."""
    w = 2.0 * math.pi * frequency
    A = np.column_stack([np.sin(w * t), np.cos(w * t), np.ones_like(t)])
    coef, *_ = np.linalg.lstsq(A, x, rcond=None)
    return complex(coef[0], coef[1])


def _signal_phasor(signal, frequency: float) -> complex:
    """Phasor of the Sine terms of ``signal`` at ``frequency`` (others ignored)."""
    z = 0j
    for term in getattr(signal, "terms", ()):
        if type(term).__name__ == "Sine" and abs(term.frequency - frequency) < 1e-12:
            z += term.amplitude * complex(math.cos(term.phase), math.sin(term.phase))
    return z


def reference_frequency(scenario) -> float:
    for term in scenario.reference.terms:
        if type(term).__name__ == "Sine" and term.frequency > 0:
            return float(term.frequency)
    return PAPER_REFERENCE[1]


def linear_prediction(scenario, d1: complex | None = None, d2: complex | None = None,
                      d1hat_rate: complex = 0j) -> dict | None:
    """Steady-state z_1 phasor of the linearised error dynamics (module docstring).

    ``d1``, ``d2`` are the phasors of the uncompensated Delta_1 - Delta_hat_1 [m/s^2] and
    Delta_2 - Delta_hat_2 [Pa/s] (default: the scenario's Delta_1, Delta_2, i.e. nothing
    compensated); ``d1hat_rate`` that of d(Delta_hat_1)/dt (needed only for analytic
    derivatives without ``estimate_rate``). Returns ``None`` where the model does not apply
    (printed signs, sampled law, valve, parameter mismatch, PID).

    Returns
    -------
    dict
        ``z1`` (complex phasor [m]), ``amplitude`` [m], ``in_phase`` [m] (the part along y_d),
        ``per_delta1`` and ``per_delta2`` (|z1| per unit in-phase Delta_1 [m per m/s^2] and per
        unit in-phase Delta_2 [m per Pa/s]).
    """
    c = scenario.controller
    if (c.type_name not in ("BC", "OCNCS", "RABC") or c.signs != "corrected"
            or scenario.sim.mode != "continuous" or scenario.plant.input != "flow"):
        return None
    mm = scenario.plant.mismatch
    if any(getattr(mm, f.name) != 1.0 for f in dataclasses.fields(mm)):
        return None
    f = reference_frequency(scenario)
    w = 2.0 * math.pi * f
    nom = scenario.plant.params
    th1, th2 = nom.theta1, nom.theta2
    k1, k2, k3 = c.k1, c.k2, c.k3
    if c.type_name == "OCNCS":
        kb2 = c.kb ** 2
        c1, c2, g = k1 * kb2, 1.0 / kb2, kb2
    else:
        c1, c2, g = k1, 1.0, 1.0
    if d1 is None:
        d1 = _signal_phasor(scenario.uncertainty.delta1, f)
    if d2 is None:
        d2 = _signal_phasor(scenario.uncertainty.delta2, f)
    A = np.array([[-c1, 1.0, 0.0], [-c2, -k2, th1], [0.0, -th1, -k3]], dtype=complex)
    M = 1j * w * np.eye(3) - A

    def z1_of(u2: complex, u3: complex) -> complex:
        return complex(np.linalg.solve(M, np.array([0.0, u2, u3], dtype=complex))[0])

    e_gain = (k2 + k1 * g - th2) / th1 if c.derivative == "analytic" else 0.0
    extra = 0j
    if c.derivative == "analytic" and c.use_estimates and not c.estimate_rate:
        extra = d1hat_rate / th1
    z1 = z1_of(d1, d2 + e_gain * d1 + extra)
    return {
        "z1": z1,
        "amplitude": abs(z1),
        "in_phase": z1.real,
        "per_delta1": abs(z1_of(1.0, e_gain)),
        "per_delta2": abs(z1_of(0.0, 1.0)),
    }


def _half_unit(x: float) -> float:
    """Half a unit of the last printed digit of a published value (its rounding error);
    the values of PAPER_TABLES are typed as printed, so their repr shows the printed digits."""
    text = repr(abs(float(x))).lower()
    mant, _, exp = text.partition("e")
    decimals = len(mant.partition(".")[2].rstrip("0")) if "." in mant else 0
    return 0.5 * 10.0 ** (int(exp or 0) - decimals)


def paper_consistency(amplitude: float = PAPER_REFERENCE[0], q: float = 1.96) -> dict:
    """What each published row implies about itself (see the module docstring).

    Keys per controller: ``pe_over_rmse`` (sqrt(2) for a sinusoid) and its rounding interval
    ``pe_over_rmse_range``, ``kurtosis``, ``sigma`` (|CV * mean|, the sample standard
    deviation), ``sigma_over_rmse``, ``ci_half_width``, ``implied_n`` ((q sigma /
    half-width)^2), ``inphase_from_rsr`` ((RSR - 1) * amplitude, signed: the error along y_d
    when y = RSR y_d + ...), ``inphase_over_pe``, ``rmse_from_nse`` (sqrt((1 - NSE) A^2/2)),
    ``rmse_from_nse_over_rmse``, ``rmse_floor_from_r2`` (sqrt((1 - R^2) var(y)), the error not
    explained by a gain on y_d, which cannot exceed the RMSE), ``mean_over_rmse`` and
    ``inconsistent`` (the names of the cells that disagree with PE/RMSE beyond rounding and a
    10 % margin).
    """
    out = {}
    var_ref = amplitude**2 / 2.0
    for name, p in PAPER_TABLES.items():
        sigma = abs(p["cv"] * p["mean"])
        hw = 0.5 * (p["ci_high"] - p["ci_low"])
        inphase = (p["rsr"] - 1.0) * amplitude
        u = {k: _half_unit(p[k]) for k in ("pe", "rmse", "nse", "rsr", "r2")}
        for k in ("nse", "rsr", "r2"):  # '1' is printed in a column of 4 decimals
            u[k] = min(u[k], 5e-5)
        rmse_nse = math.sqrt(max(0.0, 1.0 - p["nse"]) * var_ref)
        rmse_nse_hi = math.sqrt(max(0.0, 1.0 - p["nse"] + u["nse"]) * var_ref)
        rmse_nse_lo = math.sqrt(max(0.0, 1.0 - p["nse"] - u["nse"]) * var_ref)
        floor_r2 = math.sqrt(max(0.0, 1.0 - p["r2"] - u["r2"]) * p["rsr"] ** 2 * var_ref)
        pe_lo, pe_hi = p["pe"] - u["pe"], p["pe"] + u["pe"]
        rm_lo, rm_hi = p["rmse"] - u["rmse"], p["rmse"] + u["rmse"]
        bad = []
        if rmse_nse_lo > 1.1 * rm_hi or rmse_nse_hi < rm_lo / 1.1:
            bad.append("nse")
        inph_lo = max(0.0, abs(inphase) - u["rsr"] * amplitude)
        inph_hi = abs(inphase) + u["rsr"] * amplitude
        if inph_lo > 1.1 * pe_hi or inph_hi < pe_lo / 1.1:
            bad.append("rsr")
        if floor_r2 > 1.1 * rm_hi:
            bad.append("r2")
        out[name] = {
            "pe_over_rmse": p["pe"] / p["rmse"],
            "pe_over_rmse_range": [pe_lo / rm_hi, pe_hi / rm_lo],
            "kurtosis": p["kurtosis"],
            "sigma": sigma,
            "sigma_over_rmse": sigma / p["rmse"],
            "ci_half_width": hw,
            "implied_n": (q * sigma / hw) ** 2,
            "inphase_from_rsr": inphase,
            "inphase_over_pe": abs(inphase) / p["pe"],
            "rmse_from_nse": rmse_nse,
            "rmse_from_nse_over_rmse": rmse_nse / p["rmse"],
            "rmse_floor_from_r2": floor_r2,
            "mean_over_rmse": abs(p["mean"]) / p["rmse"],
            "inconsistent": bad,
        }
    return out


def has_paper_shape(metrics: Mapping | None, tolerance: float = 0.1) -> bool:
    """True if PE/RMSE is within ``tolerance`` of sqrt(2): a steady sinusoidal error, the shape
    of every published row (a run whose PE is its start-up transient is not comparable)."""
    if not metrics or not metrics.get("rmse"):
        return False
    return abs(metrics["pe"] / metrics["rmse"] / math.sqrt(2.0) - 1.0) <= tolerance


# ------------------------------------------------------------------------------ the study
@dataclass
class SensitivityRow:
    """One (variant, controller) cell: metrics on the variant's window, or why there are none."""

    variant: Variant
    controller: str
    metrics: dict | None
    status: str
    message: str = ""
    window: tuple[float, float] | None = None
    wall_s: float = 0.0
    z1: complex | None = None  # fitted fundamental of z1 on the window
    d1_err: complex | None = None  # fitted Delta_1 - Delta_hat_1 (observer runs)
    d2_err: complex | None = None
    d1hat: complex | None = None
    prediction: dict | None = None  # linear_prediction with the fitted estimation errors
    saturation: float | None = None  # fraction of window samples with |u| at u_max (valve)

    def ratio(self, key: str) -> float | None:
        if self.metrics is None:
            return None
        ours = self.metrics.get(key)
        paper = PAPER_TABLES[self.controller].get(key)
        if ours is None or paper in (None, 0):
            return None
        return float(ours) / float(paper)

    def ci_half_width(self) -> float | None:
        if self.metrics is None:
            return None
        return 0.5 * (self.metrics["ci_high"] - self.metrics["ci_low"])

    def ci_ratio(self) -> float | None:
        hw = self.ci_half_width()
        p = PAPER_TABLES[self.controller]
        return None if hw is None else hw / (0.5 * (p["ci_high"] - p["ci_low"]))

    def to_json(self) -> dict:
        m = self.metrics or {}
        keys = ("pe", "rmse", "r2", "nse", "rsr", "kurtosis", "ci_low", "ci_high", "n",
                "kb_violations")
        return {
            "variant": self.variant.key,
            "controller": self.controller,
            "status": self.status,
            "message": self.message,
            "window_s": list(self.window) if self.window else None,
            "metrics": {k: _num(m.get(k)) for k in keys} if self.metrics else None,
            "pe_ratio": _num(self.ratio("pe")),
            "rmse_ratio": _num(self.ratio("rmse")),
            "ci_half_width_ratio": _num(self.ci_ratio()),
            "z1_in_phase_m": _num(self.z1.real) if self.z1 is not None else None,
            "z1_quadrature_m": _num(self.z1.imag) if self.z1 is not None else None,
            "predicted_amplitude_m": (_num(self.prediction["amplitude"])
                                      if self.prediction else None),
            "wall_time_s": round(self.wall_s, 3),
        }


def _num(v):
    if v is None:
        return None
    if isinstance(v, bool):
        return v
    if isinstance(v, int | np.integer):
        return int(v)
    f = float(v)
    return f if math.isfinite(f) else None


@dataclass
class SensitivityStudy:
    """All rows plus the settings they were computed under."""

    level: str
    base: Any  # ReproduceSettings of the sensitivity runs
    window: tuple[float, float]
    main_window: tuple[float, float]
    rows: list[SensitivityRow] = field(default_factory=list)
    consistency: dict = field(default_factory=paper_consistency)
    wall_s: float = 0.0

    @property
    def variants(self) -> list[Variant]:
        seen: dict[str, Variant] = {}
        for r in self.rows:
            seen.setdefault(r.variant.key, r.variant)
        return list(seen.values())

    @property
    def controllers(self) -> list[str]:
        return [c for c in CONTROLLERS if any(r.controller == c for r in self.rows)]

    def get(self, key: str, controller: str) -> SensitivityRow | None:
        for r in self.rows:
            if r.variant.key == key and r.controller == controller:
                return r
        return None

    def closest(self, controller: str, key: str = "pe",
                probes: Sequence[str] | None = None) -> SensitivityRow | None:
        """The row of ``controller`` whose ``key`` is closest to the paper (in |log ratio|),
        among rows whose error has the paper's shape (:func:`has_paper_shape`); the default
        row wins ties within 1 %."""
        best, best_d = None, math.inf
        default = self.get("default", controller)
        for r in self.rows:
            if r.controller != controller or (probes and r.variant.probes not in probes):
                continue
            rr = r.ratio(key)
            if rr is None or rr <= 0 or r.status != "ok" or not has_paper_shape(r.metrics):
                continue
            d = abs(math.log(rr))
            if d < best_d - 0.01 or (r is default and d <= best_d + 0.01):
                best, best_d = r, min(d, best_d)
        return best

    def to_json(self) -> dict:
        return {
            "level": self.level,
            "window_s": list(self.window),
            "duration_s": self.base.duration,
            "close_factor": CLOSE_FACTOR,
            "variants": [{"key": v.key, "label": v.label, "probes": v.probes}
                         for v in self.variants],
            "rows": [r.to_json() for r in self.rows],
            "paper_consistency": self.consistency,
            "conclusions": conclusions(self),
            "wall_time_s": round(self.wall_s, 3),
        }

    def write(self, out: Path) -> list[Path]:
        path = Path(out) / "sensitivity.csv"
        with open(path, "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(["variant", "label", "probes", "controller", "status", "window_start_s",
                        "window_end_s", "n", "pe", "pe_paper", "pe_ratio", "rmse",
                        "rmse_ratio", "rsr", "ci_half_width", "ci_half_width_ratio",
                        "predicted_amplitude", "message"])
            for r in self.rows:
                m = r.metrics or {}
                p = PAPER_TABLES[r.controller]
                w.writerow([
                    r.variant.key, r.variant.label, r.variant.probes, r.controller, r.status,
                    _c(r.window[0] if r.window else None), _c(r.window[1] if r.window else None),
                    _c(m.get("n")), _c(m.get("pe")), _c(p["pe"]), _c(r.ratio("pe")),
                    _c(m.get("rmse")), _c(r.ratio("rmse")), _c(m.get("rsr")),
                    _c(r.ci_half_width()), _c(r.ci_ratio()),
                    _c(r.prediction["amplitude"] if r.prediction else None), r.message,
                ])
        return [path]


def _c(v) -> str:
    if v is None:
        return ""
    return repr(float(v)) if isinstance(v, float | np.floating) else str(v)


def _merge_changes(base, changes: Mapping[str, Any]):
    changes = dict(changes)
    if "overrides" in changes:
        merged = {k: dict(v) for k, v in base.overrides.items()}
        for k, v in changes["overrides"].items():
            merged.setdefault(k, {}).update(v)
        changes["overrides"] = merged
    return base.replace(**changes)


def _decimated(result, k: int):
    if k <= 1:
        return result
    from ehss.simulation import Result

    return Result(signals={n: v[::k].copy() for n, v in result.signals.items()},
                  units=dict(result.units), config=result.config, seed=result.seed,
                  version=result.version, status=result.status, message=result.message,
                  stats=result.stats)


def _analyse(row: SensitivityRow, result, scenario) -> None:
    """Fit the fundamentals on the row's window and evaluate the linear prediction."""
    if result is None or row.window is None or row.metrics is None:
        return
    t = result.t
    m = (t >= row.window[0]) & (t <= row.window[1])
    if np.count_nonzero(m) < 8:
        return
    if scenario.plant.input == "valve" and "u" in result:
        umax = scenario.plant.true_params.u_max
        row.saturation = float(np.mean(np.abs(result["u"][m]) >= (1 - 1e-9) * umax))
    f = reference_frequency(scenario)
    row.z1 = fit_phasor(t[m], result["z1"][m], f)
    if scenario.observer is not None and scenario.controller.use_estimates:
        row.d1_err = fit_phasor(t[m], result["Delta1"][m] - result["Delta_hat1"][m], f)
        row.d2_err = fit_phasor(t[m], result["Delta2"][m] - result["Delta_hat2"][m], f)
        row.d1hat = fit_phasor(t[m], result["Delta_hat1"][m], f)
        rate = 1j * 2.0 * math.pi * f * row.d1hat
        row.prediction = linear_prediction(scenario, row.d1_err, row.d2_err, rate)
    elif not scenario.controller.use_estimates:
        row.prediction = linear_prediction(scenario)


def run_sensitivity(settings, level: str = "quick", main=None,
                    progress: Callable[[str], None] | None = None) -> SensitivityStudy:
    """Run every :data:`VARIANTS` entry of ``level`` ('quick' or 'full') for the controllers of
    ``settings`` (a :class:`~ehss.studies.reproduce.ReproduceSettings`).

    ``main`` is the :class:`~ehss.studies.reproduce.Reproduction` of the default runs: rows that
    only score differently reuse its runs (the first 3 s of a 5 s run are the 3 s run).
    """
    from ehss.studies.reproduce import run_many, score

    say = progress or (lambda _m: None)
    t_start = time.perf_counter()
    duration = min(SENS_DURATION, settings.duration)
    base = settings.replace(duration=duration, window=None, label="sensitivity")
    window = base.metric_window()
    main_window = main.window if main is not None else settings.metric_window()
    levels = ("quick",) if level == "quick" else ("quick", "full")
    study = SensitivityStudy(level, base, window, main_window)
    jobs = [(v, name) for v in VARIANTS if v.level in levels
            for name in settings.controllers if v.applies(name)]
    if main is None or main_window == window:
        jobs = [(v, n) for v, n in jobs if v.key != "report_window"]
    n_jobs = len(jobs)

    def settings_of(v: Variant):
        s = base if v.changes is None else _merge_changes(base, v.changes)
        return s.replace(duration=v.duration) if v.duration is not None else s

    def key_of(v: Variant, name: str):
        return (repr(sorted(dict(v.changes or {}).items(), key=str)), v.duration, name)

    # the runs: reuse the default runs where only the scoring differs, run the rest in batches
    need: dict[tuple, tuple] = {}
    invalid: dict[str, str] = {}  # variant key -> why it cannot run under these settings
    for v, name in jobs:
        if v.changes is None and main is not None and name in main.runs:
            continue
        try:
            need.setdefault(key_of(v, name), (settings_of(v), name))
        except ConfigError as exc:  # e.g. Ts not a multiple of a user-chosen dt
            invalid[v.key] = str(exc)
    keys = list(need)
    say(f"sensitivity: {len(keys)} runs of {duration:g} s for {n_jobs} rows ...")
    done_runs = run_many([need[k] for k in keys],
                         progress=lambda d, n: say(f"[sensitivity {d}/{n} runs]"))
    cache = dict(zip(keys, done_runs, strict=True))
    for v, name in jobs:
        if v.key in invalid:
            study.rows.append(SensitivityRow(v, name, None, "not_applicable", invalid[v.key]))
            continue
        s = settings_of(v)
        if v.window == "sens":
            win = s.metric_window()
        elif v.window == "main":
            win = main_window
        elif v.window == "whole":
            win = (0.0, settings.duration if v.changes is None else s.duration)
        else:
            win = (float(v.window[0]), min(float(v.window[1]), s.duration))
        if v.changes is None and main is not None and name in main.runs:
            run = main.runs[name]  # same run: only the scoring differs
            wall = 0.0
        else:
            run = cache[key_of(v, name)]
            wall = run.wall_s
        res = _decimated(run.result, v.decimate) if run.result is not None else None
        metrics = score(res, win, run.scenario.controller.kb)
        if run.ok:
            status, msg = "ok", ""
        elif run.result is None:
            status, msg = "not_started", run.error or ""
        else:
            status, msg = run.result.status, run.error or run.result.message
        if metrics is None and status == "ok":
            status = "no_samples"
        row = SensitivityRow(v, name, metrics if status == "ok" else None, status, msg, win,
                             wall)
        _analyse(row, res, run.scenario)
        study.rows.append(row)
    study.wall_s = time.perf_counter() - t_start
    say(f"sensitivity: {n_jobs} rows in {study.wall_s:.1f} s")
    return study


# ---------------------------------------------------------------------------- conclusions
def _g(v: float | None, digits: int = 3) -> str:
    if v is None or not math.isfinite(v):
        return "n/a"
    return f"{v:.{digits}g}"


def _pct(v: float) -> str:
    return f"{100.0 * v:.2g} %"


def conclusions(study: SensitivityStudy) -> dict[str, list[str]]:
    """Sentences for the report, by topic, generated from the computed rows only."""
    out: dict[str, list[str]] = {}
    ctrls = study.controllers
    cons = study.consistency

    # -- sample count ----------------------------------------------------------------
    ns = [cons[c]["implied_n"] for c in ctrls]
    txt = []
    if ns:
        txt.append(
            "The published CI half-widths and standard deviations (sigma = |CV x mean|, which "
            "equals the RMSE to within "
            f"{_pct(max(abs(cons[c]['sigma_over_rmse'] - 1) for c in ctrls))}) imply "
            "n = (1.96 sigma / half-width)^2 = "
            + ", ".join(f"{c} {cons[c]['implied_n']:.0f}" for c in ctrls)
            + " samples: a 2 s record at 1 kHz (2001 samples)."
        )
    d = study.get("default", ctrls[0]) if ctrls else None
    if d is not None and d.metrics is not None:
        rr = [(c, study.get("default", c)) for c in ctrls]
        rr = [(c, r) for c, r in rr if r is not None and r.metrics is not None]
        if rr:
            txt.append(
                f"With n = {d.metrics['n']} our CI half-width / the paper's equals our RMSE / "
                "the paper's (" + ", ".join(
                    f"{c}: {_g(r.ci_ratio())} vs {_g(r.ratio('rmse'))}" for c, r in rr)
                + "), as it must: once n is fixed the CI carries no information beyond the "
                "RMSE.")
        for key in ("log_500hz", "log_250hz", "log_10khz"):
            rows = [study.get(key, c) for c in ctrls]
            rows = [r for r in rows if r is not None and r.metrics is not None]
            if rows:
                label = rows[0].variant.label
                txt.append(
                    f"{label[0].upper() + label[1:]}: n = {rows[0].metrics['n']}, CI "
                    "half-width ratios " + ", ".join(f"{r.controller} {_g(r.ci_ratio())}"
                                                     for r in rows)
                    + " (they scale as 1/sqrt(n)).")
    out["sample count"] = txt

    # -- start-up transient / window ---------------------------------------------------
    txt = []
    if ctrls:
        txt.append(
            "Every published row is a pure sinusoid: PE/RMSE = "
            + ", ".join(f"{cons[c]['pe_over_rmse']:.3f}" for c in ctrls)
            + " (sqrt(2) = 1.414) and kurtosis "
            + ", ".join(f"{cons[c]['kurtosis']:.4f}" for c in ctrls)
            + " (1.5), so the scored record holds no start-up transient.")
    grow = []
    for c in ctrls:
        d, wr = study.get("default", c), study.get("whole_run", c)
        if d and wr and d.metrics and wr.metrics and d.metrics["pe"] > 0:
            grow.append((c, wr.metrics["pe"] / d.metrics["pe"], wr.metrics["pe"] /
                         wr.metrics["rmse"]))
    if grow:
        txt.append(
            "Scoring the whole run from rest multiplies our PE by "
            + ", ".join(f"{c} {f:.3g} (PE/RMSE {q:.2f})" for c, f, q in grow)
            + ": where the factor is well above 1 the PE is the start-up transient "
            "(z_2(0) = -y_d-dot(0) because the plant starts at rest), which the paper's rows "
            "do not contain.")
    tr = []
    for c in ctrls:
        f2, t2, d = (study.get("first_2s", c), study.get("trajectory_first_2s", c),
                     study.get("default", c))
        if f2 and t2 and d and f2.metrics and t2.metrics and d.metrics:
            tr.append((c, f2.metrics["pe"], t2.metrics["pe"], d.metrics["pe"]))
    if tr:
        txt.append(
            "First 2 s scored, PE from rest vs started on the trajectory vs the steady state: "
            + "; ".join(f"{c} {_g(a)} / {_g(b)} / {_g(s)} m" for c, a, b, s in tr)
            + ". Starting on the trajectory or scoring after the transient gives the same "
            "steady sinusoid; the default keeps the physical start at rest and scores the "
            "last 2 s.")
    out["start-up transient and window"] = txt

    # -- derivative mode -------------------------------------------------------------------
    txt = []
    base_mode = study.base.derivative if isinstance(study.base.derivative, str) else "numeric"
    pairs = []
    for c in ctrls:
        r_d, r_a, r_f = (study.get("default", c), study.get("analytic", c),
                         study.get("filter", c))
        if r_d and r_a and r_d.metrics and r_a.metrics:
            pairs.append((c, r_d, r_a, r_f))
    if pairs:
        txt.append(
            f"PE / paper with {base_mode} vs analytic derivatives: "
            + "; ".join(f"{c} {_g(d.ratio('pe'))} vs {_g(a.ratio('pe'))}"
                        for c, d, a, _ in pairs) + ".")
        closer = [c for c, d, a, _ in pairs
                  if abs(math.log(d.ratio("pe"))) < abs(math.log(a.ratio("pe")))]
        txt.append(
            f"{base_mode.capitalize()} derivatives are closer to the paper for "
            f"{', '.join(closer) if closer else 'no row'}"
            + (f" and analytic ones for {', '.join(c for c, *_ in pairs if c not in closer)}"
               if len(closer) < len(pairs) else "") + ".")
        devs = [abs(f.metrics["pe"] / d.metrics["pe"] - 1) for c, d, a, f in pairs
                if f is not None and f.metrics]
        if devs:
            dev = max(devs)
            txt.append(
                f"The command filter gives the {base_mode} result to within {_pct(dev)}: both "
                "approximate the exact time derivative of alpha_1, alpha_2.")
        preds = [(c, a) for c, d, a, _ in pairs if a.prediction and a.metrics]
        if preds:
            txt.append(
                "The analytic chain rule evaluates x_2-dot on the design model, without the "
                "unknown Delta_1, which feeds (k_2 + k_1 g - theta_2) Delta_tilde_1/theta_1 "
                "into z_3-dot; the linearised error dynamics predict the resulting PE "
                + ", ".join(f"{c} {_g(a.prediction['amplitude'])} m (simulated "
                            f"{_g(a.metrics['pe'])} m)" for c, a in preds) + ".")
    out["virtual-control derivatives"] = txt

    # -- integration step -------------------------------------------------------------
    txt = []
    for key in ("dt_1e-5", "dt_1e-7"):
        devs = []
        for c in ctrls:
            r, d = study.get(key, c), study.get("default", c)
            if r and d and r.metrics and d.metrics:
                devs.append((c, r.metrics["pe"] / d.metrics["pe"] - 1))
        if devs:
            worst = max(devs, key=lambda x: abs(x[1]))
            txt.append(
                f"{study.get(key, devs[0][0]).variant.label}: PE changes by at most "
                f"{_pct(abs(worst[1]))} ({worst[0]}) against dt = {study.base.dt:g} s.")
    out["integration step"] = txt

    # -- sampled law ------------------------------------------------------------------
    txt = []
    fails = [(c, study.get("sampled_1ms", c)) for c in ctrls]
    fails = [(c, r) for c, r in fails if r is not None]
    if fails:
        bad = [c for c, r in fails if r.status != "ok"]
        worse = [(c, r.ratio("pe")) for c, r in fails if r.status == "ok"]
        parts = []
        if bad:
            parts.append(f"stops {', '.join(bad)} (" + "; ".join(
                (r.message.split(':')[0] if r.message else r.status) for c, r in fails
                if r.status != "ok") + ")")
        if worse:
            parts.append("gives PE / paper " + ", ".join(f"{c} {_g(x)}" for c, x in worse))
        txt.append("A law sampled at 1 ms with zero-order hold " + " and ".join(parts)
                   + ": the paper's simulation evaluated its laws continuously (or much "
                   "faster than the bench's 1 kHz).")
    out["law evaluation"] = txt

    # -- Delta_2 sign --------------------------------------------------------------------
    txt = []
    sg = []
    for c in ctrls:
        r, d = study.get("delta2_minus", c), study.get("default", c)
        if r and d and r.metrics and d.metrics:
            sg.append((c, d.metrics["rsr"], r.metrics["rsr"], PAPER_TABLES[c]["rsr"]))
    if sg:
        txt.append(
            "RSR with Delta_2 entering as in (9)/(47) vs as printed in (5) vs the paper: "
            + "; ".join(f"{c} {a:.5f} / {b:.5f} / {p:.4f}" for c, a, b, p in sg)
            + ". RSR - 1 is the in-phase part of the error over the reference amplitude, so "
            "its sign says whether the error adds to y_d or subtracts from it.")
        plain = [(c, a, b, p) for c, a, b, p in sg if c not in ESMO_CONTROLLERS]
        plus = [c for c, a, b, p in plain if (a - 1) * (p - 1) > 0]
        minus = [c for c, a, b, p in plain if (b - 1) * (p - 1) > 0]
        if plain:
            txt.append(
                "Without an observer the sign of RSR - 1 matches the paper for "
                f"{', '.join(plus) or 'no row'} with the (9)/(47) sign and for "
                f"{', '.join(minus) or 'no row'} with the (5) sign"
                + (", so the published signs do not single out one convention"
                   if plus and minus else "")
                + "; the ESMO-based rows barely change (the ESMO estimates Delta_2 whatever "
                "its sign). The derivation's (9)/(47) sign is kept.")
    out["sign of Delta_2"] = txt

    # -- the paper's own rows ---------------------------------------------------------------
    txt = []
    names = {"nse": "NSE", "rsr": "RSR", "r2": "R-squared"}
    for c in ctrls:
        k = cons[c]
        if not k["inconsistent"]:
            continue
        parts = []
        if "nse" in k["inconsistent"]:
            parts.append(f"its NSE implies RMSE = {_g(k['rmse_from_nse'])} m "
                         f"({_g(k['rmse_from_nse_over_rmse'])} x the published RMSE)")
        if "rsr" in k["inconsistent"]:
            parts.append(f"its RSR implies an in-phase error of {_g(abs(k['inphase_from_rsr']))}"
                         f" m ({_g(k['inphase_over_pe'])} x the published PE)")
        if "r2" in k["inconsistent"]:
            parts.append(f"its R-squared implies at least {_g(k['rmse_floor_from_r2'])} m of "
                         "error not explained by a gain on y_d (more than the published RMSE)")
        txt.append(f"{c}: " + "; ".join(parts) + ". "
                   + ", ".join(names[x] for x in k["inconsistent"])
                   + " disagree with the row's own PE and RMSE beyond rounding, so no single "
                   "run can match every cell of it.")
    ok_rows = [c for c in ctrls if not cons[c]["inconsistent"]]
    if ok_rows:
        txt.append("The other rows (" + ", ".join(ok_rows) + ") are consistent within rounding: "
                   "their error is a sinusoid in phase with y_d of amplitude PE = "
                   "|RSR - 1| x 0.01 m.")
    txt.append(
        "mean, median, skewness and CV of a zero-mean periodic error depend on where the "
        "window cuts the sinusoid: the paper's |mean| / RMSE is "
        + ", ".join(f"{cons[c]['mean_over_rmse']:.1e}" for c in ctrls)
        + ", i.e. numerically zero, so their ratios are not meaningful; compare kurtosis "
        "(1.5 for a sinusoid) and the CI half-width.")
    out["the published rows"] = txt

    # -- valve ----------------------------------------------------------------------------
    txt = []
    sat = [(c, study.get("valve", c)) for c in ctrls]
    sat = [(c, r) for c, r in sat if r is not None and r.saturation is not None]
    if sat:
        par = study.base.scenario(sat[0][0]).plant.params
        q_d2 = 2e9 / par.theta5 * 6e4
        q_max = par.Q_r * math.sqrt(par.p_s / par.dp_r) * 6e4
        txt.append(
            "With the servo valve (3)-(4) in the loop the voltage sits at +-u_max for "
            + ", ".join(f"{c} {_pct(r.saturation)}" for c, r in sat)
            + f" of the window: Delta_2 = 2e9 Pa/s alone asks for Q_L = Delta_2/theta_5 = "
            f"{q_d2:.3g} L/min, while the valve delivers at most Q_r sqrt(p_s/Delta p_r) = "
            f"{q_max:.3g} L/min (at p_L = 0). The paper's simulation gives Q_L to the plant "
            "directly, as the default does.")
    out["servo valve"] = txt

    # -- per-row verdict ----------------------------------------------------------------
    txt = ["Closest: the smallest |log(PE ours / paper)| among the rows whose error has the "
           "paper's shape (a steady sinusoid, PE/RMSE within 10 % of sqrt(2)); 'close' means "
           f"within a factor {CLOSE_FACTOR:g}."]
    for c in ctrls:
        best = study.closest(c)
        d = study.get("default", c)
        if best is None or d is None or d.metrics is None:
            continue
        rb, rd = best.ratio("pe"), d.ratio("pe")
        close = 1 / CLOSE_FACTOR <= rb <= CLOSE_FACTOR
        if best is d:
            s = f"{c}: PE / paper = {_g(rd)} by default, and no variant comes closer"
        else:
            s = (f"{c}: PE / paper = {_g(rd)} by default; the closest variant is "
                 f"'{best.variant.label}' at {_g(rb)}")
        s += " (within a factor 1.5)." if close else " (not within a factor 1.5)."
        s += _why(c, study, d)
        txt.append(s)
    out["verdict per row"] = txt
    return out


def _stop_time(message: str) -> str:
    """' at t = ... s' from a simulator message, if it has one."""
    import re

    m = re.search(r"stopped at t = ([0-9.eE+-]+) s", message or "")
    return f" at t = {float(m.group(1)):.3g} s" if m else ""


def _why(c: str, study: SensitivityStudy, d: SensitivityRow) -> str:
    """The reason the numbers give for the default row's distance from the paper."""
    p = PAPER_TABLES[c]
    pred = d.prediction
    if pred is None or d.z1 is None:
        return ""
    amp = PAPER_REFERENCE[0]
    quad = abs(d.z1.imag) / max(abs(d.z1), 1e-300)
    s = (f" Its steady error has a fundamental of {_g(abs(d.z1))} m, "
         f"{100 * quad:.0f} % of it in quadrature with y_d; the "
         f"linearised error dynamics predict {_g(pred['amplitude'])} m.")
    if c in ("BC", "OCNCS"):
        need = p["pe"] / pred["amplitude"]
        if not (1 / CLOSE_FACTOR <= need <= CLOSE_FACTOR):
            s += (f" With the stated gains and Delta_1 = 2 sin(2 pi t), Delta_2 = 2e9 sin(2 pi t)"
                  f" the paper's PE needs {_g(need)} x that input (or k_1 k_2 about {_g(need)} x"
                  " smaller).")
            r = study.get("signs_paper", c)
            if r is not None and r.status != "ok":
                s += (" The printed signs do not help: that run "
                      f"{'diverged' if r.status == 'diverged' else r.status}"
                      f"{_stop_time(r.message)}.")
            s += " The published row is not reachable from the stated law, gains and inputs."
            r = study.get("bc_experiment_gains", c)
            if r is not None and r.metrics is not None:
                s += (f" With the experiment's gains the BC's PE is {_g(r.metrics['pe'])} m "
                      f"({_g(r.ratio('pe'))} x the paper): the BC row scales with the gains.")
    else:
        per2 = pred["per_delta2"]
        need2 = p["pe"] / per2 if per2 > 0 else float("nan")
        d2amp = 2e9
        frac_now = abs(d.d2_err) / d2amp if d.d2_err is not None else float("nan")
        paper_inphase = (p["rsr"] - 1.0) * amp
        s += (f" Its residual is the ESMO's lag: |Delta_2 - Delta_hat_2| = "
              f"{_g(abs(d.d2_err) if d.d2_err is not None else None)} Pa/s "
              f"({_pct(frac_now)} of Delta_2), |Delta_1 - Delta_hat_1| = "
              f"{_g(abs(d.d1_err) if d.d1_err is not None else None)} m/s^2, mostly in "
              f"quadrature. The paper's row is in phase (RSR - 1 = {p['rsr'] - 1:+.4f}, i.e. "
              f"{_g(abs(paper_inphase))} m) and would need an uncompensated in-phase Delta_2 of"
              f" {_g(need2)} Pa/s ({_pct(need2 / d2amp)} of Delta_2), which the stated ESMO "
              "gains do not leave.")
    return s
