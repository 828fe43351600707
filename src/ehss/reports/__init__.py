"""Reports: headless matplotlib figures of run results (no pyplot, no display needed), and the
generic pieces the studies and the ``ehss`` command build their outputs from.

* :mod:`~ehss.reports.plots`: one figure per view of a Result (tracking, error, estimates, ...);
* :mod:`~ehss.reports.plot_kinds`: those views by name, the registry ``Result.plot(kind)``
  looks its kind up in;
* :mod:`~ehss.reports.figures`: composed figures (tracking with a magnified error, estimates
  with the start-up clipped, several runs' errors on a log scale);
* :mod:`~ehss.reports.tables`: number formatting and CSV / JSON / Markdown / HTML / console
  tables;
* :mod:`~ehss.reports.document`: a document as blocks, rendered to Markdown and HTML.

Nothing here knows a study: the paper's report is :mod:`ehss.paper.reproduction_report`.
"""

import importlib

#: Where each name of the package lives; they are imported on first use (PEP 562), so that
#: ``ehss.reports.tables`` and ``ehss.reports.document`` do not import matplotlib (0.3 s, and
#: nothing a process that draws no figure needs).
_WHERE = {
    "figure_comparison": "figures", "figure_estimates": "figures", "figure_tracking": "figures",
    "MAX_POINTS": "plots", "plot_comparison": "plots", "plot_error": "plots",
    "plot_estimates": "plots", "plot_overview": "plots", "plot_tracking": "plots",
    "plot_tracking_and_error": "plots", "save_figure": "plots",
    "plot_kind": "plot_kinds", "register_plot_kind": "plot_kinds",
}

__all__ = list(_WHERE)


def __getattr__(name: str):
    if name in _WHERE:
        value = getattr(importlib.import_module(f"{__name__}.{_WHERE[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_WHERE))
