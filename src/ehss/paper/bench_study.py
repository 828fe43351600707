"""A SIMULATED bench for the paper's experimental study (Sect. 4.2, Tables 4-5, Figs 9-13).

This is not the paper's bench: it is the two-chamber plant driven through its servo valve, read
through the bench signal chain (Sect. 4.2) and controlled at T_s = 1 ms by the four
controllers with their *experimental* gains of Sect. 4 i-iv, each fed only by what the sensors
give (``feed='measured'``: x_1 and p_L from the sensors, x_2 by backward difference of x_1).

Bench uncertainties (defaults of :func:`bench_plant` / :func:`bench_signal_chain`, listed in
:data:`BENCH_UNCERTAINTIES` and written into every report):

* parameter mismatch (Remark 4: B_p, beta_e, C_il are estimates): true/nominal B_p x1.3,
  beta_e x0.85, C_il x2.0 (the controllers and the ESMO keep Table 1);
* friction F_F (Remark 4): Coulomb 150 N, static 250 N, Stribeck velocity 5 mm/s;
* load force F_L of the loading cylinder (Remark 4, "a 2 V control signal"): a constant
  800 N opposing force. The paper gives no force; 800 N is chosen so that the BC's mean error
  comes close to Table 5's -3.1e-4 m (a calibration against one published number, stated as such);
* sensor noise: displacement 5 um std (about 2.6 LSB of the 16-bit A/D over the +-50 mm span),
  chamber pressures 20 kPa std each; 4-20 mA -> 2-10 V -> 16-bit A/D as in Sect. 4.2;
* 12-bit D/A (+-10 V) in front of the valve;
* computation delay 0.2 ms (inside T_s = 1 ms);
* oil: 0.5 % entrained air (pressure-dependent bulk modulus) and a cavitation floor at the
  vapour pressure (:func:`bench_fluid`); cylinder end stops at +-stroke/2 (stroke V0/A_p);
* spool dynamics: second order, 1000 Hz, zeta 0.7. Measured (2 s runs, all other uncertainties
  on): with a 200 Hz or 400 Hz second-order spool (or a 300 Hz first-order one) the OCNCS and
  the ESMO-OCNCS violate k_b (their barrier loop with k_2 = 400 is faster than the spool);
  from 1000 Hz on they stay bounded (the OCNCS holds k_b; the ESMO-OCNCS still exceeds it in
  the start-up transient). 1000 Hz is therefore the slowest tested spool at which all four stay
  stable (no divergence, bounded error). The paper's valve is not named, so this is a modelling
  choice, not a fact;
* the ESMO steps at T_s by the semi-implicit discretisation of
  :func:`ehss.observers.esmo.esmo_discrete_step` (``sim.observer_discretisation``); with
  plain forward Euler the experimental gains (L_5 = 4e9) make it chatter and drift.

Metrics are computed, as (59) defines them, on the displacement sensor's reading against y_d
over the window t >= 0.5 s; the peak and RMS error of the true x_1 are reported beside them.

One noise seed is not an answer (the PE of a bang-bang law moves by a factor of several between
seeds), so :func:`run_experiment_study` runs every controller over :data:`SEEDS` seeds and
reports, per metric, the median, quartiles, range and a distribution-free 95 % confidence
interval of the median, and where the paper's value falls in that distribution; with the share
of saturated command samples and the sign reversals of u per second (chatter), and the
numerical scatter of the first seed under 1e-9 m start perturbations. :func:`sensitivity_study`
changes the unstated choices one at a time (:data:`SENSITIVITY_VARIANTS`) and says which keep
the paper's PE ranking.
"""

from __future__ import annotations

import html
import json
import math
from pathlib import Path

from ehss._version import __version__
from ehss.controllers import BC, OCNCS, RABC
from ehss.errors import ParameterError
from ehss.observers import ESMO
from ehss.outputs import write_text_atomic
from ehss.paper.runs import ratio
from ehss.paper.scenarios import CONTROLLERS, KEY_LABELS, check_fields
from ehss.plant import (
    Bench,
    Fluid,
    Friction,
    Mismatch,
    Plant,
    SpoolDynamics,
    TwoChamberParameters,
    Uncertainty,
)
from ehss.plant.signal_chain import Sensor
from ehss.reports.tables import (
    fmt,
    fmt_ratio,
    html_table,
    markdown_table,
    write_csv,
    write_json,
)
from ehss.signals import Constant, Sine
from ehss.simulation.scenario import Scenario, SimSettings

__all__ = [
    "BENCH_UNCERTAINTIES", "CONTROLLERS", "PAPER_TABLES_EXPERIMENT", "SENSITIVITY_VARIANTS",
    "bench_fluid", "bench_plant", "bench_signal_chain", "experiment_setup", "median_ci",
    "run_experiment_study", "run_metrics", "sensitivity_study", "summarise",
]

#: Tables 4 and 5 as published (experimental study); CI as (low, high).
PAPER_TABLES_EXPERIMENT = {
    "BC": dict(pe=0.0015, rmse=7.0124e-4, r2=0.9925, nse=0.9902, rsr=1.0153,
               mean=-3.1117e-4, median=-3.0722e-4, skewness=-0.1066, kurtosis=1.7345, cv=2.02,
               ci_low=-3.3831e-4, ci_high=-2.8341e-4),
    "OCNCS": dict(pe=4.6075e-4, rmse=2.3704e-4, r2=0.9992, nse=0.9989, rsr=1.0035,
                  mean=-1.3154e-4, median=-1.298e-4, skewness=-0.0173, kurtosis=1.5474,
                  cv=1.4995, ci_low=-1.4062e-4, ci_high=-1.2277e-4),
    "ESMO-RABC": dict(pe=1.1513e-4, rmse=5.323e-5, r2=1.0, nse=0.999, rsr=1.0045,
                      mean=5.7202e-6, median=5.6463e-6, skewness=-0.0209, kurtosis=1.1874,
                      cv=9.2542, ci_low=3.4615e-6, ci_high=7.8823e-6),
    "ESMO-OCNCS": dict(pe=9.6837e-5, rmse=3.7659e-5, r2=1.0, nse=1.0, rsr=1.0033,
                       mean=-2.0344e-5, median=-1.5603e-5, skewness=-0.218, kurtosis=1.9164,
                       cv=-1.5581, ci_low=-2.17e-5, ci_high=-1.9016e-5),
}
for _row in PAPER_TABLES_EXPERIMENT.values():
    _row["kb_violations"] = None  # not reported (Fig. 9 shows the BC leaves k_b)

TABLE4_KEYS = ("pe", "rmse", "r2", "nse", "rsr")
TABLE5_KEYS = ("mean", "median", "skewness", "kurtosis", "cv", "ci_low", "ci_high")

KB = 0.001
TS = 1e-3
DT = 1e-4
LOAD_FORCE = 800.0  # [N], see the module docstring
DELAY = 2e-4  # [s]
X_NOISE = 5e-6  # [m]
P_NOISE = 2e4  # [Pa]
AIR_FRACTION = 0.005  # entrained air at atmospheric pressure [-], see bench_fluid

#: The bench uncertainties and their magnitudes (what the reports list).
BENCH_UNCERTAINTIES = {
    "parameter_mismatch": {"B_p": 1.3, "beta_e": 0.85, "C_il": 2.0,
                           "note": "true/nominal factors (Remark 4); controllers keep Table 1"},
    "friction": {"coulomb_N": 150.0, "static_N": 250.0, "stribeck_velocity_m_s": 0.005},
    "load_force": {"F_L_N": LOAD_FORCE, "profile": "constant",
                   "note": "loading cylinder on a constant 2 V command (Remark 4); magnitude "
                           "chosen so that the BC's mean error is near Table 5"},
    "sensor_noise": {"displacement_std_m": X_NOISE, "pressure_std_Pa": P_NOISE,
                     "chain": "4-20 mA -> 2-10 V -> 16-bit A/D"},
    "actuator": {"dac_bits": 12, "range_V": [-10.0, 10.0]},
    "computation_delay_s": DELAY,
    "fluid": {"bulk_modulus": "entrained_air", "air_fraction": AIR_FRACTION,
              "cavitation": True, "vapour_pressure_Pa_abs": 2e3,
              "note": "isothermal entrained-air modulus; chambers held at or above vapour "
                      "pressure (cavity volume model)"},
    "cylinder": {"stroke_m": "V0/A_p = 0.101 (derived: half of each centred chamber volume "
                             "is dead volume)", "end_stops": "+-stroke/2, k = 1e8 N/m, "
                                                              "c = 1e4 N s/m"},
    "spool": {"order": 2, "bandwidth_hz": 1000.0, "zeta": 0.7,
              "note": "OCNCS/ESMO-OCNCS violate k_b with 200-400 Hz spools; 1000 Hz is the "
                      "slowest tested at which all four stay stable"},
}


def bench_fluid() -> Fluid:
    """The bench's oil: 0.5 % entrained air at atmospheric pressure and the cavitation floor.

    Chosen over the constant modulus because the bench runs where the constant modulus is
    least right: the sealed chamber of a reversal and the rebound from an end stop drive a
    chamber towards vacuum, where entrained air makes the oil far softer (and a constant
    modulus would let the pressure fall below absolute vacuum without the floor). 0.5 % is the
    lower half of the 0.5-2 % (sometimes quoted up to 5 %) of entrained air reported for
    industrial systems (Gholizadeh et al. 2011); at the bench's mid-supply pressure (4 MPa) it
    lowers the modulus by 2 %, within the mismatch the study already assumes."""
    return Fluid(bulk_modulus="entrained_air", air_fraction=AIR_FRACTION, cavitation=True)


def bench_plant(**overrides) -> Plant:
    """The two-chamber plant, valve input, with the bench's mismatch, friction, spool and oil
    (:func:`bench_fluid`); end stops at +-stroke/2 of the cylinder (the default)."""
    kw = dict(
        model="two_chamber", input="valve",
        mismatch=Mismatch(B_p=1.3, beta_e=0.85, C_il=2.0),
        friction=Friction(coulomb=150.0, static=250.0, stribeck_velocity=0.005),
        spool=SpoolDynamics(order=2, bandwidth_hz=1000.0, zeta=0.7),
        chambers=TwoChamberParameters(fluid=bench_fluid()),
    )
    kw.update(overrides)
    return Plant(**kw)


def bench_signal_chain(*, x_noise: float = X_NOISE, p_noise: float = P_NOISE,
                       delay: float = DELAY) -> Bench:
    """Sensors (4-20 mA, 2-10 V, 16-bit A/D, seeded noise), 12-bit D/A and the delay."""
    return Bench(
        displacement=Sensor(lo=-0.05, hi=0.05, unit="m", noise_std=x_noise),
        pressure_1=Sensor(lo=0.0, hi=25e6, unit="Pa", noise_std=p_noise),
        pressure_2=Sensor(lo=0.0, hi=25e6, unit="Pa", noise_std=p_noise),
        delay=delay,
    )


def _controller(name: str, derivative: str, velocity_tau: float, esmo_feed: str = "measured"):
    opts = dict(feed="measured", kb=KB, derivative=derivative, velocity_tau=velocity_tau)
    if name.startswith("ESMO-"):  # Remark 6: measured + differentiated, or the ESMO's states
        opts["feed"] = esmo_feed
    if name == "BC":
        return BC.paper_experiment(**opts), None
    if name == "OCNCS":
        return OCNCS.paper_experiment(on_violation="record", **opts), None
    if name == "ESMO-RABC":
        return RABC.paper_experiment(**opts), ESMO.paper_experiment()
    if name == "ESMO-OCNCS":
        return (OCNCS.paper_experiment(use_estimates=True, on_violation="record", **opts),
                ESMO.paper_experiment())
    raise ParameterError(f"unknown controller {name!r}; choose one of {', '.join(CONTROLLERS)}",
                         field="controller", value=name)


def experiment_setup(name: str, *, duration: float = 5.0, seed: int = 0,
                     derivative: str = "analytic", velocity_tau: float = 0.0,
                     esmo_feed: str = "measured", **overrides) -> Scenario:
    """The simulated-bench scenario of controller ``name`` (one of :data:`CONTROLLERS`).

    ``esmo_feed`` is what the ESMO-based laws are fed (Remark 6): 'measured' (x1 and p_L from
    the sensors, x2 by differentiating x1, as the BC and the OCNCS) or 'observer' (the ESMO's
    estimates x_hat1..3); their Delta estimates come from the ESMO either way.

    ``overrides`` replace Scenario fields (``plant``, ``bench``, ``uncertainty``, ``sim``,
    ``controller``, ``observer``, ``reference``, ``initial``); any other key raises
    :class:`~ehss.errors.ParameterError` naming the valid ones.
    """
    check_fields(Scenario, overrides, "scenario", settings=False)
    ctrl, obs = _controller(name, derivative, velocity_tau, esmo_feed)
    kw = dict(
        controller=ctrl, observer=obs, plant=bench_plant(),
        uncertainty=Uncertainty(load_force=Constant(LOAD_FORCE)),
        reference=Sine(0.01, 1.0), bench=bench_signal_chain(),
        sim=SimSettings(duration=duration, dt=DT, mode="sampled", Ts=TS, log_rate=1000.0),
        name=name, seed=seed,
    )
    kw.update(overrides)
    return Scenario(**kw)


# ----------------------------------------------------------------------------- study
#: Noise seeds of the study (seeds ``seed .. seed + SEEDS - 1``).
SEEDS = 16
#: Start perturbations of x1 [m] for the numerical scatter (added to y_d(0), seed ``seed``).
PERTURBATIONS = (1e-9, -1e-9, 2e-9)
#: A row's numerical scatter is shown where its relative spread exceeds this.
SCATTER_NEGLIGIBLE = 1e-3
#: |u| at or above this share of u_max counts as saturated.
SATURATION_LEVEL = 0.999
#: Per-run values beyond Tables 4-5 (what each seed adds to the summary).
EXTRA_KEYS = ("saturation_share", "reversals_per_s", "kb_violations", "pe_true_x1",
              "rmse_true_x1")
EXTRA_LABELS = {"saturation_share": "share of samples with |u| >= 0.999 u_max",
                "reversals_per_s": "sign reversals of u per second",
                "kb_violations": "samples with |z1| >= k_b", "pe_true_x1": "PE of true x1 [m]",
                "rmse_true_x1": "RMSE of true x1 [m]"}
#: The paper's PE ranking, best first (Table 4).
PAPER_RANKING = ("ESMO-OCNCS", "ESMO-RABC", "OCNCS", "BC")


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
            kw["plant"] = bench_plant(chambers=TwoChamberParameters(fluid=Fluid()))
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
    header = ["controller"] + [c for k in keys for c in (k, f"{k}_paper", f"{k}_ratio",
                                                          f"{k}_q25", f"{k}_q75", f"{k}_min",
                                                          f"{k}_max")]
    lines = []
    for name, r in rows.items():
        line = [name]
        for k in keys:
            o, p = r["metrics"].get(k), r["paper"].get(k)
            sm = r["summary"].get(k, {})
            line += [o, p, ratio(o, p)] + [sm.get(q) for q in ("q25", "q75", "min", "max")]
        lines.append(line)
    return write_csv(path, header, lines)


def _uncertainty_lines() -> list[str]:
    return [f"{k}: {json.dumps(v)}" for k, v in BENCH_UNCERTAINTIES.items()]


DISCLAIMER = ("This is a SIMULATED bench, not the paper's experimental rig: a two-chamber "
              "plant model with the uncertainties listed below, compared with the published "
              "experimental Tables 4 and 5.")


def run_experiment_study(out_dir, *, controllers=CONTROLLERS, duration: float = 5.0,
                         window=(0.5, None), seed: int = 0, seeds: int = SEEDS,
                         figures: bool = True, sensitivity: bool = False,
                         sensitivity_seeds: int = 8, threads: int | None = None) -> dict:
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
    x1 start perturbations :data:`PERTURBATIONS`). ``sensitivity=True`` adds
    :func:`sensitivity_study` over ``sensitivity_seeds`` seeds."""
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
    data["timing_s"] = {"runs": t_runs, "total_without_figures": wall,
                        "runs_count": len(setups) + len(pert)}
    data["version"] = __version__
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

    sections = _sections(rows, data, sens, duration, window, seed_list)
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


def _sections(rows, data, sens, duration, window, seeds) -> list:
    """(title, text, table or None) of the report, Markdown and HTML alike."""
    n = len(seeds)
    sec = []
    for title, keys in (("Table 4: performance indicators", TABLE4_KEYS),
                        ("Table 5: statistics of the tracking error z1 = y - y_d", TABLE5_KEYS)):
        sec.append((title, f"Each cell: ours / paper (ours / paper), ours the median over "
                           f"{n} noise seeds. Window {window}.", _table(rows, keys)))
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
    lines.append("Saturation share of u (|u| >= 0.999 u_max) and sign reversals of u per second, "
                 "medians over the seeds:")
    for name in CONTROLLERS:
        if name in data:
            m = data[name]["metrics"]
            lines.append(f"  {name:11s} saturation {fmt(m.get('saturation_share'))}  "
                         f"reversals/s {fmt(m.get('reversals_per_s'))}")
    lines.append("")
    return "\n".join(lines) + "\n"
