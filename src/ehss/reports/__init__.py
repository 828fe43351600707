"""Reports: headless matplotlib figures of run results (no pyplot, no display needed)."""

from ehss.reports.plots import (
    MAX_POINTS,
    plot_comparison,
    plot_error,
    plot_estimates,
    plot_overview,
    plot_tracking,
    plot_tracking_and_error,
    save_figure,
)

__all__ = [
    "MAX_POINTS",
    "plot_comparison",
    "plot_error",
    "plot_estimates",
    "plot_overview",
    "plot_tracking",
    "plot_tracking_and_error",
    "save_figure",
]
