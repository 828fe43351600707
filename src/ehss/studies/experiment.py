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
"""

from __future__ import annotations

import html
import json
from pathlib import Path

from ehss._version import __version__
from ehss.controllers import BC, OCNCS, RABC
from ehss.errors import ParameterError
from ehss.observers import ESMO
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
from ehss.reports.tables import fmt, html_table, markdown_table, write_csv, write_json
from ehss.signals import Constant, Sine
from ehss.simulation.scenario import Scenario, SimSettings
from ehss.studies.paper import CONTROLLERS, check_fields
from ehss.studies.runs import ratio

__all__ = [
    "BENCH_UNCERTAINTIES", "CONTROLLERS", "PAPER_TABLES_EXPERIMENT", "bench_plant",
    "bench_signal_chain", "experiment_setup", "run_experiment_study",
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


def _controller(name: str, derivative: str, velocity_tau: float):
    opts = dict(feed="measured", kb=KB, derivative=derivative, velocity_tau=velocity_tau)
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
                     **overrides) -> Scenario:
    """The simulated-bench scenario of controller ``name`` (one of :data:`CONTROLLERS`).

    ``overrides`` replace Scenario fields (``plant``, ``bench``, ``uncertainty``, ``sim``,
    ``controller``, ``observer``, ``reference``, ``initial``); any other key raises
    :class:`~ehss.errors.ParameterError` naming the valid ones.
    """
    check_fields(Scenario, overrides, "scenario", settings=False)
    ctrl, obs = _controller(name, derivative, velocity_tau)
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
def _table(rows: dict, keys) -> tuple[list[str], list[list[str]]]:
    """Header and cells 'ours / paper (ratio)' of Table 4 or 5 (``keys``)."""
    header = ["controller"] + [f"{k} ours / paper (ratio)" for k in keys]
    cells = []
    for name, r in rows.items():
        line = [name]
        for k in keys:
            o, p = r["metrics"].get(k), r["paper"].get(k)
            line.append(f"{fmt(o)} / {fmt(p)} ({fmt(ratio(o, p))})")
        cells.append(line)
    return header, cells


def _write_table(path: Path, rows: dict, keys) -> Path:
    header = ["controller"] + [c for k in keys for c in (k, f"{k}_paper", f"{k}_ratio")]
    lines = []
    for name, r in rows.items():
        line = [name]
        for k in keys:
            o, p = r["metrics"].get(k), r["paper"].get(k)
            line += [o, p, ratio(o, p)]
        lines.append(line)
    return write_csv(path, header, lines)


def _uncertainty_lines() -> list[str]:
    return [f"{k}: {json.dumps(v)}" for k, v in BENCH_UNCERTAINTIES.items()]


DISCLAIMER = ("This is a SIMULATED bench, not the paper's experimental rig: a two-chamber "
              "plant model with the uncertainties listed below, compared with the published "
              "experimental Tables 4 and 5.")


def run_experiment_study(out_dir, *, controllers=CONTROLLERS, duration: float = 5.0,
                         window=(0.5, None), seed: int = 0, figures: bool = True) -> dict:
    """Simulate the four controllers on the simulated bench and write ``results.json``,
    ``table4.csv``, ``table5.csv``, ``fig9..fig12_<name>.png/.svg`` (tracking and error with
    +-k_b), ``fig13_esmo.png/.svg`` (ESMO estimates of the ESMO-OCNCS), ``report.md`` and a
    self-contained ``report.html`` into ``out_dir``. Returns the results dict."""
    from ehss.metrics import compute_metrics
    from ehss.simulation import simulate

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows, results, derivs = {}, {}, {}
    n_samples = None
    sc = None
    for name in controllers:
        sc = experiment_setup(name, duration=duration, seed=seed)
        res = simulate(sc, raise_on_failure=False)
        results[name] = res
        derivs[name] = sc.controller.derivative
        if len(res) >= 3 and res.status != "diverged":
            # R_out of (59) is the displacement sensor signal: score the sampled reading
            m = compute_metrics(res["t"], res["y_measured"], res["y_d"], kb=KB, window=window)
            m_true = res.metrics(window=window, kb=KB)
            m["pe_true_x1"] = m_true["pe"]
            m["rmse_true_x1"] = m_true["rmse"]
            m["kb_violations_true_x1"] = m_true["kb_violations"]
            n_samples = m["n"]
        else:
            m = {k: None for k in TABLE4_KEYS + TABLE5_KEYS}
        m["status"] = res.status
        m["max_abs_u"] = float(abs(res["u"]).max()) if len(res) else None
        rows[name] = {"metrics": m, "paper": dict(PAPER_TABLES_EXPERIMENT.get(name, {}))}

    w0, w1 = window if window is not None else (None, None)
    data = dict(rows)
    data["assumptions"] = {
        "study": "simulated bench (Sect. 4.2 analogue), not the paper's rig",
        "integration_step_s": DT, "integrator": "RK4", "Ts_s": TS, "mode": "sampled (ZOH)",
        "derivative": derivs, "feed": "measured", "velocity": "backward difference of x1",
        "initial_state": "plant at rest on the reference (x1 = y_d(0)); observer at x_hat1 = x1",
        "window_s": [w0, w1], "samples": n_samples, "valve": True, "plant_model": "two_chamber",
        "duration_s": duration, "seed": seed, "kb_m": KB, "reference": "0.01 sin(2 pi t) m",
        "metrics_on": "the displacement sensor reading vs y_d, as (59) defines R_out; the same "
                      "metrics of the true x1 are under pe_true_x1, rmse_true_x1",
        "uncertainties": BENCH_UNCERTAINTIES,
    }
    data["version"] = __version__
    write_json(out / "results.json", data)
    _write_table(out / "table4.csv", rows, TABLE4_KEYS)
    _write_table(out / "table5.csv", rows, TABLE5_KEYS)

    figs = []
    if figures:
        from ehss.reports.plots import plot_estimates, plot_tracking_and_error, save_figure

        fig_no = {"BC": 9, "OCNCS": 10, "ESMO-RABC": 11, "ESMO-OCNCS": 12}
        for name, res in results.items():
            if len(res) < 2:
                continue
            stem = f"fig{fig_no.get(name, 0)}_{name.lower()}"
            fig = plot_tracking_and_error(res, kb=KB,
                                          title=f"{name} on the simulated bench (cf. Fig. "
                                                f"{fig_no.get(name)})")
            save_figure(fig, out / stem)
            figs.append(stem)
        est = results.get("ESMO-OCNCS") or results.get("ESMO-RABC")
        if est is not None and len(est) >= 2:
            fig = plot_estimates(est, title="ESMO estimates on the simulated bench (cf. Fig. 13)")
            save_figure(fig, out / "fig13_esmo")
            figs.append("fig13_esmo")

    unc = "\n".join(f"- {s}" for s in _uncertainty_lines())
    findings = _findings(rows)
    md = (f"# Experimental study (Tables 4-5 analogue) on a SIMULATED bench\n\n{DISCLAIMER}\n\n"
          f"Two-chamber plant through the valve, T_s = {TS} s, dt = {DT} s, feed = measured, "
          f"duration {duration} s, window {window}, seed {seed}, ehss {__version__}.\n\n"
          f"## Uncertainties included\n\n{unc}\n\n"
          "## Table 4 (ours / paper, ratio ours/paper)\n\n"
          f"{markdown_table(*_table(rows, TABLE4_KEYS))}\n\n"
          "## Table 5 (ours / paper, ratio ours/paper)\n\n"
          f"{markdown_table(*_table(rows, TABLE5_KEYS))}\n\n"
          f"## Findings\n\n{findings}\n\n"
          "## Status\n\n" + "\n".join(
              f"- {n}: {r['metrics']['status']}, k_b violations (samples in window): "
              f"{r['metrics'].get('kb_violations')}" for n, r in rows.items()) + "\n\n"
          "## Figures\n\n" + "\n".join(f"![{s}]({s}.png)" for s in figs) + "\n")
    (out / "report.md").write_text(md)

    imgs = ""
    for s in figs:
        svg = (out / f"{s}.svg").read_text()
        svg = svg[svg.find("<svg"):]
        imgs += f"<figure>{svg}<figcaption>{html.escape(s)}</figcaption></figure>\n"
    lis = "".join(f"<li>{html.escape(s)}</li>" for s in _uncertainty_lines())
    doc = (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>ehss simulated bench"
           "</title><style>table{border-collapse:collapse}td,th{border:1px solid #999;"
           "padding:3px 6px;font-size:13px}figure svg{max-width:100%;height:auto}</style>"
           f"</head><body><h1>Experimental study on a SIMULATED bench</h1>"
           f"<p><strong>{html.escape(DISCLAIMER)}</strong></p><h2>Uncertainties included</h2>"
           f"<ul>{lis}</ul><h2>Table 4</h2>{html_table(*_table(rows, TABLE4_KEYS))}"
           f"<h2>Table 5</h2>{html_table(*_table(rows, TABLE5_KEYS))}"
           f"<h2>Findings</h2><p>{html.escape(findings)}</p>"
           f"<h2>Figures</h2>{imgs}</body></html>")
    (out / "report.html").write_text(doc)
    return data


def _findings(rows: dict) -> str:
    """What the numbers say, generated from them: the PE ranking ours against the paper's."""
    ours = {n: r["metrics"].get("pe") for n, r in rows.items()}
    paper = {n: r["paper"].get("pe") for n, r in rows.items()}
    if any(v is None for v in ours.values()):
        return "Some runs did not finish; see the status list."
    rank_o = sorted(ours, key=ours.get)
    rank_p = sorted((n for n in paper if paper[n] is not None), key=paper.get)
    text = (f"Peak error ranking, best first: ours {', '.join(rank_o)}; the paper's "
            f"{', '.join(rank_p)}. ")
    if rank_o == rank_p:
        text += "The simulated bench reproduces the paper's ordering. "
    else:
        text += ("The simulated bench does not reproduce the paper's ordering: on this model the "
                 "best controller is " + rank_o[0] + ", the paper's is " + rank_p[0] + ". ")
    ratios = ", ".join(f"{n} {ours[n] / paper[n]:.3g}" for n in rows if paper.get(n))
    text += (f"PE ours/paper: {ratios}. Every number here depends on the bench model's "
             "assumptions listed above (the paper does not give its rig's friction, load, noise, "
             "valve bandwidth or parameter errors), so these rows are an analogue of Tables 4-5, "
             "not a reproduction of them.")
    return text


def table_text(data: dict) -> str:
    """Tables 4 and 5 as text: each cell 'ours / paper (ratio)', plus whether |z1| < k_b held
    (on the sensor reading) over the window."""
    lines = []
    for title, keys in (("Table 4 (simulated bench)", TABLE4_KEYS),
                        ("Table 5 (simulated bench)", TABLE5_KEYS)):
        lines.append(f"{title}: ours / paper (ours/paper)")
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
    return "\n".join(lines) + "\n"
