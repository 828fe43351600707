"""Number formatting and table writing: the one place that decides how a number reads in a
console table, a CSV cell, a JSON value, a Markdown or an HTML table.

Used by the ``ehss`` command and by the studies; it knows nothing of either (no metric
names beyond the few whose values sit near 1, see :data:`SIX_DECIMALS`).

Formatting (text for people):

* :func:`fmt`: ``None`` -> ``'-'``, bools as yes/no, integers as they are, other numbers with
  4 significant digits (6 decimals for the keys of :data:`SIX_DECIMALS` near 1);
* :func:`fmt_sig`, :func:`fmt_pct`, :func:`fmt_ratio`: the short forms used in sentences.

Values for files:

* :func:`csv_cell`: ``''`` for ``None``, ``true``/``false``, floats in full (``repr``);
* :func:`json_num` / :func:`json_safe`: NaN and infinity become ``null`` (strict JSON has
  neither), NumPy scalars become Python numbers.

Tables: :func:`write_csv`, :func:`write_json`, :func:`markdown_table`, :func:`html_table` and
:func:`text_table` (aligned columns for the console).
"""

from __future__ import annotations

import csv
import html
import json
import math
from collections.abc import Callable, Collection, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ehss.outputs import atomic_file, write_text_atomic

__all__ = [
    "SIX_DECIMALS",
    "csv_cell",
    "fmt",
    "fmt_pct",
    "fmt_ratio",
    "fmt_sig",
    "html_table",
    "json_num",
    "json_safe",
    "markdown_table",
    "text_table",
    "write_csv",
    "write_json",
]

#: Keys whose values sit near 1 (fit indicators, a sinusoid's kurtosis of 1.5): printed with 6
#: decimals when between 0.5 and 2, where 4 significant digits would hide every difference.
SIX_DECIMALS = frozenset({"r2", "nse", "rsr", "kurtosis"})


# ------------------------------------------------------------------------- formatting
def fmt(v: Any, key: str = "") -> str:
    """A value for a table cell: ``'-'`` for None, yes/no, integers as is, 4 significant
    digits otherwise (6 decimals for a ``key`` of :data:`SIX_DECIMALS` between 0.5 and 2)."""
    if v is None:
        return "-"
    if isinstance(v, bool | np.bool_):
        return "yes" if v else "no"
    if isinstance(v, int | np.integer):
        return str(int(v))
    x = float(v)
    if not math.isfinite(x):
        return str(x)
    if key in SIX_DECIMALS and 0.5 < abs(x) < 2:
        return f"{x:.6f}"
    return f"{x:.4g}"


def fmt_sig(v: float | None, digits: int = 3) -> str:
    """``digits`` significant digits, ``'n/a'`` for None or a non-finite value."""
    if v is None or not math.isfinite(v):
        return "n/a"
    return f"{v:.{digits}g}"


def fmt_pct(v: float) -> str:
    """A fraction as a percentage with 2 significant digits (0.0123 -> '1.2 %')."""
    return f"{100.0 * v:.2g} %"


def fmt_ratio(v: float | None) -> str:
    """A ratio as 'x1.23' (3 significant digits), ``'-'`` for None."""
    return "-" if v is None else f"x{float(v):.3g}"


# ------------------------------------------------------------------ values for files
def csv_cell(v: Any) -> str:
    """A CSV cell: '' for None, true/false, floats in full (repr), anything else as str."""
    if v is None:
        return ""
    if isinstance(v, bool | np.bool_):
        return "true" if v else "false"
    if isinstance(v, float | np.floating):
        return repr(float(v))
    return str(v)


def json_num(v: Any) -> Any:
    """A JSON-safe number: NaN/inf become None (strict JSON has neither), NumPy scalars become
    Python ones; anything that is not a number is returned as is."""
    if isinstance(v, bool) or v is None:
        return v
    if isinstance(v, np.bool_):
        return bool(v)
    if isinstance(v, int | np.integer):
        return int(v)
    if isinstance(v, float | np.floating):
        f = float(v)
        return f if math.isfinite(f) else None
    return v


def json_safe(data: Any) -> Any:
    """``data`` with every number passed through :func:`json_num` (mappings, lists and tuples
    followed; tuples become lists)."""
    if isinstance(data, Mapping):
        return {k: json_safe(v) for k, v in data.items()}
    if isinstance(data, list | tuple):
        return [json_safe(v) for v in data]
    return json_num(data)


# ----------------------------------------------------------------------------- tables
def write_csv(path: str | Path, header: Sequence[str], rows: Iterable[Sequence[Any]]) -> Path:
    """Write a CSV file, every cell through :func:`csv_cell`; returns the path."""
    path = Path(path)
    with atomic_file(path) as tmp, open(tmp, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for row in rows:
            w.writerow([csv_cell(c) for c in row])
    return path


def write_json(path: str | Path, data: Any) -> Path:
    """Write ``data`` as strict JSON (through :func:`json_safe`, indented by 2, a newline at the
    end); returns the path."""
    return write_text_atomic(path, json.dumps(json_safe(data), indent=2, allow_nan=False) + "\n")


def _md_escape(text: str) -> str:
    return text.replace("|", "\\|")


def markdown_table(header: Sequence[str], rows: Iterable[Sequence[str]],
                   bold: Collection[tuple[int, int]] = ()) -> str:
    """A Markdown table (no newline at the end); ``bold`` holds the (row, column) cells to set
    in bold. A ``|`` inside a cell is escaped."""
    lines = ["| " + " | ".join(_md_escape(h) for h in header) + " |",
             "|" + "|".join("---" for _ in header) + "|"]
    for i, r in enumerate(rows):
        cells = [f"**{_md_escape(c)}**" if (i, j) in bold else _md_escape(c)
                 for j, c in enumerate(r)]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def html_table(header: Sequence[str], rows: Iterable[Sequence[str]],
               bold: Collection[tuple[int, int]] = ()) -> str:
    """An HTML table (every cell escaped); the ``bold`` cells get ``class="best"``."""
    esc = html.escape
    head = "".join(f"<th>{esc(h)}</th>" for h in header)
    body = []
    for i, r in enumerate(rows):
        cells = "".join(
            f'<td class="best">{esc(c)}</td>' if (i, j) in bold else f"<td>{esc(c)}</td>"
            for j, c in enumerate(r))
        body.append(f"<tr>{cells}</tr>")
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def text_table(rows: Sequence[Sequence[str]],
               rule_after: Callable[[int], bool] = lambda j: j == 0) -> list[str]:
    """Rows (the first one the header) as left-aligned columns two spaces apart, trailing
    blanks stripped; a line of dashes follows each row ``j`` for which ``rule_after(j)``."""
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = []
    for j, r in enumerate(rows):
        lines.append("  ".join(c.ljust(widths[i]) for i, c in enumerate(r)).rstrip())
        if rule_after(j):
            lines.append("  ".join("-" * w for w in widths))
    return lines
