"""The experimental study (Sect. 4.2, Tables 4-5, Figs 9-13) on the simulated bench of
:mod:`ehss.paper.bench_setup`: every controller over many noise seeds, the metrics of each run
and their distribution, and the bench's own unstated choices changed one at a time.

Metrics are computed, as (59) defines them, on the displacement sensor's reading against y_d
over the window t >= 0.5 s; the peak and RMS error of the true x_1 are reported beside them.

One noise seed is not an answer (the PE of a bang-bang law moves by a factor of several between
seeds), so :func:`run_experiment_study` runs every controller over
:data:`~ehss.paper.bench_setup.SEEDS` seeds and reports, per metric, the median, quartiles, range
and a distribution-free 95 % confidence interval of the median, and where the paper's value falls in
that distribution; with the share of saturated command samples and the sign reversals of u per
second (chatter), and the numerical scatter of the first seed under 1e-9 m start perturbations.
:func:`sensitivity_study` changes the unstated choices one at a time (:data:`SENSITIVITY_VARIANTS`)
and says which keep the paper's PE ranking.
"""

from __future__ import annotations

import math
from pathlib import Path

from ehss._version import __version__
from ehss.paper.bench_report import write_bench_outputs
from ehss.paper.bench_setup import (
    BENCH_UNCERTAINTIES,
    DT,
    EXTRA_KEYS,
    KB,
    P_NOISE,
    PERTURBATIONS,
    SATURATION_LEVEL,
    SCATTER_NEGLIGIBLE,
    SEEDS,
    TRANSITION_PRESSURE,
    TS,
    X_NOISE,
    bench_plant,
    bench_signal_chain,
    experiment_setup,
)
from ehss.paper.published import (
    CONTROLLERS,
    PAPER_RANKING,
    PAPER_TABLES_EXPERIMENT,
    TABLE4_KEYS,
    TABLE5_KEYS,
)
from ehss.plant import Fluid, TwoChamberParameters

__all__ = [
    "CONVERGED_TEXT", "OBSERVER_REFERENCE_SUBSTEPS", "SENSITIVITY_VARIANTS", "converged_rows",
    "median_ci", "observer_error",
    "run_experiment_study", "run_metrics", "sensitivity_study", "summarise",
]


def run_metrics(res, window, u_max: float = 10.0) -> dict:
    """The metrics of one bench run: Tables 4-5 on the displacement sensor's reading (59),
    the same PE/RMSE of the true x1, the command's saturation share and its chatter (sign
    reversals of u per second, counted between consecutive logged samples; the study logs at
    the control rate) over the window."""
    import numpy as np

    from ehss.metrics import compute_metrics

    if len(res) < 3 or res.status == "diverged":
        m = {k: None for k in TABLE4_KEYS + TABLE5_KEYS + EXTRA_KEYS}
        m["status"] = res.status
        m["max_abs_u"] = None
        return m
    m = compute_metrics(res["t"], res["y_measured"], res["y_d"], kb=KB, window=window)
    m_true = res.metrics(window=window, kb=KB)
    m["pe_true_x1"] = m_true["pe"]
    m["rmse_true_x1"] = m_true["rmse"]
    m["kb_violations_true_x1"] = m_true["kb_violations"]
    t, u = np.asarray(res["t"]), np.asarray(res["u"])
    w0, w1 = window if window is not None else (None, None)
    sel = np.ones(len(t), bool)
    if w0 is not None:
        sel &= t >= w0
    if w1 is not None:
        sel &= t <= w1
    uw, tw = u[sel], t[sel]
    m["saturation_share"] = float(np.mean(np.abs(uw) >= SATURATION_LEVEL * u_max))
    sg = np.sign(uw)
    sg = sg[sg != 0]
    span = float(tw[-1] - tw[0]) if len(tw) > 1 else 0.0
    m["reversals_per_s"] = float(np.count_nonzero(np.diff(sg)) / span) if span > 0 else None
    m["status"] = res.status
    m["max_abs_u"] = float(np.abs(u).max())
    return m


def median_ci(values, level: float = 0.95) -> tuple[float | None, float | None, float]:
    """Distribution-free confidence interval of the median: the order statistics
    (x_(j), x_(n+1-j)) with the largest j whose binomial coverage
    1 - 2 P(Bin(n, 1/2) < j) is at least ``level``; returns (low, high, coverage). For n = 16:
    x_(4), x_(13), coverage 0.979 (x_(5), x_(12) would cover only 0.923)."""
    import numpy as np
    from scipy.stats import binom

    x = np.sort(np.asarray(values, dtype=float))
    n = len(x)
    best = None
    for j in range(1, n // 2 + 1):
        cov = 1.0 - 2.0 * binom.cdf(j - 1, n, 0.5)
        if cov >= level:
            best = (j, cov)
    if best is None:
        return None, None, 0.0
    j, cov = best
    return float(x[j - 1]), float(x[n - j]), float(cov)


def summarise(values, paper=None) -> dict:
    """Median, quartiles, range, a 95 % distribution-free CI of the median over the seeds, and
    where the paper's value falls: the share of seeds below it and whether the range holds it."""
    import numpy as np

    v = [float(x) for x in values if x is not None]
    out = {"n": len(v)}
    if not v:
        return out
    a = np.asarray(v)
    lo, hi, cov = median_ci(a)
    out.update(median=float(np.median(a)), q25=float(np.quantile(a, 0.25)),
               q75=float(np.quantile(a, 0.75)), min=float(a.min()), max=float(a.max()),
               mean=float(a.mean()), std=float(a.std(ddof=1)) if len(a) > 1 else 0.0,
               ci_median_low=lo, ci_median_high=hi, ci_median_coverage=cov)
    if paper is not None:
        p = float(paper)
        out["paper"] = p
        out["paper_share_below"] = float(np.mean(a < p))
        out["paper_in_range"] = bool(a.min() <= p <= a.max())
        out["paper_in_ci"] = bool(lo is not None and lo <= p <= hi)
    return out


#: Observer sub-steps per control period of the reference the bench's T_s = 1 ms observer is
#: held against (:func:`observer_error`): T_s/1000 = 1 us, the simulation study's step.
OBSERVER_REFERENCE_SUBSTEPS = 1000


def _rms(x) -> float:
    import numpy as np

    return float(np.sqrt(np.mean(np.square(x)))) if len(x) else math.nan


def observer_error(names=("ESMO-OCNCS", "ESMO-RABC"), *, seeds=(0,), duration: float = 5.0,
                   window=(0.5, None), substeps: int = OBSERVER_REFERENCE_SUBSTEPS,
                   threads: int | None = None) -> dict:
    """The discretisation error of the bench's observer: each ESMO-based row of
    ``names`` on each seed of ``seeds``, with the observer stepping once per T_s (the study's
    runs) against ``substeps`` sub-steps of T_s/``substeps`` per period
    (``SimSettings(observer_substeps=...)``: in the limit the continuous-time observer (29)
    fed the same held samples and Q_L), the same noise seed, the same sampled controller.

    Closed loop: the two runs' samples part as their commands differ, so the differences
    include the loop's response to the observer's error (what Tables 4-5 would move by).
    Returns ``{name: {"seeds", "substeps", "pe": [N = 1, N = substeps] per seed,
    "pe_rel": (PE_1 - PE_N)/PE_N per seed, "delta_hat{j}_rms": [RMS of Delta_hat_j at N = 1,
    at N = substeps] per seed, "delta_hat{j}_diff_rms": RMS of their difference per seed,
    "delta_hat{j}_diff_rel": that over the RMS at N = substeps}}``, RMS and PE over
    ``window`` (PE on the displacement sensor, as Tables 4-5)."""
    import dataclasses

    import numpy as np

    names = [n for n in names if n.startswith("ESMO-")]
    setups = []
    for n in names:
        for sd in seeds:
            sc = experiment_setup(n, duration=duration, seed=sd)
            for N in (1, substeps):
                setups.append((n, (sd, N), sc.replace(
                    sim=dataclasses.replace(sc.sim, observer_substeps=N))))
    results = _batch(setups, threads) if setups else []
    w0, w1 = window if window is not None else (None, None)
    out = {}
    for i, n in enumerate(names):
        row = {"seeds": list(seeds), "substeps": substeps, "pe": [], "pe_rel": []}
        for j in (1, 2):
            for k in ("rms", "diff_rms", "diff_rel"):
                row[f"delta_hat{j}_{k}"] = []
        for q, _sd in enumerate(seeds):
            r1, rn = results[2 * (i * len(seeds) + q)], results[2 * (i * len(seeds) + q) + 1]
            p1, pn = run_metrics(r1, window)["pe"], run_metrics(rn, window)["pe"]
            row["pe"].append([p1, pn])
            row["pe_rel"].append((p1 - pn) / pn if p1 is not None and pn else None)
            t = np.asarray(r1["t"])
            sel = np.ones(len(t), bool)
            if w0 is not None:
                sel &= t >= w0
            if w1 is not None:
                sel &= t <= w1
            for j in (1, 2):
                a = np.asarray(r1[f"Delta_hat{j}"])[sel]
                b = np.asarray(rn[f"Delta_hat{j}"])[sel]
                ref = _rms(b)
                row[f"delta_hat{j}_rms"].append([_rms(a), ref])
                row[f"delta_hat{j}_diff_rms"].append(_rms(a - b))
                row[f"delta_hat{j}_diff_rel"].append(_rms(a - b) / ref if ref else None)
        out[n] = row
    return out


def _setups(controllers, seeds, duration, **kw):
    return [(name, sd, experiment_setup(name, duration=duration, seed=sd, **kw))
            for name in controllers for sd in seeds]


def _batch(setups, threads):
    from ehss.simulation import simulate_batch

    return simulate_batch([sc for _n, _s, sc in setups], threads=threads)


def _ranking_holds(pe: dict) -> bool | None:
    if any(pe.get(n) is None for n in PAPER_RANKING):
        return None
    return all(pe[a] < pe[b] for a, b in zip(PAPER_RANKING, PAPER_RANKING[1:], strict=False))


def _pairs_holding(pe: dict) -> dict:
    """Each pair 'A < B' of the paper's PE ranking (A ranked better) -> whether ``pe`` has it
    (None where a PE is missing); pairs of controllers not in ``pe`` are left out."""
    out = {}
    for i, a in enumerate(PAPER_RANKING):
        for b in PAPER_RANKING[i + 1:]:
            if a in pe and b in pe:
                out[f"{a} < {b}"] = (None if pe[a] is None or pe[b] is None
                                     else bool(pe[a] < pe[b]))
    return out


#: The unstated choices the sensitivity section varies, one at a time against the default:
#: name -> (what it is, experiment_setup keywords).
SENSITIVITY_VARIANTS = {
    "default": ("the study's default (ESMO-based laws fed measured + differentiated x2, no "
                "velocity filter, noise 5 um / 20 kPa, delay 0.2 ms, 0.5 % entrained air)", {}),
    "esmo_feed=observer": ("Remark 6: the ESMO-based laws fed the ESMO's estimates",
                           {"esmo_feed": "observer"}),
    "velocity_tau=1ms": ("x2 by differentiation through a 1 ms first-order filter",
                         {"velocity_tau": 1e-3}),
    "velocity_tau=5ms": ("x2 through a 5 ms filter", {"velocity_tau": 5e-3}),
    "noise x0.5": ("sensor noise halved (2.5 um, 10 kPa)",
                   {"bench": ("noise", 0.5)}),
    "noise x2": ("sensor noise doubled (10 um, 40 kPa)", {"bench": ("noise", 2.0)}),
    "delay=0": ("no computation delay", {"bench": ("delay", 0.0)}),
    "delay=0.5ms": ("half a sample of delay (0.5 ms)", {"bench": ("delay", 5e-4)}),
    "fluid=constant": ("constant bulk modulus (no entrained air; cavitation floor kept)",
                       {"plant": "constant"}),
}


def _variant_kw(spec: dict) -> dict:
    kw = {}
    for k, v in spec.items():
        if k == "bench":
            what, f = v
            if what == "noise":
                kw["bench"] = bench_signal_chain(x_noise=X_NOISE * f, p_noise=P_NOISE * f)
            else:
                kw["bench"] = bench_signal_chain(delay=f)
        elif k == "plant":
            kw["plant"] = bench_plant(chambers=TwoChamberParameters(
                fluid=Fluid(), transition_pressure=TRANSITION_PRESSURE))
        else:
            kw[k] = v
    return kw


def sensitivity_study(*, controllers=CONTROLLERS, seeds=range(8), duration: float = 5.0,
                      window=(0.5, None), threads=None, variants=None) -> dict:
    """Each unstated choice of :data:`SENSITIVITY_VARIANTS` changed alone: per variant and
    controller the PE's median over ``seeds`` (and its quartiles), the saturation share, and
    whether the paper's PE ranking ESMO-OCNCS < ESMO-RABC < OCNCS < BC holds on the medians
    and in what share of the seeds."""
    import time

    seeds = list(seeds)
    names = list(variants or SENSITIVITY_VARIANTS)
    t0 = time.perf_counter()
    out = {"seeds": seeds, "duration_s": duration, "window_s": list(window), "variants": {}}
    for v in names:
        desc, spec = SENSITIVITY_VARIANTS[v]
        setups = _setups(controllers, seeds, duration, **_variant_kw(spec))
        res = _batch(setups, threads)
        per = {n: {} for n in controllers}
        for (name, sd, _sc), r in zip(setups, res, strict=True):
            per[name][sd] = run_metrics(r, window)
        row = {"what": desc, "controllers": {}}
        for name in controllers:
            pes = [per[name][sd]["pe"] for sd in seeds]
            sat = [per[name][sd]["saturation_share"] for sd in seeds]
            sm = summarise(pes, PAPER_TABLES_EXPERIMENT.get(name, {}).get("pe"))
            row["controllers"][name] = {
                "pe_median": sm.get("median"), "pe_q25": sm.get("q25"), "pe_q75": sm.get("q75"),
                "saturation_share_median": summarise(sat).get("median"),
                "status": sorted({per[name][sd]["status"] for sd in seeds}),
            }
        med = {n: row["controllers"][n]["pe_median"] for n in controllers}
        row["ranking_holds_on_medians"] = _ranking_holds(med)
        holds = [_ranking_holds({n: per[n][sd]["pe"] for n in controllers}) for sd in seeds]
        row["ranking_share_of_seeds"] = (float(sum(bool(h) for h in holds) / len(holds))
                                         if all(h is not None for h in holds) else None)
        row["ranking"] = (sorted(controllers, key=lambda n: med[n])
                          if all(med[n] is not None for n in controllers) else None)
        row["paper_pairs_on_medians"] = _pairs_holding(med)
        out["variants"][v] = row
    out["wall_s"] = time.perf_counter() - t0
    return out


#: What the converged rows of the bench study are (the assumptions record and the report).
CONVERGED_TEXT = ("each row again with the plant integrated between the samples by the stiff "
                  "integrator (Radau IIA(5), SimSettings(method='radau'), rtol {rtol:g}, atol "
                  "per state: rtol x its unit's typical magnitude) instead of RK4 at dt = "
                  "{dt:g} s; the same sampled controller and observer (one "
                  "kernel.control_sample per T_s), the same seeded sensor noise (sample n of "
                  "each seed's streams), A/D, D/A, delay and held command; the same seeds")


def converged_rows(controllers, seeds, duration: float, window, rk4: dict, *,
                   rtol: float | None = None, threads: int | None = None) -> dict:
    """The converged counterpart of each bench-study row: every (controller, seed) run of the
    study again with its plant integrated by Radau IIA between the samples
    (``SimSettings(method='radau')`` in mode 'sampled',
    :func:`ehss.simulation.radau.radau_sampled_run`) at ``rtol`` (default
    :data:`~ehss.paper.settings.CONVERGED_RTOL`), everything sampled unchanged; ``rk4`` the
    study's rows (their ``metrics``: medians over the seeds).

    The sensor chain (noise, 4-20 mA, A/D), the D/A and the delay act at the sample
    instants, which the integrator hits exactly, and between two samples the plant (two
    chambers, entrained-air oil with its cavitation floor, friction, end stops, the spool)
    is an ODE under the held command; its switches are steps of the right-hand side that the
    error control steps through by rejections (they are not located as events). One of them
    it cannot always step through: the spool's hard stop
    (:func:`ehss.plant.realistic.spool_second_order_deriv` zeroes the outward rate of u_eff
    at +-u_max). A saturated command (the OCNCS laws: about 96 % of the samples at +-10 V)
    drives the spool onto its stop, where it then slides on the discontinuity of its vector
    field (the position rate jumps from ~1e4 V/s inside to 0 on the stop); the stage
    equations of an implicit step across it have no solution near the iterates, the Newton
    iteration fails at every step size, and the step collapses (status 'diverged', "step
    size fell below its floor"). RK4 steps over it explicitly. Measured (5 s, rtol 1e-9):
    the OCNCS, seed 0, stops at t = 2.648 s with u_eff = -10 V on the stop (so do 12 of its 16
    seeds, 8 of the ESMO-OCNCS's, none of the BC's or the ESMO-RABC's); with the spool's stop
    moved out of reach (u_max = 11 V, beyond the D/A's 10 V) the failing OCNCS seed 0 runs
    past that time (to 3 s) and OCNCS seed 2 and ESMO-OCNCS seed 0 run through. Such a run is
    kept as it stopped and counted: its metrics are None, the converged median is over the
    seeds that finished (``finished``), and the difference of the medians is given only where
    every seed finished (per-seed differences are paired and always given where both ran).

    Returns ``{name: {"method", "rtol", "seeds", "status" per seed, "finished" (seeds that
    ran through), "failures" ([seed, message] of the others), "per_seed": {metric: [per
    seed]}, "metrics": medians over the finished seeds, "difference": RK4 median - converged
    median (None unless every seed finished), "relative_difference": that over |converged
    median|, "per_seed_difference": RK4 - converged per seed, "max_abs_per_seed_difference",
    "steps" (accepted Radau steps) and "rhs_evaluations" per seed}}``."""
    import dataclasses

    from ehss.paper.settings import CONVERGED_RTOL

    rtol = CONVERGED_RTOL if rtol is None else rtol
    seeds = list(seeds)
    setups = [(n, sd, sc.replace(sim=dataclasses.replace(sc.sim, method="radau", rtol=rtol)))
              for n, sd, sc in _setups(controllers, seeds, duration)]
    results = _batch(setups, threads)
    keys = TABLE4_KEYS + TABLE5_KEYS + EXTRA_KEYS
    out = {}
    for i, name in enumerate(controllers):
        res = results[i * len(seeds):(i + 1) * len(seeds)]
        per = [run_metrics(r, window) for r in res]
        ps = {k: [m.get(k) for m in per] for k in keys}
        med = {k: summarise(ps[k]).get("median") for k in keys}
        ours = rk4[name]["metrics"]
        finished = sum(m["status"] == "ok" for m in per)
        diff, rel, dseed = {}, {}, {}
        for k in TABLE4_KEYS + TABLE5_KEYS:
            a, b = ours.get(k), med.get(k)
            diff[k] = None if a is None or b is None or finished < len(per) else a - b
            rel[k] = (None if diff[k] is None or not b else diff[k] / abs(b))
            ra = rk4[name]["per_seed"][k]
            dseed[k] = [None if x is None or y is None else x - y
                        for x, y in zip(ra, ps[k], strict=True)]
        out[name] = {
            "method": "radau", "rtol": rtol, "seeds": seeds,
            "status": [m["status"] for m in per], "finished": finished,
            "failures": [[sd, r.message] for sd, r in zip(seeds, res, strict=True)
                         if r.status != "ok"],
            "per_seed": ps, "metrics": med,
            "difference": diff, "relative_difference": rel, "per_seed_difference": dseed,
            "steps": [int(r.stats.get("accepted_steps", 0)) for r in res],
            "rhs_evaluations": [int(r.stats.get("rhs_evaluations", 0)) for r in res],
        }
        out[name]["max_abs_per_seed_difference"] = {
            k: (max(abs(x) for x in v if x is not None) if any(x is not None for x in v)
                else None) for k, v in dseed.items()}
    return out


def run_experiment_study(out_dir, *, controllers=CONTROLLERS, duration: float = 5.0,
                         window=(0.5, None), seed: int = 0, seeds: int = SEEDS,
                         figures: bool = True, sensitivity: bool = False,
                         sensitivity_seeds: int = 8, threads: int | None = None,
                         observer_check: bool = True, converged: bool = True) -> dict:
    """Simulate the four controllers on the simulated bench over ``seeds`` noise seeds
    (``seed .. seed + seeds - 1``) and write ``results.json``, ``table4.csv``, ``table5.csv``,
    ``fig9..fig12_<name>.png/.svg`` (tracking and error with +-k_b, first seed),
    ``fig13_esmo.png/.svg`` (ESMO estimates of the ESMO-OCNCS), ``report.md`` and a
    self-contained ``report.html`` into ``out_dir``. Returns the results dict.

    Per controller the results carry ``per_seed`` (every metric of Tables 4-5, the saturation
    share, the sign reversals of u per second, ...), ``summary`` (median, quartiles, range, a
    95 % distribution-free CI of the median, the paper's value and the share of seeds below
    it), ``metrics`` (the medians; the status is the worst over the seeds),
    ``saturation_share`` and ``numerical_scatter`` (the metrics of the first seed under the
    x1 start perturbations :data:`~ehss.paper.bench_setup.PERTURBATIONS`). ``sensitivity=True`` adds
    :func:`sensitivity_study` over ``sensitivity_seeds`` seeds. ``observer_check`` (default)
    adds ``observer_error``: the ESMO rows' first seed with the observer at T_s against
    :data:`OBSERVER_REFERENCE_SUBSTEPS` sub-steps per period (:func:`observer_error`), which
    the report states beside the rows. ``converged`` (default) adds ``converged``: every run
    again with its plant integrated by Radau between the samples (:func:`converged_rows`),
    each row's converged counterpart and the difference beside it (``--no-converged`` skips
    them)."""
    import time

    from ehss.simulation.scenario import InitialState

    t_start = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    seed_list = list(range(seed, seed + seeds))
    setups = _setups(controllers, seed_list, duration)
    # the numerical scatter: the first seed, x1(0) moved by a few nanometres
    pert = [(name, d, experiment_setup(name, duration=duration, seed=seed,
                                       initial=InitialState(x1=d)))
            for name in controllers for d in PERTURBATIONS]
    results = _batch(setups + pert, threads)
    t_runs = time.perf_counter() - t_start
    per = {n: {} for n in controllers}
    first = {}
    for (name, sd, _sc), r in zip(setups, results[: len(setups)], strict=True):
        per[name][sd] = run_metrics(r, window)
        if sd == seed:
            first[name] = r
    scat = {n: {} for n in controllers}
    for (name, d, _sc), r in zip(pert, results[len(setups):], strict=True):
        scat[name][d] = run_metrics(r, window)
    derivs = {name: setups[i * len(seed_list)][2].controller.derivative
              for i, name in enumerate(controllers)}

    rows = {}
    n_samples = None
    all_keys = TABLE4_KEYS + TABLE5_KEYS + EXTRA_KEYS
    for name in controllers:
        paper = dict(PAPER_TABLES_EXPERIMENT.get(name, {}))
        ps = {k: [per[name][sd].get(k) for sd in seed_list] for k in all_keys}
        statuses = [per[name][sd]["status"] for sd in seed_list]
        summ = {k: summarise(ps[k], paper.get(k)) for k in all_keys}
        metrics = {k: summ[k].get("median") for k in all_keys}
        metrics["status"] = "ok" if all(s == "ok" for s in statuses) else next(
            s for s in statuses if s != "ok")
        metrics["max_abs_u"] = max((per[name][sd]["max_abs_u"] or 0.0) for sd in seed_list)
        n_samples = per[name][seed_list[0]].get("n", n_samples)
        metrics["n"] = n_samples
        sc_rows = {}
        base = per[name][seed]
        for k in TABLE4_KEYS + TABLE5_KEYS:
            vals = [base.get(k)] + [scat[name][d].get(k) for d in PERTURBATIONS]
            if any(v is None for v in vals):
                continue
            spread = max(vals) - min(vals)
            rel = spread / abs(base[k]) if base[k] else (0.0 if spread == 0 else math.inf)
            sc_rows[k] = {"values": vals, "spread": spread, "relative_spread": rel,
                          "negligible": rel < SCATTER_NEGLIGIBLE}
        rows[name] = {
            "metrics": metrics, "paper": paper, "seeds": seed_list,
            "per_seed": {**ps, "status": statuses}, "summary": summ,
            "saturation_share": {"per_seed": ps["saturation_share"],
                                 "median": summ["saturation_share"].get("median"),
                                 "level": f"|u| >= {SATURATION_LEVEL} u_max"},
            "chatter": {"reversals_per_s_per_seed": ps["reversals_per_s"],
                        "median": summ["reversals_per_s"].get("median")},
            "numerical_scatter": {"perturbations_m": list(PERTURBATIONS), "seed": seed,
                                  "metrics": sc_rows},
        }
    sens = None
    if sensitivity:
        sens = sensitivity_study(controllers=controllers, seeds=range(seed,
                                 seed + sensitivity_seeds), duration=duration, window=window,
                                 threads=threads)
    wall = time.perf_counter() - t_start

    w0, w1 = window if window is not None else (None, None)
    data = dict(rows)
    data["assumptions"] = {
        "study": "simulated bench (Sect. 4.2 analogue), not the paper's rig",
        "integration_step_s": DT, "integrator": "RK4", "Ts_s": TS, "mode": "sampled (ZOH)",
        "derivative": derivs, "feed": "measured",
        "velocity": "backward difference of x1 (no filter)",
        "initial_state": "plant at rest on the reference (x1 = y_d(0)); observer at x_hat1 = x1",
        "window_s": [w0, w1], "samples": n_samples, "valve": True, "plant_model": "two_chamber",
        "duration_s": duration, "seeds": seed_list, "seed": seed, "kb_m": KB,
        "reference": "0.01 sin(2 pi t) m",
        "metrics_on": "the displacement sensor reading vs y_d, as (59) defines R_out; the same "
                      "metrics of the true x1 are under pe_true_x1, rmse_true_x1",
        "summary": "median over the seeds; 95 % CI of the median from order statistics "
                   "(distribution-free); the paper's value placed by the share of seeds "
                   "below it",
        "uncertainties": BENCH_UNCERTAINTIES,
    }
    data["ranking"] = {
        "paper": list(PAPER_RANKING),
        "ours_on_medians": sorted(controllers, key=lambda n: rows[n]["metrics"]["pe"]
                                  if rows[n]["metrics"]["pe"] is not None else math.inf),
        "holds_on_medians": _ranking_holds({n: rows[n]["metrics"]["pe"] for n in controllers}),
    }
    if sens is not None:
        data["sensitivity"] = sens
    if converged:
        from ehss.paper.settings import CONVERGED_RTOL

        t_conv = time.perf_counter()
        conv = converged_rows(controllers, seed_list, duration, window, rows, threads=threads)
        for name in controllers:
            rows[name]["converged"] = conv[name]
        data["assumptions"]["converged_rows"] = CONVERGED_TEXT.format(rtol=CONVERGED_RTOL,
                                                                      dt=DT)
        t_conv = time.perf_counter() - t_conv
    else:
        data["assumptions"]["converged_rows"] = "off (--no-converged)"
        t_conv = None
    if observer_check:
        data["observer_error"] = observer_error(controllers, seeds=(seed,), duration=duration,
                                                window=window, threads=threads)
    data["timing_s"] = {"runs": t_runs, "total_without_figures": wall, "converged": t_conv,
                        "runs_count": len(setups) + len(pert)}
    data["version"] = __version__
    write_bench_outputs(out, data, rows, sens, first, figures=figures, duration=duration,
                        window=window, seed=seed, seeds=seed_list)
    return data
