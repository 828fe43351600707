"""The answers of a study, as a report (HTML + Markdown, figures as PNG and SVG).

* per controller, the probability that |z1| < k_b held over the whole run (every integration
  step; ``kb_held``) with a 95 % Wilson score interval and the Clopper-Pearson (exact)
  interval (:func:`proportion_interval`, from :meth:`scipy.stats.binomtest`);
* PE and RMSE distributions: quantiles, box/violin plots and empirical CDFs;
* the paired comparison of every two controllers on the same draws: how often one has the
  lower PE, the median PE ratio, the Wilcoxon signed-rank test, and the draws where only one
  of them held |z1| < k_b;
* Sobol indices of PE per parameter (first order S1 and total ST, SALib's Saltelli estimator;
  for a ``kind = "sobol"`` study), Morris elementary effects (mu*, mu, sigma, SALib's
  estimator; for a ``kind = "morris"`` study) and, for every study, Spearman rank correlations
  of PE with each parameter;
* a robustness map: the violation probability and the median PE over two parameters
  (``study.heatmap``, default the first two), as heat maps.

Everything is computed from the study table (:func:`ehss.study.load_study`); the figures are
drawn on :class:`matplotlib.figure.Figure` objects (no pyplot, no display needed).
"""

from __future__ import annotations

import math
from itertools import combinations
from pathlib import Path

import numpy as np

from ehss.reports.document import Block, render_html, render_markdown
from ehss.reports.plots import save_figure

__all__ = ["morris_indices", "paired_comparison", "proportion_interval", "sobol_indices",
           "summary", "write_report"]


def proportion_interval(k: int, n: int, level: float = 0.95,
                        method: str = "wilson") -> tuple[float, float]:
    """Confidence interval of a binomial proportion ``k / n``: ``method`` 'wilson' (score
    interval) or 'exact' (Clopper-Pearson), by :meth:`scipy.stats.binomtest`. (nan, nan) for
    n = 0."""
    from scipy.stats import binomtest

    if n == 0:
        return math.nan, math.nan
    ci = binomtest(int(k), int(n)).proportion_ci(confidence_level=level, method=method)
    return float(ci.low), float(ci.high)


def summary(df, labels) -> list[dict]:
    """Per controller: runs, runs finished, kb held (count, share, Wilson and exact 95 %
    intervals) and PE/RMSE quantiles."""
    out = []
    for lab in labels:
        g = df[df["controller"] == lab]
        n, k = len(g), int(g["kb_held"].sum())
        row = {"controller": lab, "runs": n, "finished": int((g["status"] == "ok").sum()),
               "kb_held": k, "p": k / n if n else math.nan,
               "wilson": proportion_interval(k, n), "exact": proportion_interval(k, n,
                                                                                  method="exact")}
        for key in ("pe", "rmse"):
            v = g[key].to_numpy(dtype=float)
            v = v[np.isfinite(v)]
            row[key] = ({q: float(np.quantile(v, q)) for q in (0.05, 0.5, 0.95)}
                        | {"max": float(v.max()), "mean": float(v.mean())}) if v.size else {}
        out.append(row)
    return out


def paired_comparison(df, a: str, b: str) -> dict:
    """Controllers ``a`` and ``b`` on the same draws: draws scored by both, how often ``a``
    has the lower PE, the median of PE_a / PE_b, the Wilcoxon signed-rank p-value of PE_a -
    PE_b, and the draws where only one held |z1| < k_b."""
    from scipy.stats import wilcoxon

    A = df[df["controller"] == a].set_index("draw")
    B = df[df["controller"] == b].set_index("draw")
    common = A.index.intersection(B.index)
    pa, pb = A.loc[common, "pe"].to_numpy(float), B.loc[common, "pe"].to_numpy(float)
    ok = np.isfinite(pa) & np.isfinite(pb)
    pa, pb = pa[ok], pb[ok]
    ha, hb = A.loc[common, "kb_held"].to_numpy(bool), B.loc[common, "kb_held"].to_numpy(bool)
    out = {"a": a, "b": b, "draws": int(ok.sum()),
           "a_lower": float(np.mean(pa < pb)) if pa.size else math.nan,
           "median_ratio": float(np.median(pa / pb)) if pa.size and np.all(pb > 0) else math.nan,
           "only_a_held": int(np.sum(ha & ~hb)), "only_b_held": int(np.sum(hb & ~ha)),
           "p_wilcoxon": math.nan}
    if pa.size >= 2 and np.any(pa != pb):
        out["p_wilcoxon"] = float(wilcoxon(pa, pb).pvalue)
    return out


def _metric_by_draw(spec, df, label: str, metric: str) -> np.ndarray | None:
    """``metric`` of controller ``label`` in draw order, what SALib's estimators take (None
    unless every draw of the design was scored)."""
    y = df[df["controller"] == label].sort_values("draw")[metric].to_numpy(float)
    return y if y.size == spec.draws() and np.all(np.isfinite(y)) else None


def sobol_indices(spec, df, label: str, metric: str = "pe") -> dict | None:
    """S1 and ST (with 95 % half-widths) of ``metric`` per parameter for controller
    ``label`` of a ``kind = "sobol"`` study (SALib's Saltelli/Jansen estimators); None when
    the study is of another kind or a run was not scored."""
    y = _metric_by_draw(spec, df, label, metric) if spec.kind == "sobol" else None
    if y is None:
        return None
    from SALib.analyze import sobol

    res = sobol.analyze(spec.salib_problem(), y, calc_second_order=False, seed=spec.seed)
    return {p.name: {"S1": float(res["S1"][i]), "S1_conf": float(res["S1_conf"][i]),
                     "ST": float(res["ST"][i]), "ST_conf": float(res["ST_conf"][i])}
            for i, p in enumerate(spec.parameters)}


def morris_indices(spec, df, label: str, metric: str = "pe") -> dict | None:
    """Morris screening of ``metric`` per parameter for controller ``label`` of a
    ``kind = "morris"`` study (SALib's estimator on the study's own trajectories): mu* (the
    mean absolute elementary effect, with its 95 % bootstrap half-width), mu and sigma, in the
    metric's unit per unit of the level coordinate (:mod:`ehss.study.spec`); None when the
    study is of another kind or a run was not scored."""
    y = _metric_by_draw(spec, df, label, metric) if spec.kind == "morris" else None
    if y is None:
        return None
    from SALib.analyze import morris

    res = morris.analyze(spec.salib_problem(), spec.morris_grid(), y,
                         num_levels=spec.morris_levels, seed=spec.seed)
    return {p.name: {"mu_star": float(res["mu_star"][i]),
                     "mu_star_conf": float(res["mu_star_conf"][i]),
                     "mu": float(res["mu"][i]), "sigma": float(res["sigma"][i])}
            for i, p in enumerate(spec.parameters)}


def _spearman(df, label, names, metric="pe") -> dict:
    from scipy.stats import spearmanr

    g = df[df["controller"] == label]
    y = g[metric].to_numpy(float)
    out = {}
    for n in names:
        x = g[n].to_numpy()
        ok = np.isfinite(y)
        try:
            x = x.astype(float)
        except (TypeError, ValueError):
            out[n] = math.nan
            continue
        ok &= np.isfinite(x)
        out[n] = (float(spearmanr(x[ok], y[ok]).statistic)
                  if ok.sum() > 2 and np.ptp(x[ok]) > 0 and np.ptp(y[ok]) > 0 else math.nan)
    return out


# ----------------------------------------------------------------------------- figures
def _fig_distributions(df, labels, key, unit):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9, 3.8), layout="constrained")
    ax1, ax2 = fig.subplots(1, 2)
    data = []
    for lab in labels:
        v = df.loc[df["controller"] == lab, key].to_numpy(float)
        data.append(v[np.isfinite(v) & (v > 0)])
    shown = [d for d in data if d.size]
    pos = [i + 1 for i, d in enumerate(data) if d.size]
    if shown:
        parts = ax1.violinplot([np.log10(d) for d in shown], positions=pos, showextrema=False)
        for b in parts["bodies"]:
            b.set_alpha(0.35)
        ax1.boxplot([np.log10(d) for d in shown], positions=pos, widths=0.25, showfliers=True,
                    flierprops={"markersize": 2})
    ax1.set_xticks(range(1, len(labels) + 1), labels, rotation=20)
    ax1.set_ylabel(f"log10 {key.upper()} [{unit}]")
    ax1.set_title(f"{key.upper()} per controller (box and violin)")
    for lab, d in zip(labels, data, strict=True):
        if d.size:
            s = np.sort(d)
            ax2.step(s, np.arange(1, s.size + 1) / s.size, where="post", label=lab)
    ax2.set_xscale("log")
    ax2.set_xlabel(f"{key.upper()} [{unit}]")
    ax2.set_ylabel("fraction of runs")
    ax2.set_title(f"empirical CDF of {key.upper()}")
    ax2.grid(alpha=0.3)
    ax2.legend(fontsize=8)
    return fig


def _fig_paired(df, labels):
    from matplotlib.figure import Figure

    ref = labels[-1]
    fig = Figure(figsize=(6.5, 4), layout="constrained")
    ax = fig.subplots()
    R = df[df["controller"] == ref].set_index("draw")["pe"]
    for lab in labels[:-1]:
        A = df[df["controller"] == lab].set_index("draw")["pe"]
        r = (A / R.reindex(A.index)).to_numpy(float)
        r = r[np.isfinite(r) & (r > 0)]
        if r.size:
            s = np.sort(np.log10(r))
            ax.step(s, np.arange(1, s.size + 1) / s.size, where="post", label=f"{lab} / {ref}")
    ax.axvline(0.0, color="k", lw=0.8)
    ax.set_xlabel(f"log10(PE of controller / PE of {ref}) on the same draw")
    ax.set_ylabel("fraction of draws")
    ax.set_title("paired comparison (right of 0: worse than " + ref + ")")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def _bins(x: np.ndarray, nb: int) -> np.ndarray:
    u = np.unique(x)
    if u.size <= nb:
        return np.concatenate([u[:1] - 0.5 * _gap(u), (u[1:] + u[:-1]) / 2,
                               u[-1:] + 0.5 * _gap(u)])
    return np.linspace(x.min(), x.max(), nb + 1)


def _gap(u):
    return float(np.min(np.diff(u))) if u.size > 1 else max(abs(float(u[0])) * 0.1, 1.0)


def _fig_heatmap(df, labels, px, py, nb=8):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(3.2 * len(labels), 5.6), layout="constrained")
    axes = np.atleast_2d(fig.subplots(2, len(labels), squeeze=False))
    x_all, y_all = df[px].to_numpy(float), df[py].to_numpy(float)
    bx, by = _bins(x_all, nb), _bins(y_all, nb)
    for j, lab in enumerate(labels):
        g = df[df["controller"] == lab]
        x, y = g[px].to_numpy(float), g[py].to_numpy(float)
        ix = np.clip(np.searchsorted(bx, x, side="right") - 1, 0, len(bx) - 2)
        iy = np.clip(np.searchsorted(by, y, side="right") - 1, 0, len(by) - 2)
        viol = np.full((len(by) - 1, len(bx) - 1), np.nan)
        pe = np.full_like(viol, np.nan)
        held = g["kb_held"].to_numpy(bool)
        pev = g["pe"].to_numpy(float)
        for a in range(len(bx) - 1):
            for b in range(len(by) - 1):
                m = (ix == a) & (iy == b)
                if m.any():
                    viol[b, a] = 1.0 - held[m].mean()
                    v = pev[m][np.isfinite(pev[m]) & (pev[m] > 0)]
                    pe[b, a] = np.log10(np.median(v)) if v.size else np.nan
        im = axes[0, j].pcolormesh(bx, by, viol, vmin=0, vmax=1, cmap="Reds")
        axes[0, j].set_title(f"{lab}: P(|z1| >= k_b)", fontsize=9)
        fig.colorbar(im, ax=axes[0, j], fraction=0.05)
        im2 = axes[1, j].pcolormesh(bx, by, pe, cmap="viridis")
        axes[1, j].set_title(f"{lab}: log10 median PE [m]", fontsize=9)
        fig.colorbar(im2, ax=axes[1, j], fraction=0.05)
        for ax in axes[:, j]:
            ax.set_xlabel(px)
            ax.set_ylabel(py)
    return fig


def _fig_sobol(indices: dict):
    from matplotlib.figure import Figure

    labs = list(indices)
    names = list(next(iter(indices.values())))
    fig = Figure(figsize=(max(6, 1.2 * len(names) * len(labs) / 2), 3.8), layout="constrained")
    ax = fig.subplots()
    w = 0.8 / (2 * len(labs))
    x = np.arange(len(names))
    for k, lab in enumerate(labs):
        for m, key in enumerate(("S1", "ST")):
            v = [indices[lab][n][key] for n in names]
            e = [indices[lab][n][f"{key}_conf"] for n in names]
            ax.bar(x + (2 * k + m) * w - 0.4 + w / 2, v, w, yerr=e, capsize=2,
                   label=f"{lab} {key}", alpha=0.9 if key == "ST" else 0.55)
    ax.set_xticks(x, names, rotation=20)
    ax.set_ylabel("Sobol index of PE")
    ax.set_title("first-order (S1) and total (ST) Sobol indices of PE")
    ax.legend(fontsize=7, ncol=2)
    ax.grid(alpha=0.3, axis="y")
    return fig


def _fig_morris(indices: dict):
    """mu* (bars, with the bootstrap half-width) and sigma (dots) of PE per parameter, one
    panel per controller, on a log axis in um (effects span decades between controllers)."""
    from matplotlib.figure import Figure

    labs = list(indices)
    names = list(next(iter(indices.values())))
    fig = Figure(figsize=(4.2 * len(labs), 0.45 * len(names) + 1.6), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(labs), sharey=True))
    y = np.arange(len(names))
    for ax, lab in zip(axes, labs, strict=True):
        v = indices[lab]
        mu = np.array([v[n]["mu_star"] for n in names]) * 1e6
        conf = np.array([v[n]["mu_star_conf"] for n in names]) * 1e6
        sig = np.array([v[n]["sigma"] for n in names]) * 1e6
        ax.barh(y, mu, xerr=np.minimum(conf, 0.999 * mu), capsize=2, alpha=0.7, label="mu*")
        ax.plot(sig, y, "k.", label="sigma")
        pos = np.concatenate([mu[mu > 0], sig[sig > 0]])
        if pos.size:
            ax.set_xscale("log")
            ax.set_xlim(pos.min() / 3, pos.max() * 3)
        ax.set_yticks(y, names)
        ax.invert_yaxis()
        ax.set_xlabel("PE effect [um per level range]")
        ax.set_title(lab, fontsize=9)
        ax.grid(alpha=0.3, axis="x")
    axes[-1].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.suptitle("Morris screening of PE: mu* (importance) and sigma (interaction)",
                 fontsize=10)
    return fig


# ----------------------------------------------------------------------------- the report
def _g(v, digits=3):
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else \
        f"{v:.{digits}g}"


def write_report(spec, df, folder: Path) -> list[Path]:
    """Write ``report.html``, ``report.md`` and the figures (PNG and SVG) into ``folder``;
    returns the files."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    labels = [lab for lab in spec.labels if (df["controller"] == lab).any()]
    names = [p.name for p in spec.parameters]
    files: list[Path] = []
    doc: list[Block] = [Block("h1", f"Study '{spec.name}': {spec.kind}, {spec.draws()} draws x "
                                    f"{len(labels)} controllers")]
    win = (f"t in [{spec.window[0]:.6g}, {spec.window[1]:.6g}] s" if spec.window is not None
           else "the whole run")
    doc.append(Block("p", f"{len(df)} runs; seed {spec.seed}; the same draws (and noise seed) "
                          f"for every controller. Metrics (Tables 2-3) on {win}; |z1| < k_b "
                          "is checked at every integration step of the whole run."))
    doc.append(Block("table", header=["parameter", "path", "distribution"],
                     rows=[[p.name, f"`{p.path}`", p.describe() if spec.kind != "sweep"
                            else f"grid {p.grid(spec.nominal(p))}"] for p in spec.parameters]))

    summ = summary(df, labels)
    doc.append(Block("h2", "Probability that |z1| < k_b held over the whole run"))
    doc.append(Block("table", header=["controller", "runs", "finished", "held", "P(held)",
                                      "95 % Wilson", "95 % Clopper-Pearson"],
                     rows=[[s["controller"], str(s["runs"]), str(s["finished"]),
                            str(s["kb_held"]), _g(s["p"], 4),
                            f"[{_g(s['wilson'][0], 4)}, {_g(s['wilson'][1], 4)}]",
                            f"[{_g(s['exact'][0], 4)}, {_g(s['exact'][1], 4)}]"]
                           for s in summ]))

    doc.append(Block("h2", "PE and RMSE distributions"))
    rows = []
    for s in summ:
        for key in ("pe", "rmse"):
            q = s[key]
            rows.append([s["controller"], key.upper()] + ([_g(q[0.05]), _g(q[0.5]),
                         _g(q[0.95]), _g(q["max"])] if q else ["-"] * 4))
    doc.append(Block("table", header=["controller", "metric [m]", "5 %", "median", "95 %",
                                      "max"], rows=rows))
    for key in ("pe", "rmse"):
        f = save_figure(_fig_distributions(df, labels, key, "m"), folder / f"{key}_distribution",
                        ("png", "svg"))
        files += f
        doc.append(Block("figure", text=f"{key.upper()} per controller: box/violin plots "
                                        "(log scale) and empirical CDFs", path=f[0], alt=f[1]))

    if len(labels) >= 2:
        doc.append(Block("h2", "Paired comparison on the same draws"))
        prs = [paired_comparison(df, a, b) for a, b in combinations(labels, 2)]
        doc.append(Block("table", header=["A", "B", "draws", "P(PE_A < PE_B)",
                                          "median PE_A/PE_B", "Wilcoxon p", "only A held",
                                          "only B held"],
                         rows=[[p["a"], p["b"], str(p["draws"]), _g(p["a_lower"]),
                                _g(p["median_ratio"]), _g(p["p_wilcoxon"]),
                                str(p["only_a_held"]), str(p["only_b_held"])] for p in prs]))
        f = save_figure(_fig_paired(df, labels), folder / "paired", ("png", "svg"))
        files += f
        doc.append(Block("figure", text="PE ratios on the same draws", path=f[0], alt=f[1]))

    doc.append(Block("h2", "Which parameter matters: sensitivity of PE"))
    indices = {lab: sobol_indices(spec, df, lab) for lab in labels}
    if all(v is not None for v in indices.values()) and indices:
        doc.append(Block("table", header=["controller", "parameter", "S1", "+-", "ST", "+-"],
                         rows=[[lab, n, _g(v[n]["S1"]), _g(v[n]["S1_conf"]), _g(v[n]["ST"]),
                                _g(v[n]["ST_conf"])] for lab, v in indices.items() for n in v]))
        f = save_figure(_fig_sobol(indices), folder / "sobol", ("png", "svg"))
        files += f
        doc.append(Block("figure", text="Sobol indices of PE (95 % bootstrap half-widths)",
                         path=f[0], alt=f[1]))
    elif spec.kind != "morris":
        why = ("this study is not of kind 'sobol' (the Saltelli design the estimators need)"
               if spec.kind != "sobol" else "some runs were not scored (PE is NaN)")
        doc.append(Block("p", f"Sobol indices: not computed: {why}; run a kind = 'sobol' "
                              "study for S1 and ST, or a kind = 'morris' study to screen."))
    if spec.kind == "morris":
        mor = {lab: morris_indices(spec, df, lab) for lab in labels}
        if mor and all(v is not None for v in mor.values()):
            doc.append(Block("p", f"Morris screening ({spec.n} trajectories, "
                                  f"{spec.morris_levels} levels): elementary effects of PE per "
                                  "unit of the level coordinate (first to last level); mu* "
                                  "ranks importance, sigma shows interaction or nonlinearity."))
            doc.append(Block("table", header=["controller", "parameter", "mu* [m]", "+-",
                                              "mu [m]", "sigma [m]"],
                             rows=[[lab, n, _g(v[n]["mu_star"]), _g(v[n]["mu_star_conf"]),
                                    _g(v[n]["mu"]), _g(v[n]["sigma"])]
                                   for lab, v in mor.items() for n in v]))
            f = save_figure(_fig_morris(mor), folder / "morris", ("png", "svg"))
            files += f
            doc.append(Block("figure", text="Morris mu* against sigma of PE per parameter",
                             path=f[0], alt=f[1]))
        else:
            doc.append(Block("p", "Morris indices: not computed: some runs were not scored "
                                  "(PE is NaN)."))
    doc.append(Block("p", "Spearman rank correlation of PE with each parameter:"))
    doc.append(Block("table", header=["controller", *names],
                     rows=[[lab, *(_g(v) for v in _spearman(df, lab, names).values())]
                           for lab in labels]))

    numeric = [n for n in names if np.issubdtype(df[n].dtype, np.number)]
    heat = list(spec.heatmap) if spec.heatmap else numeric[:2]
    if len(heat) == 2 and all(h in numeric for h in heat):
        doc.append(Block("h2", f"Robustness map over {heat[0]} and {heat[1]}"))
        f = save_figure(_fig_heatmap(df, labels, *heat), folder / "robustness_map",
                        ("png", "svg"))
        files += f
        doc.append(Block("figure", text=f"violation probability and median PE over {heat[0]} "
                                        f"and {heat[1]} (other parameters averaged over)",
                         path=f[0], alt=f[1]))
    md = folder / "report.md"
    md.write_text(render_markdown(doc, folder))
    html = folder / "report.html"
    html.write_text(render_html(doc, folder, title=f"ehss study {spec.name}"))
    return [*files, md, html]
