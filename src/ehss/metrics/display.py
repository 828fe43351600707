"""Compact text and HTML views of ehss objects for terminals and Jupyter.

The objects users hold in a notebook render as small HTML tables through the ``_repr_html_``
protocol that Jupyter, JupyterLab, VS Code and sphinx-gallery call: a
:class:`~ehss.simulation.Result` (status, span, samples, its signals with units and ranges),
a :class:`~ehss.simulation.Scenario` (one row per part, only what differs from the defaults),
the :class:`Metrics` of a run (Tables 2-3 of the paper, with units) and a study's summary
(:class:`ehss.study.StudySummary`). Nothing here imports ehss or a third-party package, so
every layer can use it.

>>> from ehss.metrics.display import html_table
>>> html_table(["a", "b"], [["1", "<2>"]]).count("<tr>")
2
"""

from __future__ import annotations

import dataclasses
import html
import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

__all__ = ["Metrics", "compact_repr", "fmt_value", "html_table"]

_STYLE = ("<style>table.ehss-table{border-collapse:collapse;font-family:monospace;"
          "font-size:12px;margin:0.2em 0}table.ehss-table td,table.ehss-table th"
          "{padding:1px 8px;border-bottom:1px solid #ddd;text-align:left}"
          "table.ehss-table caption{text-align:left;font-weight:bold}</style>")


def fmt_value(v: Any, digits: int = 4) -> str:
    """A number to ``digits`` significant figures (``repr`` for everything else).

    >>> fmt_value(1.23456789e-6), fmt_value(2000.0), fmt_value(True), fmt_value("x")
    ('1.235e-06', '2000', 'True', "'x'")
    """
    if isinstance(v, bool) or v is None:
        return repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v) or math.isinf(v):
            return repr(v)
        return f"{v:.{digits}g}"
    return repr(v)


def html_table(header: Sequence[str], rows: Iterable[Sequence[Any]], *,
               caption: str | None = None) -> str:
    """An HTML table (every cell escaped) in the compact style of ehss's notebook views.

    Parameters
    ----------
    header : sequence of str
        Column titles.
    rows : iterable of sequences
        Cells; each is converted with ``str`` and escaped.
    caption : str, optional
        A one-line caption above the table.

    Returns
    -------
    str
        A ``<style>`` element for the class ``ehss-table``, then
        ``<table class="ehss-table">...</table>``.
    """
    out = [_STYLE, '<table class="ehss-table">']
    if caption:
        out.append(f"<caption>{html.escape(caption)}</caption>")
    out.append("<thead><tr>" + "".join(
        f"<th>{html.escape(str(h))}</th>" for h in header) + "</tr></thead>")
    out.append("<tbody>")
    for row in rows:
        out.append("<tr>" + "".join(
            f"<td>{html.escape(str(c))}</td>" for c in row) + "</tr>")
    out.append("</tbody></table>")
    return "".join(out)


def _default_of(f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:  # type: ignore[misc]
        try:
            return f.default_factory()  # type: ignore[misc]
        except Exception:  # a factory that needs arguments: treat as no default
            return dataclasses.MISSING
    return dataclasses.MISSING


def _same(a: Any, b: Any) -> bool:
    try:
        return bool(a == b)
    except Exception:  # arrays and the like: shown
        return False


def compact_repr(obj: Any, *, always: Iterable[str] = (), digits: int = 4) -> str:
    """``Type(field=value, ...)`` with only the fields that differ from their defaults.

    Nested dataclasses are shown the same way; a :class:`~ehss.signals.Signal` as the sum
    of its terms (``Sine(0.01, 1)``); numbers to ``digits`` significant figures.

    Parameters
    ----------
    obj : object
        Usually a frozen dataclass of ehss (a plant, controller, observer, settings).
    always : iterable of str
        Field names shown even when they hold their default (a controller's gains).
    digits : int
        Significant figures of floats.

    Returns
    -------
    str
        One line.

    Examples
    --------
    >>> from dataclasses import dataclass
    >>> @dataclass(frozen=True)
    ... class P:
    ...     a: float = 1.0
    ...     b: float = 2.0
    >>> compact_repr(P(b=3.0))
    'P(b=3)'
    """
    if obj is None or not dataclasses.is_dataclass(obj) or isinstance(obj, type):
        return fmt_value(obj, digits)
    cls = type(obj)
    if cls.__name__ == "Signal" and hasattr(obj, "terms"):
        if not obj.terms:
            return "0"
        return " + ".join(compact_repr(t, always=_positional(t), digits=digits)
                          for t in obj.terms)
    keep = set(always)
    parts = []
    for f in dataclasses.fields(obj):
        if not f.repr:
            continue
        v = getattr(obj, f.name)
        d = _default_of(f)
        if f.name not in keep and d is not dataclasses.MISSING and _same(v, d):
            continue
        parts.append(f"{f.name}={compact_repr(v, digits=digits)}")
    return f"{cls.__name__}({', '.join(parts)})"


def _positional(term: Any) -> list[str]:
    """The fields of a signal term without a default (always shown)."""
    return [f.name for f in dataclasses.fields(term) if f.default is dataclasses.MISSING
            and f.default_factory is dataclasses.MISSING]  # type: ignore[misc]


class Metrics(dict):
    """The metrics of one run: a ``dict`` (the keys of
    :func:`~ehss.metrics.compute_metrics`) that Jupyter shows as a compact table.

    It compares, serialises (``json.dumps``) and pickles as the plain dict it is; only its
    ``repr`` and ``_repr_html_`` differ: the metrics of Tables 2-3 with their units, to four
    significant figures, and whether |z1| stayed below k_b.

    Examples
    --------
    >>> m = Metrics({"pe": 1.2e-6, "rmse": 5.0e-7, "kb_violations": 0})
    >>> m == {"pe": 1.2e-6, "rmse": 5.0e-7, "kb_violations": 0}
    True
    >>> "<table" in m._repr_html_()
    True
    """

    __slots__ = ()

    def _rows(self) -> list[tuple[str, str, str]]:
        from ehss.metrics.core import METRIC_UNITS

        labels = {"pe": "PE of |z1|", "rmse": "RMSE", "r2": "R-squared", "nse": "NSE",
                  "rsr": "RSR", "mean": "mean", "median": "median", "skewness": "skewness",
                  "kurtosis": "kurtosis", "cv": "CV", "ci_low": "CI low", "ci_high": "CI high",
                  "kb_violations": "k_b violations (samples)", "n": "samples scored"}
        rows = []
        for key, label in labels.items():
            if key in self:
                rows.append((label, fmt_value(self[key]), METRIC_UNITS.get(key, "")))
        return rows

    def __repr__(self) -> str:
        return "Metrics(" + ", ".join(f"{k}={fmt_value(v)}" for k, v in self.items()) + ")"

    def _repr_html_(self) -> str:
        return html_table(["metric", "value", "unit"], self._rows(),
                          caption="Metrics (Tables 2-3)")


def mapping_rows(data: Mapping[str, Any]) -> list[tuple[str, str]]:
    """(key, formatted value) pairs of a mapping, for :func:`html_table`."""
    return [(str(k), fmt_value(v)) for k, v in data.items()]
