r"""What the numbers of the sensitivity study mean: the paper's rows read against each other
(:func:`paper_consistency`), the fundamental of a logged signal (:func:`fit_phasor`), whether an
error has the paper's shape (:func:`has_paper_shape`), and the steady-state response of the
linearised tracking-error dynamics (:func:`linear_prediction`).

:func:`paper_consistency` reads each published row against itself: PE/RMSE (sqrt(2) for a pure
sinusoid), kurtosis (1.5 for a sinusoid), the sample count n implied by the CI half-width and
the standard deviation CV * mean (half-width = t sigma / sqrt(n)), the in-phase error implied
by RSR - 1, and the RMSE implied by the NSE.

:func:`linear_prediction` takes the lumped uncertainties (or the ESMO's estimation errors) as
input at the reference frequency. For the BC/RABC (quadratic Lyapunov function) and the OCNCS
(31) (barrier linearised at z_1 = 0, where alpha_1 = -k_1 k_b^2 z_1 + y_d-dot and the barrier
term is z_1/k_b^2) with exact virtual-control derivatives:

.. math::

    \dot z_1 = -c_1 z_1 + z_2, \quad
    \dot z_2 = -c_2 z_1 - k_2 z_2 + \theta_1 z_3 + \tilde\Delta_1, \quad
    \dot z_3 = -\theta_1 z_2 - k_3 z_3 + \tilde\Delta_2 + e_\alpha

with :math:`(c_1, c_2) = (k_1, 1)` (BC) or :math:`(k_1 k_b^2, 1/k_b^2)` (OCNCS). The analytic
chain rule evaluates x_2-dot on the design model, without the unknown :math:`\tilde\Delta_1`,
which leaves :math:`e_\alpha = (k_2 + k_1 g - \theta_2) \tilde\Delta_1/\theta_1` (g = 1, or
k_b^2 for the OCNCS), plus :math:`\dot{\hat\Delta}_1/\theta_1` when ``estimate_rate`` is off;
numeric and filtered derivatives give :math:`e_\alpha \approx 0`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping

import numpy as np

from ehss.paper.published import PAPER_REFERENCE, PAPER_TABLES

__all__ = [
    "CLOSE_FACTOR",
    "fit_phasor",
    "has_paper_shape",
    "linear_prediction",
    "paper_consistency",
    "reference_frequency",
]

#: A value "matches" the paper when ours/paper lies within [1/CLOSE_FACTOR, CLOSE_FACTOR].
CLOSE_FACTOR = 1.5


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
    """Steady-state z_1 phasor of the linearised error dynamics (see the module docstring).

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
