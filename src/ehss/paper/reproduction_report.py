"""The reproduction report: a self-contained HTML / Markdown document built from a
:class:`~ehss.paper.reproduction.Reproduction`.

Every number and every sentence of explanation in the report comes from the reproduction
object (the runs, their metrics and :func:`ehss.paper.unstated_choices.conclusions`); nothing
measured is typed into this module. The document is built as a list of blocks
(:class:`~ehss.reports.document.Block`) and rendered twice, to Markdown (figures linked) and to
HTML (figures embedded, so the file stands alone).
"""

from __future__ import annotations

import datetime as _dt
import math
from pathlib import Path
from typing import TYPE_CHECKING

from ehss._version import __version__
from ehss.outputs import write_text_atomic
from ehss.paper.published import KEY_LABELS, PAPER_KB_HELD, TABLE2_KEYS, TABLE3_KEYS
from ehss.paper.runs import stop_time_text
from ehss.paper.settings import converged_text
from ehss.paper.unstated_choices.analysis import CLOSE_FACTOR
from ehss.paper.unstated_choices.conclusions import conclusions
from ehss.paper.unstated_choices.rows import SensitivityRow
from ehss.reports.document import Block, render_html, render_markdown
from ehss.reports.tables import fmt, fmt_ratio

if TYPE_CHECKING:  # pragma: no cover
    from ehss.paper.reproduction import Reproduction

__all__ = ["build_document", "write_report"]


def build_document(rep: Reproduction) -> list[Block]:
    """The report as blocks (see the module docstring)."""
    s = rep.settings
    w = rep.window
    doc: list[Block] = []
    add = doc.append
    add(Block("h1", "ehss: reproduction of the simulation study (Sect. 4, Tables 2-3, "
                    "Figs 3-7)"))
    stamp = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    add(Block("p", f"ehss {__version__}, generated {stamp}"
                   + (f" by `{rep.command}`" if rep.command else "") + ". Wall time "
                   f"{rep.wall_s:.1f} s (" + ", ".join(f"{k} {v:.1f} s"
                                                       for k, v in rep.timings.items()) + ")."))

    add(Block("toc"))  # filled in from the h2 and h3 headings by the renderers

    # -- summary --------------------------------------------------------------------------
    add(Block("h2", "Summary"))
    items = []
    for name in s.controllers:
        row = rep.row(name)
        m, p = row["metrics"], row["paper"]
        held = row["kb_held_whole_run"]
        items.append(
            f"{name}: PE = {fmt(m['pe'])} m vs {fmt(p['pe'])} m in the paper "
            f"({fmt_ratio(row['ratio']['pe'])}); |z1| < k_b over the whole run: {fmt(held)} "
            f"(paper: {fmt(PAPER_KB_HELD.get(name))}); status {row['status']}"
            + (f" - {row['message']}" if row["message"] else ""))
    add(Block("ul", items=items))

    # -- conditions -------------------------------------------------------------------------
    add(Block("h2", "Conditions (the choices the paper does not state)"))
    a = s.assumptions()
    rows = [
        ["integration", f"{a['integration']['method']}, dt = {s.dt:g} s, law "
                        f"{a['integration']['law_evaluation']}"],
        ["simulated time", f"{s.duration:g} s"],
        ["virtual-control derivatives",
         ", ".join(f"{k}: {v}" for k, v in a["derivative"].items())],
        ["signals fed to each law", "; ".join(f"{k}: {v}" for k, v in a["signals_fed"].items())],
        ["initial state", f"{a['initial_state']['mode']}: {a['initial_state']['plant']}; "
                          f"observer {a['initial_state']['observer']}"],
        ["metric window", f"{w[0]:g}-{w[1]:g} s"],
        ["samples in the window", f"{a['sample_count']} (logged at {s.log_rate:g} Hz)"],
        ["servo valve", a["valve"]],
        ["Delta_2 sign in x_3-dot", a["delta2_sign"]],
        ["output bound", f"k_b = {a['kb_m']:g} m"],
        ["converged rows", a["converged_rows"]],
    ]
    add(Block("table", header=["choice", "value"], rows=rows))
    add(Block("p", "Why these defaults: see 'Why the default conditions' below; each "
                   "alternative is a row of the sensitivity table."))

    # -- tables 2 and 3 -------------------------------------------------------------------------
    for title, keys in (("Table 2: performance indicators", TABLE2_KEYS),
                        ("Table 3: statistics of the tracking error z1 = y - y_d", TABLE3_KEYS)):
        add(Block("h2", title))
        add(Block("p", "Each cell: ours / paper (in brackets the ratio ours / paper). Window "
                       f"{w[0]:g}-{w[1]:g} s."))
        header = ["controller"] + [KEY_LABELS[k] for k in keys]
        if keys is TABLE2_KEYS:
            header += ["n", "|z1| < k_b, whole run (paper)"]
        trows = []
        for name in s.controllers:
            row = rep.row(name)
            cells = [name]
            for k in keys:
                cells.append(f"{fmt(row['metrics'][k], k)} / {fmt(row['paper'][k], k)} "
                             f"({fmt_ratio(row['ratio'][k])})")
            if keys is TABLE2_KEYS:
                cells.append(fmt(row["extra_metrics"].get("n")))
                cells.append(f"{fmt(row['kb_held_whole_run'])} ({fmt(row['kb_held_paper'])})")
            trows.append(cells)
        add(Block("table", header=header, rows=trows))

    # -- discretisation error ---------------------------------------------------------------
    if rep.converged:
        add(Block("h2", "Discretisation error: the converged continuous-time values"))
        add(Block("p", "The rows above are fixed-step RK4 runs (the paper's Simulink ode4 "
                       "study). Here the same closed loops are integrated to convergence: "
                       f"{converged_text(s)}. Each cell: converged value (in brackets the "
                       "RK4 row minus it: the discretisation error of the fixed step, plus "
                       "the bias of 'simulink' derivatives where a row uses them)."))
        keys = TABLE2_KEYS + TABLE3_KEYS
        crows = []
        for name in s.controllers:
            conv = rep.row(name).get("converged")
            if conv is None:
                continue
            cells = [name]
            for k in keys:
                d = conv["difference"][k]
                cells.append(f"{fmt(conv['metrics'][k], k)} "
                             f"({'-' if d is None else format(d, '+.3g')})")
            cells.append(conv.get("note") or conv.get("status", ""))
            crows.append(cells)
        add(Block("table", header=["controller"] + [KEY_LABELS[k] for k in keys] + ["status"],
                  rows=crows))

    # -- figures -----------------------------------------------------------------------------
    add(Block("h2", "Figures"))
    captions = {
        "fig3": "Fig. 3 analogue: BC. (a) tracking, (b) error with +-k_b, (c) magnified error.",
        "fig4": "Fig. 4 analogue: OCNCS.",
        "fig5": "Fig. 5 analogue: ESMO-based RABC.",
        "fig6": "Fig. 6 analogue: ESMO-based OCNCS (proposed).",
        "fig7": "Fig. 7 analogue: the ESMO's estimates of x1, x2, x3, Delta_1, Delta_2 "
                "(dashed) against the truth (solid) in the ESMO-OCNCS run, each beside its "
                "estimation error (estimate - truth).",
        "comparison": "|z1| of all controllers on a log scale, with k_b, the metric window "
                      "and the paper's PE of each (dotted).",
    }
    for key, paths in rep.figures.items():
        png = next((p for p in paths if p.suffix == ".png"), None)
        svg = next((p for p in paths if p.suffix == ".svg"), None)
        if png is not None:
            add(Block("figure", captions.get(key, key), path=png, alt=svg))

    # -- sensitivity --------------------------------------------------------------------------
    st = rep.sensitivity
    if st is not None:
        add(Block("h2", "Sensitivity to the unstated choices"))
        add(Block("p", f"Each row changes one choice against the default; runs of "
                       f"{st.base.duration:g} s scored on {st.window[0]:g}-{st.window[1]:g} s "
                       "unless the row says otherwise. Cell: our PE [m] (ours / paper); bold: "
                       "the row closest to the paper for that controller; '-': not applicable."
                       f" Level '{st.level}', {len(st.rows)} rows in {st.wall_s:.1f} s."))
        ctrls = st.controllers
        header = ["variant", "probes"] + ctrls
        trows, bold = [], set()
        best = {c: st.closest(c) for c in ctrls}
        for i, v in enumerate(st.variants):
            cells = [v.label, v.probes]
            for j, c in enumerate(ctrls):
                r = st.get(v.key, c)
                if r is None:
                    cells.append("-")
                elif r.status != "ok" or r.metrics is None:
                    cells.append(_status_text(r))
                else:
                    cells.append(f"{fmt(r.metrics['pe'])} ({fmt_ratio(r.ratio('pe'))})")
                    if best.get(c) is r:
                        bold.add((i, j + 2))
            trows.append(cells)
        add(Block("table", header=header, rows=trows, bold=bold))

        add(Block("h3", "Sample count and CI width"))
        header = ["variant", "n"] + [f"{c}: CI half-width (ours / paper)" for c in ctrls]
        trows = []
        for key in ("default", "log_500hz", "log_250hz", "log_10khz", "whole_run"):
            rr = [st.get(key, c) for c in ctrls]
            if not any(r is not None and r.metrics is not None for r in rr):
                continue
            n = next(r.metrics["n"] for r in rr if r is not None and r.metrics is not None)
            cells = [next(r.variant.label for r in rr if r is not None), str(n)]
            for r in rr:
                cells.append("-" if r is None or r.metrics is None else
                             f"{fmt(r.ci_half_width())} ({fmt_ratio(r.ci_ratio())})")
            trows.append(cells)
        add(Block("table", header=header, rows=trows))

        add(Block("h3", "What the published rows imply about themselves"))
        cons = st.consistency
        header = ["controller", "PE / RMSE", "kurtosis", "implied n", "sigma / RMSE",
                  "(RSR-1) x 0.01 m / PE", "RMSE from NSE / RMSE"]
        trows = [[c, f"{cons[c]['pe_over_rmse']:.3f}", f"{cons[c]['kurtosis']:.4f}",
                  f"{cons[c]['implied_n']:.0f}", f"{cons[c]['sigma_over_rmse']:.3f}",
                  f"{cons[c]['inphase_over_pe']:.3f}", f"{cons[c]['rmse_from_nse_over_rmse']:.3g}"]
                 for c in ctrls]
        add(Block("table", header=header, rows=trows))

        add(Block("h2", "What explains the differences"))
        for topic, sentences in conclusions(st).items():
            if sentences:
                add(Block("h3", topic[0].upper() + topic[1:]))
                add(Block("ul", items=list(sentences)))
        add(Block("p", f"'Close' means ours / paper within a factor {CLOSE_FACTOR:g}."))

    # -- defaults ---------------------------------------------------------------------------
    add(Block("h2", "Why the default conditions"))
    add(Block("ul", items=_default_reasons(rep)))
    return doc


def _status_text(r: SensitivityRow) -> str:
    if r.status == "diverged":
        return "diverged" + stop_time_text(r.stop_time)
    if r.status == "constraint_violated":
        return "|z1| reached k_b" + stop_time_text(r.stop_time)
    return r.status


def _default_reasons(rep: Reproduction) -> list[str]:
    """The reasons for the defaults, with the numbers that support them filled in."""
    s = rep.settings
    st = rep.sensitivity
    ctrls = list(s.controllers)
    out = []

    def rows(key):
        return [st.get(key, c) for c in ctrls] if st is not None else []

    mode = s.derivative if isinstance(s.derivative, str) else "per controller"
    txt = (f"Virtual-control derivatives '{mode}': the paper built its model in Simulink, "
           "where alpha_1-dot and alpha_2-dot come from Derivative blocks; at dt = "
           f"{s.dt:g} s this is the exact time derivative that the proof of (31) "
           "differentiates, whereas the analytic chain rule on the design model leaves out "
           "the unknown Delta_1.")
    ra, rd = rows("analytic"), rows("default")
    pairs = [(a, d) for a, d in zip(ra, rd, strict=False)
             if a is not None and d is not None and a.metrics and d.metrics]
    if pairs:
        better = sum(abs(math.log(d.ratio("pe"))) <= abs(math.log(a.ratio("pe")))
                     for a, d in pairs)
        txt += f" It is the closer choice for {better} of {len(pairs)} rows."
    out.append(txt)
    cons = st.consistency if st is not None else None
    n_txt = ""
    if cons:
        ns = [cons[c]["implied_n"] for c in ctrls]
        n_txt = f" (the published rows imply n = {min(ns):.0f}-{max(ns):.0f})"
    w = rep.window
    out.append(
        f"Metric window {w[0]:g}-{w[1]:g} s at {s.log_rate:g} Hz: "
        f"{int(round((w[1] - w[0]) * s.log_rate)) + 1} samples{n_txt}, after the start-up "
        "transient, because every published row is a pure sinusoid (PE = sqrt(2) RMSE, "
        "kurtosis 1.5).")
    out.append(
        f"Initial state '{s.initial}': a cylinder starts at rest; the transient this causes is "
        "shown in the figures and kept out of the scored window rather than removed by "
        "starting on the trajectory, which gives the same steady-state numbers (row 'start on "
        "the reference trajectory').")
    dts = rows("dt_1e-5") + rows("dt_1e-7")
    devs = [abs(r.metrics["pe"] / d.metrics["pe"] - 1) for r, d in
            zip(dts, rd * 2, strict=False)
            if r is not None and d is not None and r.metrics and d.metrics]
    out.append(
        f"dt = {s.dt:g} s: " + (f"a 10x finer or coarser step changes PE by at most "
                                f"{100 * max(devs):.2g} %" if devs else
                                "the step is converged (see the integration-step rows)")
        + "; RK4 with the law at every stage is a Simulink ode4 model of continuous blocks.")
    out.append("Valve off and Delta_2 with the sign of (9)/(47): the simulation study gives Q_L "
               "as the plant input and the derivation uses this sign; both alternatives are "
               "rows of the sensitivity table.")
    return out


def write_report(rep: Reproduction, out: str | Path) -> list[Path]:
    """Write ``report.md`` and ``report.html`` into ``out``; returns their paths."""
    out = Path(out)
    doc = build_document(rep)
    md = out / "report.md"
    write_text_atomic(md, render_markdown(doc, out))
    ht = out / "report.html"
    write_text_atomic(ht, render_html(doc, out, title="ehss reproduction report"))
    return [md, ht]
