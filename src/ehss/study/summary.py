"""A study's answer per controller as one compact table, for a notebook or a terminal.

:func:`summarize` reads a study folder (or takes its table) and returns a
:class:`StudySummary`, which Jupyter renders as HTML (``_repr_html_``) and a terminal as text.
Its numbers are :func:`ehss.study.report.summary`'s, the first table of the study's report.
"""

from __future__ import annotations

import math

__all__ = ["StudySummary", "summarize"]


def _g(v, digits=3) -> str:
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else \
        f"{v:.{digits}g}"


class StudySummary:
    """A study's answer per controller: runs, runs finished, the share that held
    |z1| < k_b with its 95 % Wilson interval, and the median and 95th percentile of PE and
    RMSE (the first table of the study's report).

    Parameters
    ----------
    rows : list of dict
        :func:`ehss.study.report.summary`'s rows, one per controller.
    name : str, optional
        The study's name.

    Notes
    -----
    ``repr`` is a text table and ``_repr_html_`` an HTML one (Jupyter shows it);
    :meth:`to_pandas` gives the numbers as a DataFrame.
    """

    _HEADER = ("controller", "runs", "finished", "P(|z1| < k_b)", "95 % Wilson",
               "PE median [m]", "PE p95 [m]", "RMSE median [m]", "RMSE p95 [m]")

    def __init__(self, rows: list[dict], name: str | None = None):
        self.rows = rows
        self.name = name

    def _cells(self) -> list[list[str]]:
        out = []
        for r in self.rows:
            lo, hi = r["wilson"]
            pe, rm = r.get("pe") or {}, r.get("rmse") or {}
            out.append([str(r["controller"]), str(r["runs"]), str(r["finished"]), _g(r["p"]),
                        f"[{_g(lo)}, {_g(hi)}]", _g(pe.get(0.5)), _g(pe.get(0.95)),
                        _g(rm.get(0.5)), _g(rm.get(0.95))])
        return out

    def __repr__(self) -> str:
        cells = [list(self._HEADER), *self._cells()]
        widths = [max(len(row[i]) for row in cells) for i in range(len(self._HEADER))]
        lines = ["  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)).rstrip()
                 for row in cells]
        title = f"StudySummary({self.name!r})" if self.name else "StudySummary"
        return "\n".join([title, *lines])

    def _repr_html_(self) -> str:
        from ehss.metrics.display import html_table

        cap = f"Study {self.name!r}" if self.name else "Study"
        return html_table(self._HEADER, self._cells(), caption=cap)

    def to_pandas(self):
        """The table as a pandas DataFrame, one row per controller (numbers, not text)."""
        import pandas as pd

        recs = []
        for r in self.rows:
            pe, rm = r.get("pe") or {}, r.get("rmse") or {}
            recs.append({"controller": r["controller"], "runs": r["runs"],
                         "finished": r["finished"], "p_kb_held": r["p"],
                         "wilson_low": r["wilson"][0], "wilson_high": r["wilson"][1],
                         "pe_median": pe.get(0.5), "pe_p95": pe.get(0.95),
                         "rmse_median": rm.get(0.5), "rmse_p95": rm.get(0.95)})
        return pd.DataFrame.from_records(recs)


def summarize(study) -> StudySummary:
    """The per-controller summary of a study.

    Parameters
    ----------
    study : str, os.PathLike or pandas.DataFrame
        A study folder (read with :func:`ehss.study.load_study`) or its table.

    Returns
    -------
    StudySummary
        One row per controller, in the order the table first names them.

    Examples
    --------
    >>> import pandas as pd
    >>> df = pd.DataFrame({"controller": ["A", "A"], "status": ["ok", "ok"],
    ...                    "kb_held": [True, False], "pe": [1e-6, 2e-6], "rmse": [1e-7, 2e-7]})
    >>> summarize(df).rows[0]["kb_held"]
    1
    """
    import pandas as pd

    from ehss.study.report import summary

    if isinstance(study, pd.DataFrame):
        df = study
    else:
        from ehss.study.run import load_study

        df = load_study(study)
    labels = list(dict.fromkeys(df["controller"].tolist()))
    return StudySummary(summary(df, labels), name=df.attrs.get("study"))
