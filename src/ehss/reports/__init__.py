"""Reports: headless matplotlib figures of run results (no pyplot, no display needed), and the
generic pieces the studies and the ``ehss`` command build their outputs from.

* :mod:`~ehss.reports.plots`: one figure per view of a Result (tracking, error, estimates, ...);
* :mod:`~ehss.reports.figures`: composed figures (tracking with a magnified error, estimates
  with the start-up clipped, several runs' errors on a log scale);
* :mod:`~ehss.reports.tables`: number formatting and CSV / JSON / Markdown / HTML / console
  tables;
* :mod:`~ehss.reports.document`: a document as blocks, rendered to Markdown and HTML.

Nothing here knows a study: the paper's report is :mod:`ehss.studies.report`.
"""

from ehss.reports.figures import figure_comparison, figure_estimates, figure_tracking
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
    "figure_comparison",
    "figure_estimates",
    "figure_tracking",
    "plot_comparison",
    "plot_error",
    "plot_estimates",
    "plot_overview",
    "plot_tracking",
    "plot_tracking_and_error",
    "save_figure",
]
