"""Composed figures of run results: tracking with a magnified error panel, observer estimates
with the start-up transient clipped, and the tracking errors of several runs on a log scale.

Used by the ``ehss`` command for any scenario and by the reproduction of the paper's study
(:mod:`ehss.paper.reproduce`, which passes the figure numbers and the published peak errors);
nothing here knows a study.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from ehss.constraint import bound_of
from ehss.reports.plots import (
    LEGEND_BESIDE,
    _envelope,
    plot_error,
    plot_estimates,
    plot_tracking,
    si_text,
)

__all__ = ["figure_comparison", "figure_estimates", "figure_tracking"]

_WINDOW_COLOR = "tab:green"


def figure_tracking(result, name: str, window: Sequence[float] | None = None, *,
                    figure_number: int | None = None, paper_pe: float | None = None) -> Figure:
    """(a) y_d and y, (b) z_1 with the +-k_b bounds, (c) z_1 magnified [um] with the metric
    window shaded, its peak |z_1| marked and, given ``paper_pe`` [m], a published PE for
    comparison (the paper's Figs 3-6 with their ``figure_number``). Every legend sits to the
    right of its panel; a note on clipping goes into the panel's title, not over the data."""
    fig = Figure(figsize=(11, 8.6), layout="constrained")
    ax_a, ax_b, ax_c = fig.subplots(3, 1, sharex=True)
    plot_tracking(result, ax=ax_a, title=r"(a) position: reference $y_d$ and output $y$")
    plot_error(result, ax=ax_b, title=r"(b) tracking error $z_1$ with the bounds $\pm k_b$")
    t = result.t
    z_um = result["z1"] * 1e6
    note = ""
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
                note = f" (start-up peak {si_text(start * 1e-6, 'm')} clipped)"
            ax_c.axhline(pe, color=_WINDOW_COLOR, linestyle=":", linewidth=1.2,
                         label=f"PE in window = {si_text(pe * 1e-6, 'm')}")
            ax_c.axhline(-pe, color=_WINDOW_COLOR, linestyle=":", linewidth=1.2)
            if paper_pe:
                ppe = paper_pe * 1e6
                ax_c.axhline(ppe, color="tab:red", linestyle="--", linewidth=1.0,
                             label=f"paper's PE = {si_text(paper_pe, 'm')}")
                ax_c.axhline(-ppe, color="tab:red", linestyle="--", linewidth=1.0)
                lo, hi = ax_c.get_ylim()
                if ppe * 1.15 > hi:
                    ax_c.set_ylim(-ppe * 1.15, ppe * 1.15)
    ax_c.set_ylabel(r"$z_1$ [µm]")
    ax_c.set_xlabel("time t [s]")
    ax_c.set_title("(c) tracking error magnified" + note, loc="left", fontsize="medium")
    ax_c.grid(True, alpha=0.35)
    ax_c.margins(x=0)
    ax_c.legend(**LEGEND_BESIDE)
    for ax in (ax_a, ax_b):
        ax.set_xlabel("")
    title = f"{name}: tracking performance"
    if figure_number is not None:
        title = f"Fig. {figure_number} (simulation) - " + title
    if result.status != "ok":
        title += f"\n[{result.status}: run stopped at t = {result.t[-1]:.4g} s]"
    fig.suptitle(title, fontweight="bold")
    return fig


def figure_estimates(result, name: str, *, figure_number: int | None = None) -> Figure:
    """The observer's estimates of x_1, x_2, x_3, Delta_1, Delta_2 against the truth, each
    beside its estimation error (the paper's Fig. 7 with ``figure_number=7``).

    A panel whose start-up spike is more than twice the range of the rest of the run is
    clipped to that range (its title says so and gives the peak), so the steady agreement
    stays visible."""
    title = f"ESMO estimates in the {name} run"
    if figure_number is not None:
        title = f"Fig. {figure_number} (simulation) - " + title
    return plot_estimates(result, title=title, errors=True, clip_startup=True)


def figure_comparison(results: Mapping[str, Any], window: Sequence[float] | None = None,
                      paper: Mapping[str, float] | None = None, *,
                      title: str = "Tracking error magnitude") -> Figure:
    """|z_1| of every run on a log scale with k_b, so errors four decades apart all show
    (envelope per bucket, peaks kept); ``paper`` maps names to a published PE [m], drawn
    dotted in the run's colour."""
    fig = Figure(figsize=(9, 4.6), layout="constrained")
    ax = fig.add_subplot()
    kb = None
    for name, res in results.items():
        z = np.abs(res["z1"]) * 1e3
        t, zz = _envelope(res.t, z)
        ax.semilogy(t, np.maximum(zz, 1e-9), linewidth=1.1, label=name)
        kb = bound_of(res.config) or kb
    if kb is not None:
        ax.axhline(kb * 1e3, color="black", linestyle="--", linewidth=1.4,
                   label=f"$k_b$ = {si_text(kb, 'm')}")
    if paper:
        colors = {ln.get_label(): ln.get_color() for ln in ax.get_lines()}
        for name, pe in paper.items():
            if name in colors and pe:
                ax.axhline(pe * 1e3, color=colors[name], linestyle=":", linewidth=1.4,
                           label=f"{name}: paper's PE")
    if window is not None:
        ax.axvspan(window[0], window[1], color=_WINDOW_COLOR, alpha=0.08, linewidth=0,
                   label="metric window")
    tails = [float(np.percentile(np.abs(r["z1"][r.t > 0.2 * r.t[-1]]) * 1e3, 50))
             for r in results.values() if len(r) > 10]
    lo = min(tails) if tails else 1e-6  # (runs of 10 samples or fewer: no tail to look at)
    ax.set_ylim(bottom=max(lo / 30, 1e-8))
    ax.set_xlabel("time t [s]")
    ax.set_ylabel(r"$|z_1|$ [mm] (log scale)")
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    ax.margins(x=0)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=4, fontsize="small")
    return fig
