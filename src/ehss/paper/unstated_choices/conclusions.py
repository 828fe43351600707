"""The sensitivity study's conclusions: the report's sentences, by topic, generated from the
computed rows (:func:`conclusions`); nothing here is typed in by hand.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from ehss.paper.published import PAPER_REFERENCE, PAPER_TABLES
from ehss.paper.runs import stop_time_text
from ehss.paper.unstated_choices.analysis import CLOSE_FACTOR
from ehss.paper.unstated_choices.variants import ESMO_CONTROLLERS
from ehss.reports.tables import fmt_pct, fmt_sig

if TYPE_CHECKING:  # pragma: no cover
    from ehss.paper.unstated_choices.rows import SensitivityRow, SensitivityStudy

__all__ = ["conclusions"]


def conclusions(study: SensitivityStudy) -> dict[str, list[str]]:
    """Sentences for the report, by topic, generated from the computed rows only."""
    out: dict[str, list[str]] = {}
    ctrls = study.controllers
    cons = study.consistency

    # -- sample count ----------------------------------------------------------------
    ns = [cons[c]["implied_n"] for c in ctrls]
    txt = []
    if ns:
        txt.append(
            "The published CI half-widths and standard deviations (sigma = |CV x mean|, which "
            "equals the RMSE to within "
            f"{fmt_pct(max(abs(cons[c]['sigma_over_rmse'] - 1) for c in ctrls))}) imply "
            "n = (1.96 sigma / half-width)^2 = "
            + ", ".join(f"{c} {cons[c]['implied_n']:.0f}" for c in ctrls)
            + " samples: a 2 s record at 1 kHz (2001 samples)."
        )
    d = study.get("default", ctrls[0]) if ctrls else None
    if d is not None and d.metrics is not None:
        rr = [(c, study.get("default", c)) for c in ctrls]
        rr = [(c, r) for c, r in rr if r is not None and r.metrics is not None]
        if rr:
            txt.append(
                f"With n = {d.metrics['n']} our CI half-width / the paper's equals our RMSE / "
                "the paper's (" + ", ".join(
                    f"{c}: {fmt_sig(r.ci_ratio())} vs {fmt_sig(r.ratio('rmse'))}" for c, r in rr)
                + "), as it must: once n is fixed the CI carries no information beyond the "
                "RMSE.")
        for key in ("log_500hz", "log_250hz", "log_10khz"):
            rows = [study.get(key, c) for c in ctrls]
            rows = [r for r in rows if r is not None and r.metrics is not None]
            if rows:
                label = rows[0].variant.label
                txt.append(
                    f"{label[0].upper() + label[1:]}: n = {rows[0].metrics['n']}, CI "
                    "half-width ratios " + ", ".join(f"{r.controller} {fmt_sig(r.ci_ratio())}"
                                                     for r in rows)
                    + " (they scale as 1/sqrt(n)).")
    out["sample count"] = txt

    # -- start-up transient / window ---------------------------------------------------
    txt = []
    if ctrls:
        txt.append(
            "Every published row is a pure sinusoid: PE/RMSE = "
            + ", ".join(f"{cons[c]['pe_over_rmse']:.3f}" for c in ctrls)
            + " (sqrt(2) = 1.414) and kurtosis "
            + ", ".join(f"{cons[c]['kurtosis']:.4f}" for c in ctrls)
            + " (1.5), so the scored record holds no start-up transient.")
    grow = []
    for c in ctrls:
        d, wr = study.get("default", c), study.get("whole_run", c)
        if d and wr and d.metrics and wr.metrics and d.metrics["pe"] > 0:
            grow.append((c, wr.metrics["pe"] / d.metrics["pe"], wr.metrics["pe"] /
                         wr.metrics["rmse"]))
    if grow:
        txt.append(
            "Scoring the whole run from rest multiplies our PE by "
            + ", ".join(f"{c} {f:.3g} (PE/RMSE {q:.2f})" for c, f, q in grow)
            + ": where the factor is well above 1 the PE is the start-up transient "
            "(z_2(0) = -y_d-dot(0) because the plant starts at rest), which the paper's rows "
            "do not contain.")
    tr = []
    for c in ctrls:
        f2, t2, d = (study.get("first_2s", c), study.get("trajectory_first_2s", c),
                     study.get("default", c))
        if f2 and t2 and d and f2.metrics and t2.metrics and d.metrics:
            tr.append((c, f2.metrics["pe"], t2.metrics["pe"], d.metrics["pe"]))
    if tr:
        txt.append(
            "First 2 s scored, PE from rest vs started on the trajectory vs the steady state: "
            + "; ".join(f"{c} {fmt_sig(a)} / {fmt_sig(b)} / {fmt_sig(s)} m" for c, a, b, s in tr)
            + ". Starting on the trajectory or scoring after the transient gives the same "
            "steady sinusoid; the default keeps the physical start at rest and scores the "
            "last 2 s.")
    out["start-up transient and window"] = txt

    # -- derivative mode -------------------------------------------------------------------
    txt = []
    base_mode = study.base.derivative if isinstance(study.base.derivative, str) else "simulink"
    pairs = []
    for c in ctrls:
        r_d, r_a, r_f = (study.get("default", c), study.get("analytic", c),
                         study.get("filter", c))
        if r_d and r_a and r_d.metrics and r_a.metrics:
            pairs.append((c, r_d, r_a, r_f))
    if pairs:
        txt.append(
            f"PE / paper with {base_mode} vs analytic derivatives: "
            + "; ".join(f"{c} {fmt_sig(d.ratio('pe'))} vs {fmt_sig(a.ratio('pe'))}"
                        for c, d, a, _ in pairs) + ".")
        closer = [c for c, d, a, _ in pairs
                  if abs(math.log(d.ratio("pe"))) < abs(math.log(a.ratio("pe")))]
        txt.append(
            f"{base_mode.capitalize()} derivatives are closer to the paper for "
            f"{', '.join(closer) if closer else 'no row'}"
            + (f" and analytic ones for {', '.join(c for c, *_ in pairs if c not in closer)}"
               if len(closer) < len(pairs) else "") + ".")
        devs = [abs(f.metrics["pe"] / d.metrics["pe"] - 1) for c, d, a, f in pairs
                if f is not None and f.metrics]
        if devs:
            dev = max(devs)
            txt.append(
                f"The command filter gives the {base_mode} result to within {fmt_pct(dev)}: both "
                "approximate the exact time derivative of alpha_1, alpha_2.")
        preds = [(c, a) for c, d, a, _ in pairs if a.prediction and a.metrics]
        if preds:
            txt.append(
                "The analytic chain rule evaluates x_2-dot on the design model, without the "
                "unknown Delta_1, which feeds (k_2 + k_1 g - theta_2) Delta_tilde_1/theta_1 "
                "into z_3-dot; the linearised error dynamics predict the resulting PE "
                + ", ".join(f"{c} {fmt_sig(a.prediction['amplitude'])} m (simulated "
                            f"{fmt_sig(a.metrics['pe'])} m)" for c, a in preds) + ".")
    out["virtual-control derivatives"] = txt

    # -- integration step -------------------------------------------------------------
    txt = []
    for key in ("dt_1e-5", "dt_1e-7"):
        devs = []
        for c in ctrls:
            r, d = study.get(key, c), study.get("default", c)
            if r and d and r.metrics and d.metrics:
                devs.append((c, r.metrics["pe"] / d.metrics["pe"] - 1))
        if devs:
            worst = max(devs, key=lambda x: abs(x[1]))
            txt.append(
                f"{study.get(key, devs[0][0]).variant.label}: PE changes by at most "
                f"{fmt_pct(abs(worst[1]))} ({worst[0]}) against dt = {study.base.dt:g} s.")
    out["integration step"] = txt

    # -- sampled law ------------------------------------------------------------------
    txt = []
    fails = [(c, study.get("sampled_1ms", c)) for c in ctrls]
    fails = [(c, r) for c, r in fails if r is not None]
    if fails:
        bad = [c for c, r in fails if r.status != "ok"]
        worse = [(c, r.ratio("pe")) for c, r in fails if r.status == "ok"]
        parts = []
        if bad:
            parts.append(f"stops {', '.join(bad)} (" + "; ".join(
                (r.message.split(':')[0] if r.message else r.status) for c, r in fails
                if r.status != "ok") + ")")
        if worse:
            parts.append("gives PE / paper " + ", ".join(f"{c} {fmt_sig(x)}" for c, x in worse))
        txt.append("A law sampled at 1 ms with zero-order hold " + " and ".join(parts)
                   + ": the paper's simulation evaluated its laws continuously (or much "
                   "faster than the bench's 1 kHz).")
    out["law evaluation"] = txt

    # -- Delta_2 sign --------------------------------------------------------------------
    txt = []
    sg = []
    for c in ctrls:
        r, d = study.get("delta2_minus", c), study.get("default", c)
        if r and d and r.metrics and d.metrics:
            sg.append((c, d.metrics["rsr"], r.metrics["rsr"], PAPER_TABLES[c]["rsr"]))
    if sg:
        txt.append(
            "RSR with Delta_2 entering as in (9)/(47) vs as printed in (5) vs the paper: "
            + "; ".join(f"{c} {a:.5f} / {b:.5f} / {p:.4f}" for c, a, b, p in sg)
            + ". RSR - 1 is the in-phase part of the error over the reference amplitude, so "
            "its sign says whether the error adds to y_d or subtracts from it.")
        plain = [(c, a, b, p) for c, a, b, p in sg if c not in ESMO_CONTROLLERS]
        plus = [c for c, a, b, p in plain if (a - 1) * (p - 1) > 0]
        minus = [c for c, a, b, p in plain if (b - 1) * (p - 1) > 0]
        if plain:
            txt.append(
                "Without an observer the sign of RSR - 1 matches the paper for "
                f"{', '.join(plus) or 'no row'} with the (9)/(47) sign and for "
                f"{', '.join(minus) or 'no row'} with the (5) sign"
                + (", so the published signs do not single out one convention"
                   if plus and minus else "")
                + "; the ESMO-based rows barely change (the ESMO estimates Delta_2 whatever "
                "its sign). The derivation's (9)/(47) sign is kept.")
    out["sign of Delta_2"] = txt

    # -- the paper's own rows ---------------------------------------------------------------
    txt = []
    names = {"nse": "NSE", "rsr": "RSR", "r2": "R-squared"}
    for c in ctrls:
        k = cons[c]
        if not k["inconsistent"]:
            continue
        parts = []
        if "nse" in k["inconsistent"]:
            parts.append(f"its NSE implies RMSE = {fmt_sig(k['rmse_from_nse'])} m "
                         f"({fmt_sig(k['rmse_from_nse_over_rmse'])} x the published RMSE)")
        if "rsr" in k["inconsistent"]:
            parts.append("its RSR implies an in-phase error of "
                         f"{fmt_sig(abs(k['inphase_from_rsr']))} m "
                         f"({fmt_sig(k['inphase_over_pe'])} x the published PE)")
        if "r2" in k["inconsistent"]:
            parts.append(f"its R-squared implies at least {fmt_sig(k['rmse_floor_from_r2'])} m of "
                         "error not explained by a gain on y_d (more than the published RMSE)")
        txt.append(f"{c}: " + "; ".join(parts) + ". "
                   + ", ".join(names[x] for x in k["inconsistent"])
                   + " disagree with the row's own PE and RMSE beyond rounding, so no single "
                   "run can match every cell of it.")
    ok_rows = [c for c in ctrls if not cons[c]["inconsistent"]]
    if ok_rows:
        txt.append("The other rows (" + ", ".join(ok_rows) + ") are consistent within rounding: "
                   "their error is a sinusoid in phase with y_d of amplitude PE = "
                   "|RSR - 1| x 0.01 m.")
    txt.append(
        "mean, median, skewness and CV of a zero-mean periodic error depend on where the "
        "window cuts the sinusoid: the paper's |mean| / RMSE is "
        + ", ".join(f"{cons[c]['mean_over_rmse']:.1e}" for c in ctrls)
        + ", i.e. numerically zero, so their ratios are not meaningful; compare kurtosis "
        "(1.5 for a sinusoid) and the CI half-width.")
    out["the published rows"] = txt

    # -- valve ----------------------------------------------------------------------------
    txt = []
    sat = [(c, study.get("valve", c)) for c in ctrls]
    sat = [(c, r) for c, r in sat if r is not None and r.saturation is not None]
    if sat:
        par = study.base.scenario(sat[0][0]).plant.params
        q_d2 = 2e9 / par.theta5 * 6e4
        q_max = par.Q_r * math.sqrt(par.p_s / par.dp_r) * 6e4
        txt.append(
            "With the servo valve (3)-(4) in the loop the voltage sits at +-u_max for "
            + ", ".join(f"{c} {fmt_pct(r.saturation)}" for c, r in sat)
            + f" of the window: Delta_2 = 2e9 Pa/s alone asks for Q_L = Delta_2/theta_5 = "
            f"{q_d2:.3g} L/min, while the valve delivers at most Q_r sqrt(p_s/Delta p_r) = "
            f"{q_max:.3g} L/min (at p_L = 0). The paper's simulation gives Q_L to the plant "
            "directly, as the default does.")
    out["servo valve"] = txt

    # -- per-row verdict ----------------------------------------------------------------
    txt = ["Closest: the smallest |log(PE ours / paper)| among the rows whose error has the "
           "paper's shape (a steady sinusoid, PE/RMSE within 10 % of sqrt(2)); 'close' means "
           f"within a factor {CLOSE_FACTOR:g}."]
    for c in ctrls:
        best = study.closest(c)
        d = study.get("default", c)
        if best is None or d is None or d.metrics is None:
            continue
        rb, rd = best.ratio("pe"), d.ratio("pe")
        close = 1 / CLOSE_FACTOR <= rb <= CLOSE_FACTOR
        if best is d:
            s = f"{c}: PE / paper = {fmt_sig(rd)} by default, and no variant comes closer"
        else:
            s = (f"{c}: PE / paper = {fmt_sig(rd)} by default; the closest variant is "
                 f"'{best.variant.label}' at {fmt_sig(rb)}")
        s += " (within a factor 1.5)." if close else " (not within a factor 1.5)."
        s += _why(c, study, d)
        txt.append(s)
    out["verdict per row"] = txt
    return out


def _why(c: str, study: SensitivityStudy, d: SensitivityRow) -> str:
    """The reason the numbers give for the default row's distance from the paper."""
    p = PAPER_TABLES[c]
    pred = d.prediction
    if pred is None or d.z1 is None:
        return ""
    amp = PAPER_REFERENCE[0]
    quad = abs(d.z1.imag) / max(abs(d.z1), 1e-300)
    s = (f" Its steady error has a fundamental of {fmt_sig(abs(d.z1))} m, "
         f"{100 * quad:.0f} % of it in quadrature with y_d; the "
         f"linearised error dynamics predict {fmt_sig(pred['amplitude'])} m.")
    if c in ("BC", "OCNCS"):
        need = p["pe"] / pred["amplitude"]
        if not (1 / CLOSE_FACTOR <= need <= CLOSE_FACTOR):
            s += (f" With the stated gains and Delta_1 = 2 sin(2 pi t), Delta_2 = 2e9 sin(2 pi t)"
                  f" the paper's PE needs {fmt_sig(need)} x that input (or k_1 k_2 about "
                  f"{fmt_sig(need)} x smaller).")
            r = study.get("signs_paper", c)
            if r is not None and r.status != "ok":
                s += (" The printed signs do not help: that run "
                      f"{'diverged' if r.status == 'diverged' else r.status}"
                      f"{stop_time_text(r.stop_time)}.")
            s += " The published row is not reachable from the stated law, gains and inputs."
            r = study.get("bc_experiment_gains", c)
            if r is not None and r.metrics is not None:
                s += (f" With the experiment's gains the BC's PE is {fmt_sig(r.metrics['pe'])} m "
                      f"({fmt_sig(r.ratio('pe'))} x the paper): the BC row scales with the gains.")
    else:
        per2 = pred["per_delta2"]
        need2 = p["pe"] / per2 if per2 > 0 else float("nan")
        d2amp = 2e9
        frac_now = abs(d.d2_err) / d2amp if d.d2_err is not None else float("nan")
        paper_inphase = (p["rsr"] - 1.0) * amp
        s += (f" Its residual is the ESMO's lag: |Delta_2 - Delta_hat_2| = "
              f"{fmt_sig(abs(d.d2_err) if d.d2_err is not None else None)} Pa/s "
              f"({fmt_pct(frac_now)} of Delta_2), |Delta_1 - Delta_hat_1| = "
              f"{fmt_sig(abs(d.d1_err) if d.d1_err is not None else None)} m/s^2, mostly in "
              f"quadrature. The paper's row is in phase (RSR - 1 = {p['rsr'] - 1:+.4f}, i.e. "
              f"{fmt_sig(abs(paper_inphase))} m) and would need an uncompensated in-phase "
              f"Delta_2 of {fmt_sig(need2)} Pa/s ({fmt_pct(need2 / d2amp)} of Delta_2), which "
              "the stated ESMO gains do not leave.")
    return s
