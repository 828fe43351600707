"""The report of the experimental study on the simulated bench: ``results.json``,
``table4.csv`` / ``table5.csv``, Figs 9-13, and ``report.md`` / a self-contained
``report.html`` whose sections (:func:`report_sections`) and sentences are generated from the
study's numbers (:mod:`ehss.paper.bench_study`); :func:`table_text` prints Tables 4-5.
"""

from __future__ import annotations

import html
import json
from pathlib import Path

from ehss._version import __version__
from ehss.outputs import write_text_atomic
from ehss.paper.bench_setup import (
    BENCH_UNCERTAINTIES,
    DT,
    EXTRA_LABELS,
    KB,
    PERTURBATIONS,
    SCATTER_NEGLIGIBLE,
    TS,
)
from ehss.paper.published import CONTROLLERS, KEY_LABELS, TABLE4_KEYS, TABLE5_KEYS
from ehss.paper.runs import ratio
from ehss.reports.tables import fmt, fmt_ratio, html_table, markdown_table, write_csv, write_json

__all__ = ["DISCLAIMER", "report_sections", "table_text", "write_bench_outputs"]


def _summary_table(rows: dict, keys, labels) -> tuple[list[str], list[list[str]]]:
    """Rows controller x metric: median, IQR, range, CI of the median, paper, paper's place."""
    header = ["controller", "metric", "median", "q25 .. q75", "min .. max", "95% CI of median",
              "paper", "seeds below paper"]
    cells = []
    for name, r in rows.items():
        for k in keys:
            sm = r["summary"].get(k, {})
            if not sm.get("n"):
                continue
            p = sm.get("paper")
            cells.append([
                name, labels.get(k, k), fmt(sm["median"], k),
                f"{fmt(sm['q25'], k)} .. {fmt(sm['q75'], k)}",
                f"{fmt(sm['min'], k)} .. {fmt(sm['max'], k)}",
                f"{fmt(sm['ci_median_low'], k)} .. {fmt(sm['ci_median_high'], k)}",
                fmt(p, k),
                "-" if p is None else f"{sm['paper_share_below'] * 100:.0f} %"
                + ("" if sm["paper_in_range"] else " (outside range)"),
            ])
    return header, cells


#: The per-seed columns of the report beyond Tables 4-5.
PER_SEED_EXTRA = ("saturation_share", "reversals_per_s")


def _per_seed_table(rows: dict) -> tuple[list[str], list[list[str]]]:
    """Rows controller x seed: the status and every metric of Tables 4-5, the saturation
    share and the sign reversals of u per second of that run."""
    keys = TABLE4_KEYS + TABLE5_KEYS + PER_SEED_EXTRA
    header = ["controller", "seed", "status"] + [KEY_LABELS.get(k, EXTRA_LABELS.get(k, k))
                                                 for k in keys]
    cells = []
    for name, r in rows.items():
        ps = r["per_seed"]
        for i, sd in enumerate(r["seeds"]):
            cells.append([name, str(sd), ps["status"][i]] + [fmt(ps[k][i], k) for k in keys])
    return header, cells


def _table(rows: dict, keys) -> tuple[list[str], list[list[str]]]:
    """Table 4 or 5 laid out like Tables 2-3 of the simulation report: one row per controller,
    one column per metric, each cell 'ours / paper (ours / paper)' with ours the median over
    the seeds."""
    header = ["controller"] + [KEY_LABELS[k] for k in keys]
    cells = []
    for name, r in rows.items():
        line = [name]
        for k in keys:
            o, p = r["metrics"].get(k), r["paper"].get(k)
            line.append(f"{fmt(o, k)} / {fmt(p, k)} ({fmt_ratio(ratio(o, p))})")
        cells.append(line)
    return header, cells


def _write_table(path: Path, rows: dict, keys) -> Path:
    """One row per controller: per metric ours (the median), the paper's, their ratio, the
    quartiles and range over the seeds and, where the converged rows were run, the converged
    median and ours - converged (empty with --no-converged)."""
    header = ["controller"] + [c for k in keys for c in (k, f"{k}_paper", f"{k}_ratio",
                                                          f"{k}_q25", f"{k}_q75", f"{k}_min",
                                                          f"{k}_max", f"{k}_converged",
                                                          f"{k}_minus_converged")]
    lines = []
    for name, r in rows.items():
        line = [name]
        conv = r.get("converged")
        for k in keys:
            o, p = r["metrics"].get(k), r["paper"].get(k)
            sm = r["summary"].get(k, {})
            line += [o, p, ratio(o, p)] + [sm.get(q) for q in ("q25", "q75", "min", "max")]
            line += ([conv["metrics"].get(k), conv["difference"].get(k)] if conv else
                     [None, None])
        lines.append(line)
    return write_csv(path, header, lines)


def _converged_section(rows: dict, data: dict) -> tuple:
    """The converged counterpart of each row beside it: per controller and metric of Tables
    4-5, the RK4 median, the converged median, their difference and its size against the
    converged value, and the largest per-seed |difference| (from
    :func:`ehss.paper.bench_study.converged_rows`)."""
    header = ["controller", "metric", "RK4 (median)", "converged (median)",
              "RK4 - converged", "relative", "largest per-seed |RK4 - converged|",
              "Radau steps (median)"]
    cells = []
    for name, r in rows.items():
        conv = r.get("converged")
        if not conv:
            continue
        steps = sorted(conv["steps"])
        n = len(conv["seeds"])
        part = "" if conv["finished"] == n else f" ({conv['finished']}/{n} seeds)"
        for k in TABLE4_KEYS + TABLE5_KEYS:
            d, rel = conv["difference"].get(k), conv["relative_difference"].get(k)
            cells.append([name, KEY_LABELS.get(k, k), fmt(r["metrics"].get(k), k),
                          fmt(conv["metrics"].get(k), k) + part, fmt(d, k),
                          "-" if rel is None else f"{rel * 100:+.3g} %",
                          fmt(conv["max_abs_per_seed_difference"].get(k), k),
                          str(steps[len(steps) // 2]) if steps else "-"])
    text = ("The converged rows: " + data["assumptions"]["converged_rows"] + ". The difference "
            "RK4 - converged is the bench's integration error of the plant at dt (its "
            "controller and sensors are discrete either way). The closed loop chatters, so "
            "two integrations of one seed part after a while (as the numerical scatter "
            "section shows for 1e-9 m start perturbations): read the per-seed differences "
            "against that scatter, and the difference of the medians as the row's.")
    failed = {nm: r["converged"]["failures"] for nm, r in rows.items()
              if r.get("converged") and r["converged"]["failures"]}
    if failed:
        text += (" Not every converged run finished: "
                 + "; ".join(f"{nm} seeds {', '.join(str(sd) for sd, _m in f)}"
                             for nm, f in failed.items())
                 + " (results.json: converged.failures). Their step collapsed where the "
                 "spool sat on its hard stop: a saturated command drives it there, and the "
                 "outward rate the stop zeroes makes the vector field jump across the state "
                 "it slides on, where the implicit stage equations have no solution (RK4 steps "
                 "over it explicitly; with the stop out of reach the runs finish). Their "
                 "converged medians are over the seeds that finished and no difference of the "
                 "medians is given; the per-seed differences pair the seeds that ran through.")
    return ("Converged rows: the plant by Radau between the samples", text, (header, cells))


def _uncertainty_lines() -> list[str]:
    return [f"{k}: {json.dumps(v)}" for k, v in BENCH_UNCERTAINTIES.items()]


DISCLAIMER = ("This is a SIMULATED bench, not the paper's experimental rig: a two-chamber "
              "plant model with the uncertainties listed below, compared with the published "
              "experimental Tables 4 and 5.")


def write_bench_outputs(out: Path, data: dict, rows: dict, sens: dict | None, first: dict, *,
                        figures: bool, duration: float, window, seed: int,
                        seeds: list[int]) -> None:
    """Write the study's ``results.json`` (``data``), ``table4.csv``, ``table5.csv``, the
    figures of the first seed's runs ``first`` (when ``figures``), ``report.md`` and
    ``report.html`` into ``out``."""
    seed_list = seeds
    write_json(out / "results.json", data)
    _write_table(out / "table4.csv", rows, TABLE4_KEYS)
    _write_table(out / "table5.csv", rows, TABLE5_KEYS)

    figs = []
    if figures:
        from ehss.reports.plots import plot_estimates, plot_tracking_and_error, save_figure

        fig_no = {"BC": 9, "OCNCS": 10, "ESMO-RABC": 11, "ESMO-OCNCS": 12}
        for name, res in first.items():
            if len(res) < 2:
                continue
            stem = f"fig{fig_no.get(name, 0)}_{name.lower()}"
            fig = plot_tracking_and_error(res, kb=KB,
                                          title=f"{name} on the simulated bench, seed {seed} "
                                                f"(cf. Fig. {fig_no.get(name)})")
            save_figure(fig, out / stem)
            figs.append(stem)
        est = first.get("ESMO-OCNCS") or first.get("ESMO-RABC")
        if est is not None and len(est) >= 2:
            fig = plot_estimates(est, title="ESMO estimates on the simulated bench (cf. Fig. 13)")
            save_figure(fig, out / "fig13_esmo")
            figs.append("fig13_esmo")

    sections = report_sections(rows, data, sens, duration, window, seed_list)
    unc = "\n".join(f"- {s}" for s in _uncertainty_lines())
    md = (f"# Experimental study (Tables 4-5 analogue) on a SIMULATED bench\n\n{DISCLAIMER}\n\n"
          f"Two-chamber plant through the valve, T_s = {TS} s, dt = {DT} s, feed = measured, "
          f"duration {duration} s, window {window}, {len(seed_list)} noise seeds "
          f"({seed_list[0]}..{seed_list[-1]}), ehss {__version__}.\n\n"
          f"## Uncertainties included\n\n{unc}\n\n")
    for title, text, table in sections:
        md += f"## {title}\n\n"
        if text:
            md += f"{text}\n\n"
        if table is not None:
            md += f"{markdown_table(*table)}\n\n"
    md += "## Figures\n\n" + "\n".join(f"![{s}]({s}.png)" for s in figs) + "\n"
    write_text_atomic(out / "report.md", md)

    imgs = ""
    for s in figs:
        svg = (out / f"{s}.svg").read_text()
        svg = svg[svg.find("<svg"):]
        imgs += f"<figure>{svg}<figcaption>{html.escape(s)}</figcaption></figure>\n"
    lis = "".join(f"<li>{html.escape(s)}</li>" for s in _uncertainty_lines())
    body = ""
    for title, text, table in sections:
        body += f"<h2>{html.escape(title)}</h2>"
        if text:
            body += f"<p>{html.escape(text)}</p>"
        if table is not None:
            body += html_table(*table)
    doc = (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>ehss simulated bench"
           "</title><style>table{border-collapse:collapse}td,th{border:1px solid #999;"
           "padding:3px 6px;font-size:13px}figure svg{max-width:100%;height:auto}</style>"
           f"</head><body><h1>Experimental study on a SIMULATED bench</h1>"
           f"<p><strong>{html.escape(DISCLAIMER)}</strong></p><h2>Uncertainties included</h2>"
           f"<ul>{lis}</ul>{body}"
           f"<h2>Figures</h2>{imgs}</body></html>")
    write_text_atomic(out / "report.html", doc)
    return data


def _observer_error_section(oe: dict) -> tuple:
    """The section stating the ESMO's discretisation error at T_s beside Tables 4-5 (from
    :func:`ehss.paper.bench_study.observer_error`)."""
    n = next(iter(oe.values()))["substeps"]
    header = ["controller", "seed", "PE at T_s", f"PE at T_s/{n}", "PE change",
              "Delta_hat_1 RMS diff (relative)", "Delta_hat_2 RMS diff (relative)"]
    cells = []
    for name, r in oe.items():
        for q, sd in enumerate(r["seeds"]):
            p1, pn = r["pe"][q]
            rel = r["pe_rel"][q]
            cells.append([name, str(sd), fmt(p1, "pe"), fmt(pn, "pe"),
                          "-" if rel is None else f"{rel * 100:+.2f} %"]
                         + [f"{r[f'delta_hat{j}_diff_rms'][q]:.3g} "
                            f"({r[f'delta_hat{j}_diff_rel'][q] * 100:.2f} %)"
                            if r[f"delta_hat{j}_diff_rel"][q] is not None else "-"
                            for j in (1, 2)])
    text = (f"The observer of the ESMO rows steps once per T_s = {TS:g} s (the semi-implicit "
            "step of (29)); rerun with it sub-stepped {n} times per period "
            "(SimSettings.observer_substeps, the continuous-time observer fed the same held "
            "samples), same seed, same sampled controller, closed loop. PE on the displacement "
            "sensor over the window; Delta_hat differences as RMS over the window, relative to "
            "the sub-stepped run's RMS.").replace("{n}", str(n))
    return ("Observer discretisation error at T_s", text, (header, cells))


def report_sections(rows, data, sens, duration, window, seeds) -> list:
    """(title, text, table or None) of the report, Markdown and HTML alike."""
    n = len(seeds)
    sec = []
    for title, keys in (("Table 4: performance indicators", TABLE4_KEYS),
                        ("Table 5: statistics of the tracking error z1 = y - y_d", TABLE5_KEYS)):
        sec.append((title, f"Each cell: ours / paper (ours / paper), ours the median over "
                           f"{n} noise seeds. Window {window}.", _table(rows, keys)))
    if any(r.get("converged") for r in rows.values()):
        sec.append(_converged_section(rows, data))
    oe = data.get("observer_error")
    if oe:
        sec.append(_observer_error_section(oe))
    sec.append(("Spread over the seeds",
                "Per controller and metric: median, quartiles and range over the seeds, a 95 % "
                "distribution-free confidence interval of the median (order statistics), the "
                "paper's value and the share of seeds below it.",
                _summary_table(rows, TABLE4_KEYS + TABLE5_KEYS, KEY_LABELS)))
    sec.append(("Per-seed values",
                "Every run the summaries above are taken over (results.json: per_seed): each "
                "metric of Tables 4-5, the saturation share of u and its sign reversals per "
                "second, per controller and noise seed.", _per_seed_table(rows)))
    sec.append(("Command saturation and chatter",
                "Over the window: the share of control samples with |u| >= 0.999 u_max, and "
                "the sign reversals of u per second (median and range over the seeds).",
                (["controller", "saturation share median", "range", "reversals/s median",
                  "range", "k_b violations median"],
                 [[nm, fmt(r["summary"]["saturation_share"].get("median")),
                   f"{fmt(r['summary']['saturation_share'].get('min'))} .. "
                   f"{fmt(r['summary']['saturation_share'].get('max'))}",
                   fmt(r["summary"]["reversals_per_s"].get("median")),
                   f"{fmt(r['summary']['reversals_per_s'].get('min'))} .. "
                   f"{fmt(r['summary']['reversals_per_s'].get('max'))}",
                   fmt(r["summary"]["kb_violations"].get("median"))]
                  for nm, r in rows.items()])))
    srows = []
    for nm, r in rows.items():
        for k, v in r["numerical_scatter"]["metrics"].items():
            if not v["negligible"]:
                srows.append([nm, KEY_LABELS[k], fmt(v["values"][0], k),
                              " / ".join(fmt(x, k) for x in v["values"][1:]),
                              f"{v['relative_spread'] * 100:.3g} %"])
    sec.append(("Numerical scatter under 1e-9 m start perturbations",
                f"The first seed rerun with x1(0) moved by {', '.join(map(str, PERTURBATIONS))} m;"
                f" rows whose relative spread is at least {SCATTER_NEGLIGIBLE:g} (the others "
                "are negligible). " + ("" if srows else "None: every metric is negligible."),
                (["controller", "metric", "unperturbed", "perturbed", "relative spread"], srows)
                if srows else None))
    sec.append(("Findings", _findings(rows, data), None))
    if sens is not None:
        names = list(rows)
        header = ["variant", "what"] + [f"{nm} PE median" for nm in names] + [
            "paper ranking on medians", "share of seeds with it", "paper's pairs held"]
        trows = []
        for v, row in sens["variants"].items():
            pairs = row.get("paper_pairs_on_medians", {})
            trows.append([v, row["what"]] + [fmt(row["controllers"][nm]["pe_median"])
                                             for nm in names]
                         + [fmt(row["ranking_holds_on_medians"]),
                            fmt(row["ranking_share_of_seeds"]),
                            f"{sum(bool(h) for h in pairs.values())}/{len(pairs)}"])
        sec.append(("Sensitivity to the unstated choices",
                    f"Each row changes one choice against the default; {len(sens['seeds'])} "
                    f"seeds each, {sens['duration_s']:g} s runs, {sens['wall_s']:.1f} s in all. "
                    "The paper's ranking is ESMO-OCNCS < ESMO-RABC < OCNCS < BC in PE. "
                    + _sensitivity_text(sens), (header, trows)))
    sec.append(("Status", "; ".join(
        f"{nm}: {r['metrics']['status']} (k_b violations, median over seeds: "
        f"{fmt(r['metrics'].get('kb_violations'))})" for nm, r in rows.items()), None))
    return sec


def _sensitivity_text(sens: dict) -> str:
    held = [v for v, r in sens["variants"].items() if r["ranking_holds_on_medians"]]
    not_held = [v for v, r in sens["variants"].items() if r["ranking_holds_on_medians"] is False]
    txt = (f"It holds on the medians for: {', '.join(held) or 'none'}; "
           f"not for: {', '.join(not_held) or 'none'}. ")
    rows = list(sens["variants"].values())
    pairs = list(rows[0].get("paper_pairs_on_medians", {})) if rows else []
    never = [q for q in pairs if not any(r["paper_pairs_on_medians"].get(q) for r in rows)]
    always = [q for q in pairs if all(r["paper_pairs_on_medians"].get(q) for r in rows)]
    if pairs:
        txt += (f"Of the ranking's pairs (on the medians), these hold in every variant: "
                f"{', '.join(always) or 'none'}; these in none: {', '.join(never) or 'none'}. ")
    if not held:
        txt += ("No variant restores the paper's ranking, so the default cannot be chosen by "
                "agreement with the paper; it keeps the choices closest to the paper's text: "
                "Remark 6 says the bench differentiated x1 for x2, so every law is fed the "
                "measurements; no velocity filter is mentioned; the noise of a 16-bit chain "
                "with a 5 um sensor; a computation delay inside T_s; and the entrained-air oil, "
                "the physically expected fluid near vacuum.")
    else:
        txt += ("The default is not changed to match the paper: a choice made because it "
                "reproduces a ranking is a fit, not a finding; see the rows above.")
    return txt


def _findings(rows: dict, data: dict) -> str:
    """What the numbers say, generated from them: the PE ranking ours against the paper's,
    the paper's values against the spread, the saturation."""
    ours = {n: r["metrics"].get("pe") for n, r in rows.items()}
    paper = {n: r["paper"].get("pe") for n, r in rows.items()}
    if any(v is None for v in ours.values()):
        return "Some runs did not finish; see the status list."
    rank_o = sorted(ours, key=ours.get)
    rank_p = sorted((n for n in paper if paper[n] is not None), key=paper.get)
    text = (f"Peak error ranking (medians over the seeds), best first: ours "
            f"{', '.join(rank_o)}; the paper's {', '.join(rank_p)}. ")
    if rank_o == rank_p:
        text += "The simulated bench reproduces the paper's ordering. "
    else:
        text += ("The simulated bench does not reproduce the paper's ordering: on this model the "
                 "best controller is " + rank_o[0] + ", the paper's is " + rank_p[0] + ". ")
    ratios = ", ".join(f"{n} {ours[n] / paper[n]:.3g}" for n in rows if paper.get(n))
    text += f"PE median ours/paper: {ratios}. "
    inside = [n for n in rows if rows[n]["summary"]["pe"].get("paper_in_range")]
    text += (f"The paper's PE lies inside our seed range for: {', '.join(inside) or 'none'}. ")
    sat = ", ".join(f"{n} {rows[n]['saturation_share']['median'] * 100:.0f} %" for n in rows
                    if rows[n]["saturation_share"]["median"] is not None)
    text += (f"Saturated command (median share): {sat}. Every number here depends on the "
             "bench model's assumptions listed above (the paper does not give its rig's "
             "friction, load, noise, valve bandwidth or parameter errors), so these rows are an "
             "analogue of Tables 4-5, not a reproduction of them.")
    return text


def _in_order(data: dict) -> list:
    """The controllers of ``data`` in the order of :data:`CONTROLLERS`."""
    return [n for n in CONTROLLERS if n in data]


def table_text(data: dict) -> str:
    """Tables 4 and 5 as text: each cell 'ours / paper (ratio)', plus whether |z1| < k_b held
    (on the sensor reading) over the window."""
    lines = []
    n = len(data.get("assumptions", {}).get("seeds", [])) or 1
    for title, keys in (("Table 4 (simulated bench)", TABLE4_KEYS),
                        ("Table 5 (simulated bench)", TABLE5_KEYS)):
        lines.append(f"{title}, median over {n} noise seeds: ours / paper (ours/paper)")
        for name in CONTROLLERS:
            if name not in data:
                continue
            m, p = data[name]["metrics"], data[name]["paper"]
            cells = []
            for k in keys:
                r = ratio(m.get(k), p.get(k))
                rtxt = "-" if r is None else f"{r:.3g}"
                cells.append(f"{k}={fmt(m.get(k))} / {fmt(p.get(k))} ({rtxt})")
            held = m.get("kb_violations") == 0
            lines.append(f"  {name:11s} " + "  ".join(cells) + f"  |z1|<kb held: {held}")
        lines.append("")
    conv = {n: data[n]["converged"] for n in _in_order(data) if data[n].get("converged")}
    if conv:
        lines.append("Converged rows (the plant by Radau between the samples, the same sampled "
                     "controller and noise): converged median (RK4 - converged)")
        for name, c in conv.items():
            cells = [f"{k}={fmt(c['metrics'].get(k))} ({fmt(c['difference'].get(k))})"
                     for k in TABLE4_KEYS + TABLE5_KEYS]
            n = len(c["seeds"])
            tail = "" if c["finished"] == n else (f"  [{c['finished']}/{n} seeds finished: the "
                                                  "spool's stop, see the report]")
            lines.append(f"  {name:11s} " + "  ".join(cells) + tail)
        lines.append("")
    oe = data.get("observer_error")
    if oe:
        lines.append("Observer discretisation error (T_s against T_s/N sub-steps, seed, closed "
                     "loop): PE change, Delta_hat RMS differences relative")
        for name, r in oe.items():
            for q, sd in enumerate(r["seeds"]):
                rel = r["pe_rel"][q]
                d1, d2 = r["delta_hat1_diff_rel"][q], r["delta_hat2_diff_rel"][q]
                lines.append(f"  {name:11s} seed {sd} N={r['substeps']}: PE "
                             + ("-" if rel is None else f"{rel * 100:+.2f} %")
                             + "  Delta_hat_1 " + ("-" if d1 is None else f"{d1 * 100:.2f} %")
                             + "  Delta_hat_2 " + ("-" if d2 is None else f"{d2 * 100:.2f} %"))
        lines.append("")
    lines.append("Saturation share of u (|u| >= 0.999 u_max) and sign reversals of u per second, "
                 "medians over the seeds:")
    for name in CONTROLLERS:
        if name in data:
            m = data[name]["metrics"]
            lines.append(f"  {name:11s} saturation {fmt(m.get('saturation_share'))}  "
                         f"reversals/s {fmt(m.get('reversals_per_s'))}")
    lines.append("")
    return "\n".join(lines) + "\n"
