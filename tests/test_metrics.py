"""Tests for ehss.metrics (paper Sect. 4.1, eq. (59), Tables 2-3)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from ehss.metrics import (
    METRIC_KEYS,
    METRIC_UNITS,
    bound_violations,
    coefficient_of_variation,
    compute_metrics,
    confidence_interval,
    kurtosis,
    mean_error,
    median_error,
    nse,
    peak_error,
    r_squared,
    rmse,
    rsr_hydrology,
    rsr_std_ratio,
    skewness,
)

ALL_KEYS = {
    "pe",
    "rmse",
    "r2",
    "nse",
    "rsr",
    "rsr_hydrology",
    "mean",
    "median",
    "skewness",
    "kurtosis",
    "cv",
    "ci_low",
    "ci_high",
    "kb_violations",
    "kb_violation_episodes",
    "kb_violation_time",
    "kb_first_violation",
    "n",
    "t_start",
    "t_end",
}


def _sine(amp: float = 0.01, freq: float = 1.0, periods: int = 2, fs: float = 1000.0):
    """Sine over an integer number of periods, periodic sampling (endpoint excluded)."""
    n = int(round(periods * fs / freq))
    t = np.arange(n) / fs
    return t, amp * np.sin(2.0 * np.pi * freq * t)


# ---------------------------------------------------------------------------
# analytic results
# ---------------------------------------------------------------------------


def test_pure_sine_error_moments():
    amp = 3.0e-4
    t, e = _sine(amp=amp, freq=5.0, periods=7, fs=2000.0)
    assert kurtosis(e) == pytest.approx(1.5, abs=1e-6)
    assert abs(skewness(e)) < 1e-9
    assert abs(mean_error(e)) < 1e-15
    assert abs(median_error(e)) < amp * 1e-2
    # RMSE of y = y_d + e against y_d equals the RMS of e = A / sqrt(2).
    y_d = np.cos(2 * np.pi * t)
    assert rmse(y_d + e, y_d) == pytest.approx(amp / math.sqrt(2.0), rel=1e-10)
    assert peak_error(y_d + e, y_d) == pytest.approx(amp, rel=1e-6)


def test_gaussian_kurtosis_is_three():
    rng = np.random.default_rng(12345)
    n = 200_000
    e = rng.normal(0.0, 2.0, n)
    # Std of the sample kurtosis of a Gaussian is sqrt(24/n) ~ 0.011: allow 5 sigma.
    tol = 5.0 * math.sqrt(24.0 / n)
    assert kurtosis(e) == pytest.approx(3.0, abs=tol)
    assert abs(skewness(e)) < 5.0 * math.sqrt(6.0 / n)


def test_moments_match_scipy_population_estimators():
    rng = np.random.default_rng(7)
    e = rng.gamma(2.0, 1.0, 500)  # skewed, leptokurtic
    assert skewness(e) == pytest.approx(stats.skew(e, bias=True), rel=1e-12)
    assert kurtosis(e) == pytest.approx(stats.kurtosis(e, fisher=False, bias=True), rel=1e-12)
    assert median_error(e) == pytest.approx(np.median(e), rel=1e-15)
    assert coefficient_of_variation(e) == pytest.approx(np.std(e, ddof=1) / np.mean(e))


def test_perfect_tracking():
    _, y_d = _sine()
    assert peak_error(y_d, y_d) == 0.0
    assert rmse(y_d, y_d) == 0.0
    assert nse(y_d, y_d) == 1.0
    assert r_squared(y_d, y_d) == pytest.approx(1.0, abs=1e-15)
    assert rsr_std_ratio(y_d, y_d) == 1.0
    assert rsr_hydrology(y_d, y_d) == 0.0


@pytest.mark.parametrize("g", [0.5, 0.9, 1.2176, 2.0, -0.7])
def test_pure_gain(g):
    _, y_d = _sine(amp=0.01, periods=3)
    y = g * y_d
    assert rsr_std_ratio(y, y_d) == pytest.approx(abs(g), rel=1e-12)
    assert r_squared(y, y_d) == pytest.approx(1.0, abs=1e-12)
    assert nse(y, y_d) == pytest.approx(1.0 - (g - 1.0) ** 2, abs=1e-12)
    assert rsr_hydrology(y, y_d) == pytest.approx(abs(g - 1.0), rel=1e-10)
    assert peak_error(y, y_d) == pytest.approx(abs(g - 1.0) * 0.01, rel=1e-6)


@pytest.mark.parametrize("c", [1e-4, -3e-3])
def test_offset(c):
    _, y_d = _sine(amp=0.01)
    y = y_d + c
    var = np.var(y_d)
    assert r_squared(y, y_d) == pytest.approx(1.0, abs=1e-12)
    assert nse(y, y_d) < 1.0
    assert nse(y, y_d) == pytest.approx(1.0 - c**2 / var, rel=1e-12)
    assert rsr_std_ratio(y, y_d) == pytest.approx(1.0, rel=1e-12)
    assert mean_error(y - y_d) == pytest.approx(c, rel=1e-9)
    # Constant error: no spread -> CV = 0/c = 0, CI collapses onto c.
    lo, hi = confidence_interval(y - y_d)
    assert lo == pytest.approx(c, rel=1e-9) and hi == pytest.approx(c, rel=1e-9)


def test_paper_bc_row_consistency():
    # Table 2, BC: PE 0.0022, RMSE 0.0015, RSR 1.2176, NSE 0.9512 for
    # y_d = 0.01 sin(2 pi t) is consistent with y = 1.2176 y_d.
    t, y_d = _sine(amp=0.01, freq=1.0, periods=2, fs=1000.0)
    assert t.size == 2000 and t[-1] == pytest.approx(1.999)
    y = 1.2176 * y_d
    m = compute_metrics(t, y, y_d)
    assert round(m["pe"], 4) == 0.0022
    assert round(m["rmse"], 4) == 0.0015
    assert round(m["rsr"], 4) == 1.2176
    # 1 - 0.2176^2 = 0.9527; the paper's 0.9512 (its y is not a pure gain,
    # R^2 = 0.9996 < 1) agrees to two decimals.
    assert round(m["nse"], 2) == 0.95
    assert m["nse"] == pytest.approx(1.0 - 0.2176**2, abs=1e-9)
    # The hydrology RSR would be ~0.22, far from the paper's ~1 values.
    assert m["rsr_hydrology"] == pytest.approx(0.2176, rel=1e-9)
    assert m["r2"] == pytest.approx(1.0, abs=1e-12)


def test_confidence_interval_half_width_matches_scipy():
    rng = np.random.default_rng(2024)
    n = 2000
    e = rng.normal(-2e-6, 1.5e-3, n)
    lo, hi = confidence_interval(e, level=0.95)
    s = np.std(e, ddof=1)
    expected_half = stats.t.ppf(0.975, n - 1) * s / np.sqrt(n)
    assert (hi - lo) / 2 == pytest.approx(expected_half, rel=1e-12)
    assert (hi + lo) / 2 == pytest.approx(np.mean(e), rel=1e-9, abs=1e-18)
    ref = stats.t.interval(0.95, n - 1, loc=np.mean(e), scale=stats.sem(e))
    assert lo == pytest.approx(ref[0], rel=1e-10)
    assert hi == pytest.approx(ref[1], rel=1e-10)
    # For n ~ 2000 the t quantile is within 0.1 % of the normal 1.96.
    assert stats.t.ppf(0.975, n - 1) / stats.norm.ppf(0.975) == pytest.approx(1.0, abs=1e-3)
    lo90, hi90 = confidence_interval(e, level=0.90)
    assert lo < lo90 < hi90 < hi


def test_the_t_quantile_is_scipy_stats_bit_for_bit():
    # ehss evaluates it by scipy.special (importing scipy.stats costs half a second)
    from ehss.metrics.core import _t_quantile

    for dof in (1, 2, 3, 7, 30, 999, 1999, 2000, 10**5):
        for p in (0.5, 0.9, 0.95, 0.975, 0.995, 0.9995):
            assert _t_quantile(p, dof) == float(stats.t.ppf(p, dof)), (p, dof)


def test_confidence_interval_coverage():
    rng = np.random.default_rng(99)
    reps, n, mu, level = 2000, 15, 0.3, 0.95
    data = rng.normal(mu, 1.0, (reps, n))
    hits = 0
    for row in data:
        lo, hi = confidence_interval(row, level=level)
        hits += lo <= mu <= hi
    cover = hits / reps
    # Binomial std sqrt(0.95*0.05/2000) ~ 0.0049: allow 4 sigma (~0.0195).
    tol = 4.0 * math.sqrt(level * (1 - level) / reps)
    assert abs(cover - level) < tol


def test_rsr_hydrology_identity_random():
    rng = np.random.default_rng(31)
    for _ in range(20):
        n = int(rng.integers(5, 300))
        y_d = rng.normal(rng.normal(), rng.uniform(0.1, 3), n)
        y = y_d * rng.uniform(0.5, 1.5) + rng.normal(0, rng.uniform(0.01, 1.0), n)
        assert rsr_hydrology(y, y_d) == pytest.approx(math.sqrt(1.0 - nse(y, y_d)), rel=1e-10)


def test_r_squared_matches_pearson_and_not_determination():
    rng = np.random.default_rng(5)
    y_d = rng.normal(size=400)
    y = 1.3 * y_d + 0.2 + rng.normal(scale=0.3, size=400)
    r = stats.pearsonr(y_d, y)[0]
    assert r_squared(y, y_d) == pytest.approx(r**2, rel=1e-12)
    # With a gain error the correlation-based R^2 exceeds the NSE (= 1 - SSres/SStot).
    assert r_squared(y, y_d) > nse(y, y_d) + 0.05


def test_metrics_are_symmetric_properties():
    rng = np.random.default_rng(11)
    y_d = rng.normal(size=300)
    y = y_d + rng.normal(scale=0.1, size=300)
    assert rmse(y, y_d) == pytest.approx(rmse(y_d, y))
    assert r_squared(y, y_d) == pytest.approx(r_squared(y_d, y))
    assert 0.0 <= r_squared(y, y_d) <= 1.0
    assert nse(y, y_d) <= 1.0
    assert peak_error(y, y_d) >= rmse(y, y_d)
    # Sign flip of the error: skewness and CV flip, kurtosis is invariant.
    e = rng.gamma(2.0, 1.0, 300)
    assert skewness(-e) == pytest.approx(-skewness(e))
    assert kurtosis(-e) == pytest.approx(kurtosis(e))
    assert coefficient_of_variation(-e) == pytest.approx(-coefficient_of_variation(e))
    # Scale invariance of the shape statistics.
    assert kurtosis(1e-6 * e) == pytest.approx(kurtosis(e), rel=1e-9)


# ---------------------------------------------------------------------------
# degenerate cases
# ---------------------------------------------------------------------------


def test_degenerate_constant_reference_gives_nan():
    y_d = np.full(50, 0.02)
    y = y_d + np.linspace(-1e-3, 1e-3, 50)
    assert math.isnan(nse(y, y_d))
    assert math.isnan(r_squared(y, y_d))
    assert math.isnan(rsr_std_ratio(y, y_d))
    assert math.isnan(rsr_hydrology(y, y_d))
    assert rmse(y, y_d) > 0.0


def test_degenerate_cv_and_moments():
    e = np.array([-1.0, 1.0, -2.0, 2.0])  # mean exactly 0
    assert coefficient_of_variation(e) == math.inf
    assert math.isnan(coefficient_of_variation(np.zeros(5)))
    assert math.isnan(kurtosis(np.ones(5)))
    assert math.isnan(skewness(np.ones(5)))
    assert coefficient_of_variation(np.full(4, 2.0)) == 0.0


# ---------------------------------------------------------------------------
# constraint violations
# ---------------------------------------------------------------------------


def test_bound_violations_hand_made():
    t = np.array([0.0, 0.1, 0.2, 0.3, 0.5, 0.6, 0.7, 0.8, 1.0])
    z = np.array([2.0, 1.0, 0.5, -1.5, 0.2, -0.99, -1.0, 0.0, 3.0])
    # |z| >= 1 at indices 0, 1, 3, 6, 8 -> episodes [0-1], [3], [6], [8]
    r = bound_violations(t, z, kb=1.0)
    assert r["samples"] == 5
    assert r["episodes"] == 4
    # dt to next sample: 0.1 + 0.1 + 0.2 + 0.1, last sample uses previous 0.2.
    assert r["duration"] == pytest.approx(0.1 + 0.1 + 0.2 + 0.1 + 0.2, abs=1e-12)
    assert r["first_time"] == 0.0
    assert isinstance(r["samples"], int) and isinstance(r["episodes"], int)


def test_bound_violations_none_and_all():
    t = np.linspace(0.0, 1.0, 11)
    r = bound_violations(t, np.zeros(11), kb=1e-3)
    assert r == {"samples": 0, "episodes": 0, "duration": 0.0, "first_time": None}
    r = bound_violations(t, np.full(11, -1.0), kb=1e-3)
    assert r["samples"] == 11 and r["episodes"] == 1
    assert r["duration"] == pytest.approx(1.1, abs=1e-12)
    r = bound_violations([0.0], [5.0], kb=1.0)
    assert r == {"samples": 1, "episodes": 1, "duration": 0.0, "first_time": 0.0}


def test_bound_violations_in_compute_metrics_sine():
    # z1 = 2e-3 sin(2 pi t) with kb = 1e-3: |z1| >= kb on 2/3 of each period,
    # in two episodes per period.
    t = np.arange(4000) / 1000.0
    y_d = 0.01 * np.sin(2 * np.pi * t)
    y = y_d + 2e-3 * np.sin(2 * np.pi * t)
    m = compute_metrics(t, y, y_d, kb=1e-3)
    assert m["kb_violation_episodes"] == 8
    assert m["kb_violation_time"] == pytest.approx(4.0 * 2.0 / 3.0, abs=5e-3)
    assert m["kb_first_violation"] == pytest.approx(1.0 / 12.0, abs=1.5e-3)
    assert m["kb_violations"] == pytest.approx(4000 * 2 / 3, abs=10)


# ---------------------------------------------------------------------------
# compute_metrics
# ---------------------------------------------------------------------------


def test_compute_metrics_keys_types_and_consistency():
    rng = np.random.default_rng(3)
    t = np.arange(1000) * 1e-3
    y_d = 0.01 * np.sin(2 * np.pi * t)
    y = y_d + rng.normal(0, 1e-4, t.size) + 1e-5
    m = compute_metrics(t, list(y), tuple(y_d))
    assert set(m) == ALL_KEYS
    assert set(METRIC_KEYS) <= ALL_KEYS and len(METRIC_KEYS) == 13
    assert set(METRIC_UNITS) == ALL_KEYS
    assert METRIC_UNITS["pe"] == "m" and METRIC_UNITS["kb_violation_time"] == "s"
    assert METRIC_UNITS["nse"] == "-"
    for k, v in m.items():
        if k == "kb_first_violation":
            assert v is None
        elif k in {"kb_violations", "kb_violation_episodes", "n"}:
            assert type(v) is int
        else:
            assert type(v) is float, k
    e = y - y_d
    assert m["pe"] == peak_error(y, y_d)
    assert m["rmse"] == rmse(y, y_d)
    assert m["r2"] == r_squared(y, y_d)
    assert m["nse"] == nse(y, y_d)
    assert m["rsr"] == rsr_std_ratio(y, y_d)
    assert m["rsr_hydrology"] == rsr_hydrology(y, y_d)
    assert m["mean"] == mean_error(e)
    assert m["median"] == median_error(e)
    assert m["skewness"] == skewness(e)
    assert m["kurtosis"] == kurtosis(e)
    assert m["cv"] == coefficient_of_variation(e)
    assert (m["ci_low"], m["ci_high"]) == confidence_interval(e)
    assert (m["kb_violations"], m["kb_violation_episodes"], m["kb_violation_time"]) == (0, 0, 0.0)
    assert m["n"] == 1000 and m["t_start"] == 0.0 and m["t_end"] == pytest.approx(0.999)
    m99 = compute_metrics(t, y, y_d, ci_level=0.99)
    assert m99["ci_low"] < m["ci_low"] < m["ci_high"] < m99["ci_high"]


def test_compute_metrics_window():
    t = np.arange(3000) / 1000.0
    y_d = 0.01 * np.sin(2 * np.pi * t)
    # Large error only before t = 1 s: the window [1, 2.999] must exclude it.
    y = y_d + np.where(t < 1.0, 5e-3, 1e-4 * np.sin(2 * np.pi * t))
    full = compute_metrics(t, y, y_d, kb=1e-3)
    win = compute_metrics(t, y, y_d, kb=1e-3, window=(1.0, 2.999))
    assert full["kb_violations"] == 1000 and full["kb_first_violation"] == 0.0
    assert win["n"] == 2000
    assert win["t_start"] == 1.0 and win["t_end"] == 2.999
    assert win["pe"] == pytest.approx(1e-4, rel=1e-5)
    assert win["kb_violations"] == 0 and win["kb_first_violation"] is None
    # Inclusive bounds.
    m = compute_metrics(t, y, y_d, window=(t[10], t[12]))
    assert m["n"] == 3


# ---------------------------------------------------------------------------
# input validation
# ---------------------------------------------------------------------------


def test_bad_lengths():
    with pytest.raises(ValueError, match=r"same length.*len\(y\)=3.*len\(y_d\)=4"):
        rmse([1, 2, 3], [1, 2, 3, 4])
    with pytest.raises(ValueError, match=r"len\(t\)=5"):
        compute_metrics(np.arange(5.0), np.zeros(4), np.zeros(4))
    with pytest.raises(ValueError, match=r"t and z1 must have the same length"):
        bound_violations([0.0, 1.0], [0.0], kb=1.0)


def test_non_finite():
    y = np.zeros(10)
    y[4] = np.nan
    y[7] = np.inf
    with pytest.raises(ValueError, match=r"^y contains 2 non-finite.*index 4"):
        nse(y, np.zeros(10))
    with pytest.raises(ValueError, match=r"^y_d contains 1 non-finite.*index 0"):
        compute_metrics(np.arange(3.0), np.zeros(3), [np.inf, 0, 0])
    with pytest.raises(ValueError, match=r"^e contains"):
        kurtosis([1.0, np.nan])


def test_empty_and_shape():
    with pytest.raises(ValueError, match=r"^y is empty"):
        peak_error([], [])
    with pytest.raises(ValueError, match=r"^e is empty"):
        confidence_interval([])
    with pytest.raises(ValueError, match=r"y must be 1-D"):
        rmse(np.zeros((2, 2)), np.zeros(4))
    with pytest.raises(ValueError, match=r"y_d must be a numeric"):
        rmse([1.0], ["a"])
    with pytest.raises(ValueError, match=r"at least 3 samples"):
        compute_metrics([0.0, 1.0], [0.0, 1.0], [0.0, 1.0])


@pytest.mark.parametrize("kb", [0.0, -1e-3, float("nan"), float("inf")])
def test_bad_kb(kb):
    t = np.arange(5.0)
    with pytest.raises(ValueError, match=r"kb must be a finite number > 0"):
        compute_metrics(t, t, t, kb=kb)
    with pytest.raises(ValueError, match=r"kb must be a finite number > 0"):
        bound_violations(t, t, kb=kb)


@pytest.mark.parametrize("level", [0.0, 1.0, 1.5, -0.1])
def test_bad_level(level):
    with pytest.raises(ValueError, match=r"level must be in the open interval"):
        confidence_interval([1.0, 2.0, 3.0], level=level)
    with pytest.raises(ValueError, match=r"level must be in the open interval"):
        compute_metrics(np.arange(3.0), np.zeros(3), np.arange(3.0), ci_level=level)


def test_bad_window():
    t = np.arange(100) / 100.0
    y_d = np.sin(t)
    with pytest.raises(
        ValueError, match=r"window \(0\.5, 0\.51\) selects 2 sample\(s\).*spans t = \[0\.0, 0\.99\]"
    ):
        compute_metrics(t, y_d, y_d, window=(0.5, 0.51))
    with pytest.raises(ValueError, match=r"window \(5\.0, 6\.0\) selects 0 sample"):
        compute_metrics(t, y_d, y_d, window=(5.0, 6.0))
    with pytest.raises(ValueError, match=r"t0 <= t1"):
        compute_metrics(t, y_d, y_d, window=(0.8, 0.2))
    with pytest.raises(ValueError, match=r"pair \(t0, t1\) of numbers or None"):
        compute_metrics(t, y_d, y_d, window=(0.1, 0.2, 0.3))


def test_open_window_ends():
    t = np.arange(100) / 100.0
    y_d = np.sin(2 * np.pi * t)
    y = y_d + np.where(t < 0.5, 1.0, 0.0)
    assert compute_metrics(t, y, y_d, window=(0.5, None))["pe"] == 0.0
    assert compute_metrics(t, y, y_d, window=(None, 0.49))["pe"] == 1.0


def test_non_increasing_time():
    with pytest.raises(ValueError, match=r"t must be strictly increasing; t\[1\]"):
        compute_metrics([0.0, 1.0, 1.0, 2.0], np.zeros(4), np.arange(4.0))
