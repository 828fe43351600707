"""Tracking-performance metrics of the paper (eq. (59), Tables 2-5)."""

from ehss.metrics.columns import (
    ERROR_STATISTICS_KEYS,
    FIT_KEYS,
    METRIC_LABELS,
    window_metrics,
)
from ehss.metrics.core import (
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

__all__ = [
    "ERROR_STATISTICS_KEYS",
    "FIT_KEYS",
    "METRIC_KEYS",
    "METRIC_LABELS",
    "METRIC_UNITS",
    "bound_violations",
    "coefficient_of_variation",
    "compute_metrics",
    "confidence_interval",
    "kurtosis",
    "mean_error",
    "median_error",
    "nse",
    "peak_error",
    "r_squared",
    "rmse",
    "rsr_hydrology",
    "rsr_std_ratio",
    "skewness",
    "window_metrics",
]
