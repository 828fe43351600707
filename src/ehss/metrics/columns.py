"""The metrics of :func:`~ehss.metrics.compute_metrics` grouped as the paper's tables print
them (the fit indicators of Tables 2 and 4, the error statistics of Tables 3 and 5), their
column headers, and the metrics of a window that may hold too few samples
(:func:`window_metrics`).
"""

from __future__ import annotations

import numpy as np

from ehss.metrics.core import _MIN_SAMPLES, compute_metrics

__all__ = ["ERROR_STATISTICS_KEYS", "FIT_KEYS", "METRIC_LABELS", "window_metrics"]

#: The fit indicators of (59), in the paper's order (the columns of Tables 2 and 4).
FIT_KEYS: tuple[str, ...] = ("pe", "rmse", "r2", "nse", "rsr")
#: The statistics of the tracking error z1 = y - y_d (the columns of Tables 3 and 5).
ERROR_STATISTICS_KEYS: tuple[str, ...] = (
    "mean", "median", "skewness", "kurtosis", "cv", "ci_low", "ci_high",
)
#: Column headers with units, as the paper prints them.
METRIC_LABELS: dict[str, str] = {
    "pe": "PE of |z1| [m]", "rmse": "RMSE [m]", "r2": "R-squared", "nse": "NSE", "rsr": "RSR",
    "mean": "mean [m]", "median": "median [m]", "skewness": "skewness", "kurtosis": "kurtosis",
    "cv": "CV", "ci_low": "CI low [m]", "ci_high": "CI high [m]",
    "kb_violations": "samples with |z1| >= k_b",
}


def window_metrics(t, y, y_d, window: tuple[float, float], *, kb: float | None = None,
                   ) -> dict | None:
    """:func:`~ehss.metrics.compute_metrics` of ``y`` against ``y_d`` on ``window`` [s], or
    None where fewer than the 3 samples it needs lie in the window (a run that stopped before
    it, say); any other bad input raises as there."""
    ta = np.asarray(t)
    if np.count_nonzero((ta >= window[0]) & (ta <= window[1])) < _MIN_SAMPLES:
        return None
    return compute_metrics(t, y, y_d, kb=kb, window=window)
