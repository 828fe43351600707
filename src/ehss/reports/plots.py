"""Headless plots of :class:`~ehss.simulation.result.Result` objects (paper Figs 3-7).

Every function builds a :class:`matplotlib.figure.Figure` directly (never ``pyplot``, never
``show()``), so it works without a display and leaves no global figure state behind. Each
returns the Figure and, given ``path``, saves it (``.png``, ``.svg``, ``.pdf``, or no suffix
for PNG and SVG; see :func:`save_figure`).

Signals are drawn in readable display units: m -> mm, m/s -> mm/s, Pa -> MPa, Pa/s -> MPa/s,
m^3/s -> L/min; other units are drawn as stored. The barrier bound ``kb`` is given in m (the
unit of ``z1``) and is converted the same way as ``z1``.

Long runs are thinned for drawing with a min/max envelope per bucket (at most
:data:`MAX_POINTS` points per line), which keeps every peak, so a violation of the bound stays
visible; bound checks always use the full-resolution data.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.figure import Figure

from ehss.constraint import bound_of, checked_bound
from ehss.errors import ConfigError, EhssError, ParameterError
from ehss.outputs import atomic_file

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes

    from ehss.simulation.result import Result

__all__ = [
    "MAX_POINTS",
    "plot_comparison",
    "plot_error",
    "plot_estimates",
    "plot_overview",
    "plot_tracking",
    "plot_tracking_and_error",
    "save_figure",
    "si_text",
]

#: Most points drawn per line; longer signals are thinned to a min/max envelope.
MAX_POINTS = 20_000

#: SI unit -> (display unit, factor): displayed value = factor * stored value.
_DISPLAY_UNITS: dict[str, tuple[str, float]] = {
    "m": ("mm", 1e3),
    "m/s": ("mm/s", 1e3),
    "Pa": ("MPa", 1e-6),
    "Pa/s": ("MPa/s", 1e-6),
    "m^3/s": ("L/min", 6e4),
}
_SAVE_FORMATS = ("png", "svg", "pdf")
_REF_STYLE = {"color": "black", "linestyle": "--", "linewidth": 1.3, "zorder": 3}  # on top
_OUT_STYLE = {"color": "tab:blue", "linewidth": 1.4}
_BOUND_STYLE = {"color": "tab:red", "linestyle": "--", "linewidth": 1.3}
_VIOLATION_COLOR = "tab:red"
#: Legend placement of every panel: outside the axes, on their right, top-aligned.
LEGEND_BESIDE = {"loc": "upper left", "bbox_to_anchor": (1.01, 1.0), "borderaxespad": 0.0,
                 "fontsize": "small", "framealpha": 0.9}


# ---------------------------------------------------------------------------- helpers
_PREFIXES = {-9: "n", -6: "µ", -3: "m", 0: "", 3: "k", 6: "M", 9: "G"}


def si_text(value: float, unit: str, digits: int = 3) -> str:
    """``value`` [``unit``, an SI unit] with the SI prefix that puts its mantissa in
    [1, 1000): ``si_text(2.2e-3, 'm') == '2.2 mm'``, ``si_text(8.4e6, 'Pa') == '8.4 MPa'``
    (``digits`` significant digits; prefixes n to G; the prefix goes on the first symbol,
    so 'm/s' becomes 'mm/s')."""
    v = float(value)
    if not math.isfinite(v) or v == 0.0:
        return f"{v:g} {_pretty_unit(unit)}"
    exp3 = int(math.floor(math.log10(abs(v)) / 3.0)) * 3
    exp3 = min(max(exp3, min(_PREFIXES)), max(_PREFIXES))
    mant = v / 10.0**exp3
    if abs(float(f"{mant:.{digits}g}")) >= 1000 and exp3 < max(_PREFIXES):  # 999.97 -> 1
        exp3 += 3
        mant = v / 10.0**exp3
    return f"{mant:.{digits}g} {_PREFIXES[exp3]}{_pretty_unit(unit)}"


def _pretty_unit(unit: str) -> str:
    return unit.replace("^2", "²").replace("^3", "³") if unit else "-"


def _display(result: Result, name: str) -> tuple[np.ndarray, str, float]:
    """(values in display units, display unit label, factor) of one signal."""
    unit = result.units[name]
    shown, factor = _DISPLAY_UNITS.get(unit, (unit, 1.0))
    return result[name] * factor, _pretty_unit(shown), factor


def _si_display(value: float, unit: str) -> str:
    """A stored value as text with a sensible prefix when ``unit`` is SI, else as stored."""
    if unit in ("m", "Pa", "m/s", "Pa/s", "N", "s"):
        return si_text(value, unit)
    shown, factor = _DISPLAY_UNITS.get(unit, (unit, 1.0))
    return f"{value * factor:.3g} {_pretty_unit(shown)}"


def _prefixed(values: np.ndarray, unit: str, ref: float) -> tuple[np.ndarray, str]:
    """``values`` [SI ``unit``] rescaled by the SI prefix that suits ``ref`` (their typical
    magnitude), so that an axis shows '500 nm', never '1e-8' above its ticks; units that are
    not SI (or have no base symbol to prefix) are drawn as :func:`_display` draws them."""
    if unit.split("/")[0] not in ("m", "Pa", "N", "s") or not (math.isfinite(ref) and ref > 0):
        shown, factor = _DISPLAY_UNITS.get(unit, (unit, 1.0))
        return values * factor, _pretty_unit(shown)
    exp3 = int(math.floor(math.log10(ref) / 3.0)) * 3
    exp3 = min(max(exp3, min(_PREFIXES)), max(_PREFIXES))
    return values / 10.0**exp3, _PREFIXES[exp3] + _pretty_unit(unit)


def _require(result: Result, names: Sequence[str], what: str) -> None:
    missing = [n for n in names if n not in result]
    if missing:
        raise EhssError(
            f"{what} needs signal(s) {', '.join(missing)}, missing from this result "
            f"(it has: {', '.join(result.names)})"
        )


def _envelope(t: np.ndarray, y: np.ndarray, max_points: int = MAX_POINTS):
    """Thin (t, y) to at most ~max_points points keeping each bucket's min and max."""
    n = t.size
    if n <= max_points:
        return t, y
    n_buckets = max(1, max_points // 2)
    edges = np.linspace(0, n, n_buckets + 1).astype(np.intp)
    finite = np.where(np.isfinite(y), y, 0.0)  # for choosing indices only; NaNs stay drawn
    starts = edges[:-1]
    keep = [0, n - 1]
    lo = np.minimum.reduceat(finite, starts)
    hi = np.maximum.reduceat(finite, starts)
    for k, (a, b) in enumerate(zip(starts, edges[1:], strict=True)):
        seg = finite[a:b]
        if seg.size:
            keep.append(a + int(np.argmax(seg == lo[k])))
            keep.append(a + int(np.argmax(seg == hi[k])))
    idx = np.unique(np.asarray(keep, dtype=np.intp))
    return t[idx], y[idx]


def _root_figure(ax: Axes) -> Figure:
    fig = ax.figure
    while fig.figure is not fig:  # a SubFigure: walk up to the Figure that can be saved
        fig = fig.figure
    return fig


def _run_label(result: Result) -> str | None:
    """The run's name as the user gave it (the scenario's ``name``, a comparison's label:
    'ESMO-OCNCS', not its controller's type 'OCNCS'), else a short name of its controller."""
    name = result.config.get("name")
    if isinstance(name, str) and name:
        return name
    ctrl = result.config.get("controller")
    if isinstance(ctrl, str):
        return ctrl
    sources = [ctrl] if isinstance(ctrl, Mapping) else []
    sources.append(result.config)
    for src in sources:
        for key in ("label", "name", "kind", "type"):
            if isinstance(src.get(key), str) and src[key]:
                return src[key]
    return None


def _with_status(title: str, result: Result) -> str:
    if result.status == "ok":
        return title
    note = f"{result.status}"
    if result.message:
        msg = result.message if len(result.message) <= 70 else result.message[:67] + "..."
        note += f": {msg}"
    return f"{title}\n[{note}]"


def _default_kb(result: Result) -> float | None:
    try:
        return bound_of(result.config)
    except ParameterError as exc:
        raise ConfigError(str(exc), path="kb") from exc


def _checked_kb(kb: Any) -> float:
    try:
        return checked_bound(kb, "kb")
    except ParameterError as exc:
        raise ConfigError(str(exc), path="kb") from exc


def _error_signal(result: Result) -> tuple[np.ndarray, str]:
    """Tracking error z1 = y - y_d [stored unit] and its unit; computed if not logged."""
    if "z1" in result:
        return result["z1"], result.units["z1"]
    _require(result, ("y", "y_d"), "the tracking error (z1, or y and y_d)")
    return result["y"] - result["y_d"], result.units["y"]


def _finish_axes(ax: Axes, *, xlabel: str | None = "time t [s]", legend: bool = True) -> None:
    if xlabel:
        ax.set_xlabel(xlabel)
    ax.grid(True, alpha=0.35)
    ax.margins(x=0)
    if legend:  # beside the axes, never over the curves
        ax.legend(**LEGEND_BESIDE)


def _figure(fig, figsize) -> Figure:
    """The figure to draw into: the caller's (a Figure or a SubFigure, as matplotlib's
    ``fig.subfigures()`` makes them), else a new one of ``figsize``."""
    if fig is None:
        return Figure(figsize=figsize, layout="constrained")
    if not hasattr(fig, "subplots") or not hasattr(fig, "suptitle"):
        raise ConfigError(f"fig must be a matplotlib Figure or SubFigure, got {fig!r}",
                          path="fig")
    return fig


def _maybe_save(fig: Figure, path: str | os.PathLike | None) -> None:
    if path is not None:
        save_figure(_root_figure(fig) if fig.figure is not fig else fig, path)


def _violation_spans(t: np.ndarray, mask: np.ndarray) -> list[tuple[float, float]]:
    """Time intervals where ``mask`` holds, merged when closer than 0.1 % of the span."""
    if not mask.any():
        return []
    edges = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1) - 1
    span = float(t[-1] - t[0]) if t.size > 1 else 1.0
    gap = 1e-3 * span
    out: list[list[float]] = []
    for a, b in zip(t[starts], t[ends], strict=True):
        if out and a - out[-1][1] <= gap:
            out[-1][1] = float(b)
        else:
            out.append([float(a), float(b)])
    half = 0.5 * gap  # a single-sample violation still gets a visible band
    return [(a - half, b + half) if b - a < gap else (a, b) for a, b in out]


# ---------------------------------------------------------------------------- saving
def save_figure(
    fig: Figure, path: str | os.PathLike, formats: Sequence[str] | None = None, *, dpi: int = 150
) -> list[Path]:
    """Save ``fig`` and return the written paths (missing directories are created).

    With ``formats=None``, a ``path`` ending in ``.png``/``.svg``/``.pdf`` is written as is,
    and a path without one is written as PNG and SVG. With explicit ``formats``, each format is
    written next to the path's stem (``save_figure(fig, 'out/fig3', ('png', 'pdf'))``).
    """
    path = Path(path)
    suffix = path.suffix.lower().lstrip(".")
    if suffix and suffix not in _SAVE_FORMATS:
        raise ConfigError(
            f"cannot save a figure as {path.suffix!r}; use one of "
            f"{', '.join('.' + f for f in _SAVE_FORMATS)} or no suffix",
            path="path",
        )
    if formats is None:
        formats = (suffix,) if suffix else ("png", "svg")
    if isinstance(formats, str):
        formats = (formats,)
    stem = path.with_suffix("") if suffix else path
    formats = [f.lower().lstrip(".") for f in formats]
    for fmt in formats:
        if fmt not in _SAVE_FORMATS:
            raise ConfigError(
                f"unsupported figure format {fmt!r}; use {', '.join(_SAVE_FORMATS)}",
                path="formats",
            )
    written = []
    engine = fig.get_layout_engine()
    try:
        for k, fmt in enumerate(formats):
            if k == 1 and engine is not None:
                # the layout the first format computed holds for the others (positions are
                # fractions of the figure): computing it again is most of a save's time
                fig.set_layout_engine("none")
            target = stem.with_name(f"{stem.name}.{fmt}")
            with atomic_file(target, durable=False) as tmp:
                fig.savefig(tmp, format=fmt, dpi=dpi)
            written.append(target)
    finally:
        if engine is not None and fig.get_layout_engine() is not engine:
            fig.set_layout_engine(engine)
    return written


# ---------------------------------------------------------------------------- plots
def plot_tracking(
    result: Result,
    ax: Axes | None = None,
    title: str | None = None,
    *,
    path: str | os.PathLike | None = None,
) -> Figure:
    """Reference ``y_d`` and output ``y`` against time, in mm (upper panel of Figs 3-6)."""
    _require(result, ("t", "y_d", "y"), "plot_tracking")
    fig = Figure(figsize=(8, 3.6), layout="constrained") if ax is None else None
    if ax is None:
        ax = fig.add_subplot()
    t = result.t
    y_d, unit, _ = _display(result, "y_d")
    y, _, _ = _display(result, "y")
    ax.plot(*_envelope(t, y_d), label=r"reference $y_d$", **_REF_STYLE)
    ax.plot(*_envelope(t, y), label=r"output $y$", **_OUT_STYLE)
    ax.set_ylabel(f"position [{unit}]")
    if title is None:
        label = _run_label(result)
        title = f"Tracking performance: {label}" if label else "Tracking performance"
    ax.set_title(_with_status(title, result) if fig is not None else title)
    _finish_axes(ax)
    fig = fig if fig is not None else _root_figure(ax)
    _maybe_save(fig, path)
    return fig


def plot_error(
    result: Result,
    kb: float | None = None,
    ax: Axes | None = None,
    *,
    title: str | None = None,
    path: str | os.PathLike | None = None,
) -> Figure:
    """Tracking error ``z1 = y - y_d`` with dashed ``±kb`` bounds (lower panel of Figs 3-6).

    ``kb`` [m] defaults to ``result.config['controller']['kb']`` when present. Samples with
    ``|z1| > kb`` are marked and shaded, and the legend says so. The bound lines carry the
    gids ``'kb_upper'`` and ``'kb_lower'``; like ``z1`` they are drawn in mm.
    """
    kb = _default_kb(result) if kb is None else _checked_kb(kb)
    fig = Figure(figsize=(8, 3.6), layout="constrained") if ax is None else None
    if ax is None:
        ax = fig.add_subplot()
    t = result.t
    z1_raw, unit_raw = _error_signal(result)
    shown, factor = _DISPLAY_UNITS.get(unit_raw, (unit_raw, 1.0))
    unit = _pretty_unit(shown)
    z1 = z1_raw * factor
    ax.plot(*_envelope(t, z1), label=r"tracking error $z_1 = y - y_d$", **_OUT_STYLE)
    if kb is not None:
        kb_shown = kb * factor
        ax.axhline(kb_shown, label=rf"bound $\pm k_b$ = ±{_si_display(kb, unit_raw)}",
                   gid="kb_upper", **_BOUND_STYLE)
        ax.axhline(-kb_shown, label="_nolegend_", gid="kb_lower", **_BOUND_STYLE)
        mask = np.abs(z1_raw) > kb  # full-resolution check (NaN counts as not violating)
        if mask.any():
            frac = mask.mean()
            first = float(t[np.argmax(mask)])
            spans = _violation_spans(t, mask)
            for i, (a, b) in enumerate(spans):
                ax.axvspan(a, b, color=_VIOLATION_COLOR, alpha=0.15, linewidth=0,
                           label=(rf"$|z_1| > k_b$: bound violated on {frac:.1%} of samples, "
                                  f"first at t = {first:.4g} s") if i == 0 else "_nolegend_")
            tv, zv = _envelope(t[mask], z1[mask])
            ax.plot(tv, zv, linestyle="none", marker=".", markersize=3,
                    color=_VIOLATION_COLOR, label="_nolegend_", gid="kb_violations")
    ax.set_ylabel(f"tracking error $z_1$ [{unit}]")
    if title is None and fig is not None:
        label = _run_label(result)
        title = f"Tracking error: {label}" if label else "Tracking error"
    if title:
        ax.set_title(_with_status(title, result) if fig is not None else title)
    _finish_axes(ax)
    fig = fig if fig is not None else _root_figure(ax)
    _maybe_save(fig, path)
    return fig


def plot_tracking_and_error(
    result: Result,
    kb: float | None = None,
    title: str | None = None,
    *,
    fig: Figure | None = None,
    path: str | os.PathLike | None = None,
) -> Figure:
    """Tracking (top) and tracking error with bounds (bottom), one figure per controller.

    ``fig``: a Figure or SubFigure to draw into (default: a new Figure); returned."""
    _require(result, ("t", "y_d", "y"), "plot_tracking_and_error")
    fig = _figure(fig, (8, 6.4))
    ax_track, ax_err = fig.subplots(2, 1, sharex=True)
    plot_tracking(result, ax=ax_track, title="(a) position tracking")
    plot_error(result, kb=kb, ax=ax_err, title="(b) tracking error")
    ax_track.set_xlabel("")
    if title is None:
        label = _run_label(result)
        title = f"Tracking performance: {label}" if label else "Tracking performance"
    fig.suptitle(_with_status(title, result), fontweight="bold")
    _maybe_save(fig, path)
    return fig


#: (panel title, truth, estimate, truth label, estimate label) of Fig. 7 a-e.
_ESTIMATE_PANELS = (
    ("(a) estimation of $x_1$ (position)", "x1", "x_hat1", r"$x_1$", r"$\hat{x}_1$"),
    ("(b) estimation of $x_2$ (velocity)", "x2", "x_hat2", r"$x_2$", r"$\hat{x}_2$"),
    ("(c) estimation of $x_3$ (load pressure)", "x3", "x_hat3", r"$x_3$", r"$\hat{x}_3$"),
    ("(d) estimation of $\\Delta_1$", "Delta1", "Delta_hat1", r"$\Delta_1$", r"$\hat{\Delta}_1$"),
    ("(e) estimation of $\\Delta_2$", "Delta2", "Delta_hat2", r"$\Delta_2$", r"$\hat{\Delta}_2$"),
)


def plot_estimates(
    result: Result,
    title: str | None = None,
    *,
    errors: bool = False,
    clip_startup: bool = False,
    fig: Figure | None = None,
    path: str | os.PathLike | None = None,
) -> Figure:
    """Observer performance, Fig. 7 analogue: five panels, truth solid and estimate dashed.

    With ``errors=True`` each panel gets a neighbour on its right with the estimation error
    (estimate - truth), which shows what the overlapping curves hide, and the line styles
    are explained once, in a legend above the panels. With ``clip_startup=True`` a panel
    whose start-up spike (the first 5 % of the run) is more than twice the range of the rest
    is clipped to that range, and its title says so and gives the peak with its unit.
    """
    needed = ["t"] + [n for p in _ESTIMATE_PANELS for n in p[1:3]]
    _require(result, needed, "plot_estimates")
    n = len(_ESTIMATE_PANELS)
    fig = _figure(fig, (13 if errors else 9.5, 11.5))
    grid = fig.subplots(n, 2 if errors else 1, sharex=True, squeeze=False)
    t = result.t
    late = t >= t[0] + 0.05 * (t[-1] - t[0])
    for row, (panel, truth, est, truth_tex, est_tex) in zip(grid, _ESTIMATE_PANELS,
                                                               strict=True):
        ax = row[0]
        x, unit, factor = _display(result, truth)
        xh, unit_h, factor_h = _display(result, est)
        ax.plot(*_envelope(t, x), color="tab:blue", linewidth=1.4, label=f"true {truth_tex}")
        ax.plot(*_envelope(t, xh), color="tab:orange", linestyle="--", linewidth=1.4,
                label=f"estimate {est_tex}")
        ylabel = f"{truth_tex} [{unit}]"
        if unit_h != unit:  # only if the estimate was logged in another unit
            ylabel += f" / {est_tex} [{unit_h}]"
        ax.set_ylabel(ylabel)
        note = (_clip_startup(ax, (x, xh), late, result.units[truth], factor)
                if clip_startup else "")
        ax.set_title(panel + note, loc="left", fontsize="medium")
        _finish_axes(ax, xlabel=None, legend=not errors)
        if errors:
            ax_e = row[1]
            e_si = result[est] - result[truth]  # both in the truth's SI unit
            e_late = np.abs(e_si[late]) if late.any() else np.abs(e_si)
            ref = float(np.nanmax(e_late)) if e_late.size else 0.0
            e, e_unit = _prefixed(e_si, result.units[truth], ref)
            ax_e.plot(*_envelope(t, e), color="tab:purple", linewidth=1.1)
            ax_e.axhline(0.0, color="0.4", linewidth=0.8)
            ax_e.set_ylabel(f"{est_tex} - {truth_tex} [{e_unit}]")
            note = (_clip_startup(ax_e, (e,), late, result.units[truth], _scale(e, e_si))
                    if clip_startup else "")
            ax_e.set_title(f"({panel[1]}') estimation error" + note, loc="left",
                           fontsize="medium")
            _finish_axes(ax_e, xlabel=None, legend=False)
    for ax in grid[-1]:
        ax.set_xlabel("time t [s]")
    if errors:
        from matplotlib.lines import Line2D

        handles = [Line2D([], [], color="tab:blue", linewidth=1.4),
                   Line2D([], [], color="tab:orange", linestyle="--", linewidth=1.4),
                   Line2D([], [], color="tab:purple", linewidth=1.1)]
        fig.legend(handles, ["true state (solid)", "ESMO estimate (dashed)",
                             "estimation error = estimate - true"],
                   loc="outside lower center", ncol=3, fontsize="small")
    if title is None:
        label = _run_label(result)
        title = f"ESMO estimation performance: {label}" if label else "ESMO estimation performance"
    fig.suptitle(_with_status(title, result), fontweight="bold")
    _maybe_save(fig, path)
    return fig


def _scale(shown: np.ndarray, si: np.ndarray) -> float:
    """The factor between a signal drawn in ``shown`` units and its SI values."""
    k = np.flatnonzero(si)
    return float(shown[k[0]] / si[k[0]]) if k.size else 1.0


def _clip_startup(ax: Axes, curves, late: np.ndarray, unit: str, factor: float) -> str:
    """Clip ``ax`` to the range of ``curves`` (display units) after the start-up when the
    start-up spike is more than twice that range; returns the note for the panel's title."""
    if not late.any():
        return ""
    lo = min(float(np.nanmin(c[late])) for c in curves)
    hi = max(float(np.nanmax(c[late])) for c in curves)
    full = max(float(np.nanmax(np.abs(c))) for c in curves)
    span = hi - lo
    if not (span > 0 and full > max(abs(lo), abs(hi)) + span):
        return ""
    ax.set_ylim(lo - 0.15 * span, hi + 0.15 * span)
    return f" (start-up clipped, peak {_si_display(full / factor, unit)})"


def plot_comparison(
    results: Mapping[str, Result],
    kb: float | None = None,
    *,
    title: str | None = None,
    ax: Axes | None = None,
    path: str | os.PathLike | None = None,
) -> Figure:
    """Tracking errors of several controllers overlaid, with the ``±kb`` bound.

    ``ax``: the Axes to draw into (default: a new Figure's); the Figure holding it is
    returned.

    ``results`` maps a legend label to a Result. ``kb`` [m] defaults to the ``kb`` found in
    the results' controller configurations (it must be the same in all that give one).
    The legend shows each run's peak ``|z1|``.
    """
    if not results:
        raise ConfigError("plot_comparison needs at least one result", path="results")
    if kb is None:
        found = {k for r in results.values() if (k := _default_kb(r)) is not None}
        if len(found) > 1:
            raise ConfigError(
                f"the results use different kb ({', '.join(f'{k:g}' for k in sorted(found))} m);"
                " pass kb= to choose the bound to draw",
                path="kb",
            )
        kb = found.pop() if found else None
    else:
        kb = _checked_kb(kb)
    if ax is None:
        fig = Figure(figsize=(9, 4.2), layout="constrained")
        ax = fig.add_subplot()
    else:
        fig = _root_figure(ax)
    units = set()
    factor = 1.0
    for label, result in results.items():
        z1_raw, unit_raw = _error_signal(result)
        shown, factor = _DISPLAY_UNITS.get(unit_raw, (unit_raw, 1.0))
        units.add(shown)
        z1 = z1_raw * factor
        peak = float(np.nanmax(np.abs(z1))) if z1.size else float("nan")
        note = "" if result.status == "ok" else f", {result.status}"
        ax.plot(*_envelope(result.t, z1), linewidth=1.2,
                label=f"{label} (peak |z₁| = {_si_display(peak / factor, unit_raw)}{note})")
    if len(units) > 1:
        raise EhssError(f"the results' tracking errors have different units: {sorted(units)}")
    unit = _pretty_unit(units.pop())
    if kb is not None:
        kb_shown = kb * factor
        ax.axhline(kb_shown, label=rf"bound $\pm k_b$ = ±{_si_display(kb, unit_raw)}",
                   gid="kb_upper", **_BOUND_STYLE)
        ax.axhline(-kb_shown, label="_nolegend_", gid="kb_lower", **_BOUND_STYLE)
    ax.set_ylabel(f"tracking error $z_1$ [{unit}]")
    ax.set_title(title or "Tracking error comparison")
    _finish_axes(ax, legend=False)
    # Below the axes: long labels, and overlaid errors leave no empty corner inside.
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2, fontsize="small")
    _maybe_save(fig, path)
    return fig


def plot_overview(
    result: Result,
    kb: float | None = None,
    title: str | None = None,
    *,
    fig: Figure | None = None,
    path: str | os.PathLike | None = None,
) -> Figure:
    """Tracking, tracking error, and the control input: ``Q_L`` and ``u`` when logged.

    The figure has 2 panels plus one for each of ``Q_L`` and ``u`` present in the result;
    ``fig``: a Figure or SubFigure to draw them into (default: a new Figure); returned.
    The title names the run as the user named it (the scenario's ``name``).
    """
    _require(result, ("t", "y_d", "y"), "plot_overview")
    extra = [n for n in ("Q_L", "u") if n in result]
    n_axes = 2 + len(extra)
    fig = _figure(fig, (8, 2.5 * n_axes + 0.6))
    axes = fig.subplots(n_axes, 1, sharex=True)
    plot_tracking(result, ax=axes[0], title="position tracking")
    plot_error(result, kb=kb, ax=axes[1], title="tracking error")
    names = {"Q_L": ("load flow $Q_L$", "tab:green"), "u": ("valve input $u$", "tab:purple")}
    for ax, name in zip(axes[2:], extra, strict=True):
        values, unit, _ = _display(result, name)
        text, color = names[name]
        ax.plot(*_envelope(result.t, values), color=color, linewidth=1.2, label=text)
        ax.set_ylabel(f"{text} [{unit}]")
        ax.set_title("control input" if name == extra[0] else "", loc="center")
        _finish_axes(ax, xlabel=None)
    for ax in axes[:-1]:
        ax.set_xlabel("")
    axes[-1].set_xlabel("time t [s]")
    if title is None:
        label = _run_label(result)
        title = f"Run overview: {label}" if label else "Run overview"
    fig.suptitle(_with_status(title, result), fontweight="bold")
    _maybe_save(fig, path)
    return fig
