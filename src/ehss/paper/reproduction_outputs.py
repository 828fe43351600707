"""The files and console text of a reproduction: ``results.json``, ``table2.csv`` and
``table3.csv`` (ours, the paper's and their ratio per metric), Figs 3-7 and the overlay of the
tracking errors, and Tables 2-3 as text (:func:`format_tables`).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ehss.paper.published import KEY_LABELS, PAPER_KB_HELD, PAPER_TABLES, TABLE2_KEYS, TABLE3_KEYS
from ehss.paper.reproduction import Reproduction
from ehss.paper.settings import converged_text
from ehss.reports.tables import fmt, text_table, write_csv, write_json

__all__ = [
    "COMPARISON_STEM",
    "FIGURE_NUMBERS",
    "figure_stem",
    "format_tables",
    "make_figures",
    "table_cells",
    "write_results_json",
    "write_tables",
]

#: The paper's figure of each controller's tracking performance (simulation study).
FIGURE_NUMBERS: dict[str, int] = {"BC": 3, "OCNCS": 4, "ESMO-RABC": 5, "ESMO-OCNCS": 6}


def figure_stem(number: int, what: str) -> str:
    """The one naming style of every figure file: ``fig<number>_<what>``, lower case, words
    joined by hyphens (``fig5_esmo-rabc``, ``fig7_esmo-estimates``), as the experimental
    study's ``fig11_esmo-rabc``."""
    return f"fig{number}_{what.lower().replace('_', '-').replace(' ', '-')}"


#: The stem of the overlay of every controller's tracking error (no figure number in the
#: paper; hyphens as in :func:`figure_stem`).
COMPARISON_STEM = "tracking-errors"

def write_results_json(rep: Reproduction, out: Path) -> Path:
    """``results.json``: :meth:`Reproduction.to_json`."""
    return write_json(out / "results.json", rep.to_json())


def write_tables(rep: Reproduction, out: Path) -> list[Path]:
    """table2.csv and table3.csv: one row per controller, ours / paper / ratio per metric."""
    paths = []
    for fname, keys in (("table2.csv", TABLE2_KEYS + ("kb_violations",)),
                        ("table3.csv", TABLE3_KEYS)):
        header = ["controller"]
        for k in keys:
            header += [k, f"{k}_paper", f"{k}_ratio"]
        header += ["n", "window_start_s", "window_end_s", "kb_held_whole_run", "status"]
        # the converged continuous-time value of each cell and ours - converged (empty when
        # not computed: --no-converged, or a sampled or Radau study)
        for k in keys:
            header += [f"{k}_converged", f"{k}_minus_converged"]
        lines = []
        for name in rep.settings.controllers:
            row = rep.row(name)
            line: list[Any] = [name]
            for k in keys:
                line += [row["metrics"][k], row["paper"][k], row["ratio"][k]]
            extra = row["extra_metrics"]
            line += [extra.get("n"), extra.get("t_start"), extra.get("t_end"),
                     row["kb_held_whole_run"], row["status"]]
            conv = row.get("converged")
            for k in keys:
                line += ([conv["metrics"][k], conv["difference"][k]] if conv else [None, None])
            lines.append(line)
        paths.append(write_csv(out / fname, header, lines))
    return paths


def make_figures(rep: Reproduction, out: Path) -> dict[str, list[Path]]:
    """Figs 3-6 (tracking and error with +-k_b, plus a zoom of the error), Fig 7 (ESMO
    estimates of the ESMO-based OCNCS) and an overlay of the four tracking errors."""
    from ehss.reports.figures import figure_comparison, figure_estimates, figure_tracking

    figs: dict[str, list[Path]] = {}
    results = {}
    for name, run in rep.runs.items():
        if run.result is None or len(run.result) < 2:
            continue
        results[name] = run.result
        num = FIGURE_NUMBERS[name]
        fig = figure_tracking(run.result, name, rep.window, figure_number=num,
                              paper_pe=PAPER_TABLES[name]["pe"])
        figs[f"fig{num}"] = _save(fig, out / figure_stem(num, name))
    est = rep.runs.get("ESMO-OCNCS")
    if est is not None and est.result is not None and len(est.result) >= 2:
        fig = figure_estimates(est.result, "ESMO-OCNCS", figure_number=7)
        figs["fig7"] = _save(fig, out / figure_stem(7, "esmo-estimates"))
    if len(results) > 1:
        count = "four" if len(results) == 4 else str(len(results))
        fig = figure_comparison(results, rep.window,
                                {n: PAPER_TABLES[n]["pe"] for n in results},
                                title=f"Tracking error magnitude of the {count} controllers")
        figs["comparison"] = _save(fig, out / COMPARISON_STEM)
    return figs


def _save(fig, stem: Path) -> list[Path]:
    from ehss.reports.plots import save_figure  # (matplotlib: only where figures are drawn)

    return save_figure(fig, stem, ("png", "svg"))


# ------------------------------------------------------------------------ console tables
def table_cells(rep: Reproduction, keys: Sequence[str]) -> list[tuple[str, list[list[str]]]]:
    """Per controller, three rows (ours, paper, ratio) of formatted cells for ``keys``, and
    two more (converged, difference = ours - converged) where the converged rows exist."""
    out = []
    for name in rep.settings.controllers:
        row = rep.row(name)
        ours = [fmt(row["metrics"][k], k) for k in keys]
        paper = [fmt(row["paper"][k], k) for k in keys]
        rat = [f"{row['ratio'][k]:.4g}" if row["ratio"][k] is not None else "-"
               for k in keys]
        rows = [ours, paper, rat]
        conv = row.get("converged")
        if conv is not None:
            rows.append([fmt(conv["metrics"][k], k) for k in keys])
            rows.append([f"{conv['difference'][k]:+.3g}" if conv["difference"][k] is not None
                         else "-" for k in keys])
        out.append((name, rows))
    return out


def format_tables(rep: Reproduction) -> str:
    """Tables 2 and 3 as text: each cell holds our value, the paper's and their ratio."""
    w = rep.window
    lines = []
    n_by = {name: (rep.metrics[name] or {}).get("n") for name in rep.settings.controllers}
    ns = sorted({v for v in n_by.values() if v is not None})
    n_txt = ", ".join(str(v) for v in ns) if ns else "-"
    for title, keys in (("Table 2: performance indicators", TABLE2_KEYS),
                        ("Table 3: statistics of the tracking error z1 = y - y_d",
                         TABLE3_KEYS)):
        lines.append(f"{title}  (window {w[0]:g}-{w[1]:g} s, n = {n_txt} samples)")
        head = ["controller", ""] + [KEY_LABELS[k] for k in keys]
        if keys is TABLE2_KEYS:
            head.append("|z1| < k_b whole run")
        rows = [head]
        per = 3
        for name, cells in table_cells(rep, keys):
            per = len(cells)
            extra = []
            if keys is TABLE2_KEYS:
                held = rep.runs[name].kb_held
                pk = PAPER_KB_HELD.get(name)
                conv = rep.converged.get(name)
                extra = [[fmt(held)], [fmt(pk)], [""],
                         [fmt(conv.run.kb_held if conv and conv.run else None)], [""]]
            for j, (label, part) in enumerate(zip(
                    ("ours", "paper", "ratio", "converged", "difference"), cells, strict=False)):
                rows.append([name if j == 0 else "", label] + part
                            + (extra[j] if extra else []))
        # a rule under the header and under each controller's rows
        lines += text_table(rows, rule_after=lambda j, per=per: j % per == 0)
        lines.append("")
    if rep.converged:
        lines.append("converged: the continuous-time closed loop, by "
                     f"{converged_text(rep.settings)}; difference: the fixed-step RK4 row "
                     "minus converged")
    for name in rep.failed:
        lines.append(f"{name} did not finish: {rep.runs[name].error}")
    return "\n".join(lines).rstrip() + "\n"
