"""The reproduction report: the figures of Figs 3-7 and a self-contained HTML / Markdown
document built from a :class:`~ehss.studies.reproduce.Reproduction`.

Every number and every sentence of explanation in the report comes from the reproduction
object (the runs, their metrics and :func:`ehss.studies.sensitivity.conclusions`); nothing
measured is typed into this module. The document is first built as a list of blocks (heading,
paragraph, list, table, figure) and then rendered twice, to Markdown (figures linked) and to
HTML (figures embedded as base64 PNG, so the file stands alone).
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from ehss.reports.plots import _envelope, plot_error, plot_estimates, plot_tracking

__all__ = [
    "figure_comparison",
    "figure_estimates",
    "figure_tracking",
    "build_document",
    "render_html",
    "render_markdown",
    "write_report",
]

_WINDOW_COLOR = "tab:green"


# ------------------------------------------------------------------------------- figures
def figure_tracking(result, name: str, window: Sequence[float] | None = None, *,
                    figure_number: int | None = None, paper_pe: float | None = None) -> Figure:
    """Figs 3-6: (a) y_d and y, (b) z_1 with the +-k_b bounds, (c) z_1 magnified [um] with
    the metric window shaded, its peak |z_1| marked and, given ``paper_pe`` [m], the paper's
    PE for comparison."""
    fig = Figure(figsize=(8.5, 8.6), layout="constrained")
    ax_a, ax_b, ax_c = fig.subplots(3, 1, sharex=True)
    plot_tracking(result, ax=ax_a, title=r"(a) position: reference $y_d$ and output $y$")
    plot_error(result, ax=ax_b, title=r"(b) tracking error $z_1$ with the bounds $\pm k_b$")
    t = result.t
    z_um = result["z1"] * 1e6
    ax_c.plot(*_envelope(t, z_um), color="tab:blue", linewidth=1.1, label=r"$z_1$")
    if window is not None:
        w0, w1 = float(window[0]), float(window[1])
        ax_c.axvspan(w0, w1, color=_WINDOW_COLOR, alpha=0.08, linewidth=0,
                     label=f"metric window {w0:g}-{w1:g} s")
        m = (t >= w0) & (t <= w1)
        if np.count_nonzero(m):
            zw = z_um[m]
            pe = float(np.max(np.abs(zw)))
            lim = 1.6 * pe if pe > 0 else 1.0
            start = float(np.max(np.abs(z_um)))
            if start > lim:  # the start-up transient dwarfs the steady error: clip it
                ax_c.set_ylim(-lim, lim)
                ax_c.annotate(f"start-up peak {start:.3g} µm (clipped)", xy=(0.03, 0.1),
                              xycoords="axes fraction", fontsize="small", color="0.3",
                              bbox={"fc": "white", "ec": "none", "alpha": 0.85})
            ax_c.axhline(pe, color=_WINDOW_COLOR, linestyle=":", linewidth=1.2,
                         label=f"PE in window = {pe:.3g} µm")
            ax_c.axhline(-pe, color=_WINDOW_COLOR, linestyle=":", linewidth=1.2)
            if paper_pe:
                ppe = paper_pe * 1e6
                ax_c.axhline(ppe, color="tab:red", linestyle="--", linewidth=1.0,
                             label=f"paper's PE = {ppe:.3g} µm")
                ax_c.axhline(-ppe, color="tab:red", linestyle="--", linewidth=1.0)
                lo, hi = ax_c.get_ylim()
                if ppe * 1.15 > hi:
                    ax_c.set_ylim(-ppe * 1.15, ppe * 1.15)
    ax_c.set_ylabel(r"$z_1$ [µm]")
    ax_c.set_xlabel("time t [s]")
    ax_c.set_title("(c) tracking error magnified", loc="left", fontsize="medium")
    ax_c.grid(True, alpha=0.35)
    ax_c.margins(x=0)
    ax_c.legend(loc="upper right", fontsize="small", framealpha=0.9)
    for ax in (ax_a, ax_b):
        ax.set_xlabel("")
    title = f"{name}: tracking performance"
    if figure_number is not None:
        title = f"Fig. {figure_number} (simulation) - " + title
    if result.status != "ok":
        title += f"\n[{result.status}: run stopped at t = {result.t[-1]:.4g} s]"
    fig.suptitle(title, fontweight="bold")
    return fig


def figure_estimates(result, name: str = "ESMO-OCNCS") -> Figure:
    """Fig. 7: the ESMO's estimates of x_1, x_2, x_3, Delta_1, Delta_2 against the truth.

    A panel whose start-up spike is more than twice the range of the rest of the run is
    clipped to that range (with a note), so the steady agreement stays visible."""
    fig = plot_estimates(result, title=f"Fig. 7 (simulation) - ESMO estimates in the {name} run")
    t = result.t
    late = t >= t[0] + 0.05 * (t[-1] - t[0])
    for ax in fig.axes:
        lines = [ln for ln in ax.get_lines() if len(ln.get_xdata()) > 1]
        if not lines or not late.any():
            continue
        lo, hi, full = math.inf, -math.inf, 0.0
        for ln in lines:
            x = np.asarray(ln.get_xdata(), dtype=float)
            y = np.asarray(ln.get_ydata(), dtype=float)
            keep = x >= t[0] + 0.05 * (t[-1] - t[0])
            if keep.any():
                lo, hi = min(lo, float(np.min(y[keep]))), max(hi, float(np.max(y[keep])))
            full = max(full, float(np.max(np.abs(y))))
        span = hi - lo
        if span > 0 and full > max(abs(lo), abs(hi)) + span:
            ax.set_ylim(lo - 0.15 * span, hi + 0.15 * span)
            ax.annotate(f"start-up transient clipped (peak {full:.3g})", xy=(0.03, 0.1),
                        xycoords="axes fraction", fontsize="small", color="0.3",
                        bbox={"fc": "white", "ec": "none", "alpha": 0.85})
    return fig


def figure_comparison(results: Mapping[str, Any], window: Sequence[float] | None = None,
                      paper: Mapping[str, float] | None = None) -> Figure:
    """|z_1| of every controller on a log scale with k_b, so errors four decades apart all
    show (envelope per bucket, peaks kept); ``paper`` maps names to the published PE [m],
    drawn dotted in the controller's colour."""
    fig = Figure(figsize=(9, 4.6), layout="constrained")
    ax = fig.add_subplot()
    kb = None
    for name, res in results.items():
        z = np.abs(res["z1"]) * 1e3
        t, zz = _envelope(res.t, z)
        ax.semilogy(t, np.maximum(zz, 1e-9), linewidth=1.1, label=name)
        ctrl = res.config.get("controller", {})
        if isinstance(ctrl, Mapping) and ctrl.get("kb"):
            kb = float(ctrl["kb"])
    if kb is not None:
        ax.axhline(kb * 1e3, color="black", linestyle="--", linewidth=1.4,
                   label=f"$k_b$ = {kb * 1e3:g} mm")
    if paper:
        colors = {ln.get_label(): ln.get_color() for ln in ax.get_lines()}
        for name, pe in paper.items():
            if name in colors and pe:
                ax.axhline(pe * 1e3, color=colors[name], linestyle=":", linewidth=1.4,
                           label=f"{name}: paper's PE")
    if window is not None:
        ax.axvspan(window[0], window[1], color=_WINDOW_COLOR, alpha=0.08, linewidth=0,
                   label="metric window")
    lo = min(float(np.percentile(np.abs(r["z1"][r.t > 0.2 * r.t[-1]]) * 1e3, 50))
             for r in results.values() if len(r) > 10) if results else 1e-6
    ax.set_ylim(bottom=max(lo / 30, 1e-8))
    ax.set_xlabel("time t [s]")
    ax.set_ylabel(r"$|z_1|$ [mm] (log scale)")
    ax.set_title("Tracking error magnitude of the four controllers")
    ax.grid(True, which="both", alpha=0.3)
    ax.margins(x=0)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=4, fontsize="small")
    return fig


# ------------------------------------------------------------------------ document model
@dataclass
class Block:
    kind: str  # 'h1', 'h2', 'h3', 'p', 'ul', 'table', 'figure', 'pre'
    text: str = ""
    items: list[str] = field(default_factory=list)
    header: list[str] = field(default_factory=list)
    rows: list[list[str]] = field(default_factory=list)
    path: Path | None = None  # figure PNG
    alt: Path | None = None  # figure SVG
    bold: set[tuple[int, int]] = field(default_factory=set)  # (row, col) cells to emphasise


def _f(v: Any, key: str = "") -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int | np.integer):
        return str(int(v))
    x = float(v)
    if not math.isfinite(x):
        return str(x)
    if key in ("r2", "nse", "rsr", "kurtosis") and 0.5 < abs(x) < 2:
        return f"{x:.6f}"
    return f"{x:.4g}"


def _ratio(v: Any) -> str:
    return "-" if v is None else f"x{float(v):.3g}"


def build_document(rep) -> list[Block]:
    """The report as blocks (see the module docstring)."""
    from ehss.studies.paper import PAPER_KB_HELD
    from ehss.studies.reproduce import KEY_LABELS, TABLE2_KEYS, TABLE3_KEYS

    s = rep.settings
    w = rep.window
    doc: list[Block] = []
    add = doc.append
    add(Block("h1", "ehss: reproduction of the simulation study (Sect. 4, Tables 2-3, "
                    "Figs 3-7)"))
    stamp = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
    version = rep.to_json()["version"]
    add(Block("p", f"ehss {version}, generated {stamp}"
                   + (f" by `{rep.command}`" if rep.command else "") + ". Wall time "
                   f"{rep.wall_s:.1f} s (" + ", ".join(f"{k} {v:.1f} s"
                                                       for k, v in rep.timings.items()) + ")."))

    # -- summary --------------------------------------------------------------------------
    add(Block("h2", "Summary"))
    items = []
    for name in s.controllers:
        row = rep.row(name)
        m, p = row["metrics"], row["paper"]
        held = row["kb_held_whole_run"]
        items.append(
            f"{name}: PE = {_f(m['pe'])} m vs {_f(p['pe'])} m in the paper "
            f"({_ratio(row['ratio']['pe'])}); |z1| < k_b over the whole run: {_f(held)} "
            f"(paper: {_f(PAPER_KB_HELD.get(name))}); status {row['status']}"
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
    ]
    add(Block("table", header=["choice", "value"], rows=rows))
    add(Block("p", "Why these defaults: see 'Why the default conditions' below; each "
                   "alternative is a row of the sensitivity table."))

    # -- tables 2 and 3 -------------------------------------------------------------------------
    for title, keys in (("Table 2: performance indicators", TABLE2_KEYS),
                        ("Table 3: statistics of the tracking error z1 = y - y_d", TABLE3_KEYS)):
        add(Block("h2", title))
        add(Block("p", f"Each cell: ours / paper (ours / paper). Window {w[0]:g}-{w[1]:g} s."))
        header = ["controller"] + [KEY_LABELS[k] for k in keys]
        if keys is TABLE2_KEYS:
            header += ["n", "|z1| < k_b, whole run (paper)"]
        trows = []
        for name in s.controllers:
            row = rep.row(name)
            cells = [name]
            for k in keys:
                cells.append(f"{_f(row['metrics'][k], k)} / {_f(row['paper'][k], k)} "
                             f"({_ratio(row['ratio'][k])})")
            if keys is TABLE2_KEYS:
                cells.append(_f(row["extra_metrics"].get("n")))
                cells.append(f"{_f(row['kb_held_whole_run'])} ({_f(row['kb_held_paper'])})")
            trows.append(cells)
        add(Block("table", header=header, rows=trows))

    # -- figures -----------------------------------------------------------------------------
    add(Block("h2", "Figures"))
    captions = {
        "fig3": "Fig. 3 analogue: BC. (a) tracking, (b) error with +-k_b, (c) magnified error.",
        "fig4": "Fig. 4 analogue: OCNCS.",
        "fig5": "Fig. 5 analogue: ESMO-based RABC.",
        "fig6": "Fig. 6 analogue: ESMO-based OCNCS (proposed).",
        "fig7": "Fig. 7 analogue: the ESMO's estimates of x1, x2, x3, Delta_1, Delta_2 "
                "(dashed) against the truth (solid) in the ESMO-OCNCS run.",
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
        from ehss.studies.sensitivity import CLOSE_FACTOR, conclusions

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
                    cells.append(f"{_f(r.metrics['pe'])} ({_ratio(r.ratio('pe'))})")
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
                             f"{_f(r.ci_half_width())} ({_ratio(r.ci_ratio())})")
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


def _status_text(r) -> str:
    from ehss.studies.sensitivity import _stop_time

    if r.status == "diverged":
        return "diverged" + _stop_time(r.message)
    if r.status == "constraint_violated":
        return "|z1| reached k_b" + _stop_time(r.message)
    return r.status


def _default_reasons(rep) -> list[str]:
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


# ------------------------------------------------------------------------------- renderers
def _md_escape(text: str) -> str:
    return text.replace("|", "\\|")


def render_markdown(doc: Sequence[Block], base: Path) -> str:
    lines: list[str] = []
    for b in doc:
        if b.kind in ("h1", "h2", "h3"):
            lines += ["#" * int(b.kind[1]) + " " + b.text, ""]
        elif b.kind == "p":
            lines += [b.text, ""]
        elif b.kind == "ul":
            lines += [f"- {it}" for it in b.items] + [""]
        elif b.kind == "pre":
            lines += ["```", b.text, "```", ""]
        elif b.kind == "table":
            lines.append("| " + " | ".join(_md_escape(h) for h in b.header) + " |")
            lines.append("|" + "|".join("---" for _ in b.header) + "|")
            for i, r in enumerate(b.rows):
                cells = [f"**{_md_escape(c)}**" if (i, j) in b.bold else _md_escape(c)
                         for j, c in enumerate(r)]
                lines.append("| " + " | ".join(cells) + " |")
            lines.append("")
        elif b.kind == "figure":
            rel = _rel(b.path, base)
            lines.append(f"![{b.text}]({rel})")
            lines.append("")
            lines.append(f"*{b.text}*" + (f" ([SVG]({_rel(b.alt, base)}))" if b.alt else ""))
            lines.append("")
    return "\n".join(lines).rstrip() + "\n"


def _rel(path: Path | None, base: Path) -> str:
    if path is None:
        return ""
    try:
        return str(Path(path).resolve().relative_to(Path(base).resolve()))
    except ValueError:
        return str(path)


_CSS = """
body { font-family: system-ui, sans-serif; max-width: 80em; margin: 2em auto; padding: 0 1em;
       color: #222; line-height: 1.45; }
table { border-collapse: collapse; margin: 0.8em 0 1.4em; font-size: 0.86em; }
th, td { border: 1px solid #bbb; padding: 0.25em 0.5em; text-align: left; vertical-align: top; }
th { background: #eef2f7; }
tr:nth-child(even) td { background: #fafafa; }
td.best { font-weight: bold; background: #e6f4ea; }
figure { margin: 1em 0 2em; }
figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.9em; color: #444; }
code { background: #f3f3f3; padding: 0 0.2em; }
"""


def render_html(doc: Sequence[Block], base: Path) -> str:
    esc = html.escape
    parts = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
             "<title>ehss reproduction report</title>", f"<style>{_CSS}</style></head><body>"]
    for b in doc:
        if b.kind in ("h1", "h2", "h3"):
            parts.append(f"<{b.kind}>{esc(b.text)}</{b.kind}>")
        elif b.kind == "p":
            parts.append(f"<p>{_inline_code(esc(b.text))}</p>")
        elif b.kind == "ul":
            parts.append("<ul>" + "".join(f"<li>{_inline_code(esc(it))}</li>" for it in b.items)
                         + "</ul>")
        elif b.kind == "pre":
            parts.append(f"<pre>{esc(b.text)}</pre>")
        elif b.kind == "table":
            head = "".join(f"<th>{esc(h)}</th>" for h in b.header)
            body = []
            for i, r in enumerate(b.rows):
                cells = "".join(
                    f'<td class="best">{esc(c)}</td>' if (i, j) in b.bold else f"<td>{esc(c)}</td>"
                    for j, c in enumerate(r))
                body.append(f"<tr>{cells}</tr>")
            parts.append(f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(body)}"
                         "</tbody></table>")
        elif b.kind == "figure":
            data = base64.b64encode(Path(b.path).read_bytes()).decode("ascii")
            link = (f' (<a href="{esc(_rel(b.alt, base))}">SVG</a>)' if b.alt else "")
            parts.append(f'<figure><img alt="{esc(b.text)}" src="data:image/png;base64,{data}">'
                         f"<figcaption>{esc(b.text)}{link}</figcaption></figure>")
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"


def _inline_code(text: str) -> str:
    """`x` -> <code>x</code> (text already HTML-escaped)."""
    out, inside, buf = [], False, []
    for ch in text:
        if ch == "`":
            out.append(("<code>" + "".join(buf) + "</code>") if inside else "".join(buf))
            buf, inside = [], not inside
        else:
            buf.append(ch)
    out.append(("`" if inside else "") + "".join(buf))
    return "".join(out)


def write_report(rep, out: str | Path) -> list[Path]:
    """Write ``report.md`` and ``report.html`` into ``out``; returns their paths."""
    out = Path(out)
    doc = build_document(rep)
    md = out / "report.md"
    md.write_text(render_markdown(doc, out), encoding="utf-8")
    ht = out / "report.html"
    ht.write_text(render_html(doc, out), encoding="utf-8")
    return [md, ht]
