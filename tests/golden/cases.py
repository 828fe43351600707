"""The scenarios whose logged signals are pinned bit for bit across refactors (issue 9).

Every example file, the four controllers of the paper's simulation study (analytic and
numeric derivatives), the simulated-bench study, and one scenario for every law and mode a
refactor could disturb (each observer, command-filter derivatives, PID, sampled mode with
either observer step, the two-chamber plant with spool and friction in continuous mode).
Durations are short: a bit pattern changes at the first step it is wrong.

``python tests/golden/record.py`` rewrites ``golden.json`` (run it only at a commit whose
results are the reference, and say so in the commit message).
"""

from __future__ import annotations

import hashlib
import tomllib
from pathlib import Path

import numpy as np

EXAMPLES = Path(__file__).parents[2] / "examples"


def _example_cases():
    from ehss.cli.config import load_compare, load_scenario

    out = {}
    for path in sorted(EXAMPLES.glob("*.toml")):
        with open(path, "rb") as fh:
            compare = "controllers" in tomllib.load(fh)
        if compare:
            cfg = load_compare(path, {"duration": 0.3})
            for label, sc in cfg.scenarios.items():
                out[f"example:{path.stem}:{label}"] = sc
        else:
            out[f"example:{path.stem}"] = load_scenario(path, {"duration": 0.3}).scenario
    return out


def cases() -> dict:
    """name -> Scenario."""
    import dataclasses

    from ehss import ESMO, ESO, OCNCS, PID, ESMOSign, SimSettings
    from ehss.paper.bench_setup import CONTROLLERS as BENCH
    from ehss.paper.bench_setup import experiment_setup
    from ehss.paper.published import CONTROLLERS
    from ehss.paper.scenarios import paper_setup

    out = _example_cases()
    sim = SimSettings(duration=0.5, dt=1e-6, log_rate=2000.0)
    # (the cases named ':numeric' were recorded with what is now the mode 'simulink': issue 12
    # made 'numeric' converge and kept the old behaviour, bit for bit, under that name)
    for name in CONTROLLERS:
        for label, deriv in (("analytic", "analytic"), ("numeric", "simulink")):
            out[f"paper:{name}:{label}"] = paper_setup(name, sim=sim, derivative=deriv)
    for name in BENCH:
        out[f"bench:{name}"] = experiment_setup(name, duration=0.5)
    base = paper_setup("ESMO-OCNCS", sim=SimSettings(duration=0.3, dt=1e-6, log_rate=2000.0))
    rep = dataclasses.replace
    out["law:OCNCS-filter"] = rep(base, controller=OCNCS.paper_simulation(
        use_estimates=True, derivative="filter"))
    out["law:RABC-filter"] = rep(paper_setup("ESMO-RABC", sim=base.sim, derivative="filter"))
    out["law:ESO-OCNCS"] = rep(base, observer=ESO())
    out["law:ESMOSign-OCNCS"] = rep(base, observer=ESMOSign(), controller=OCNCS.paper_simulation(
        use_estimates=True, on_violation="record"))
    out["law:ESMOSign-paper"] = rep(base, observer=ESMOSign(signs="paper"),
                                    controller=OCNCS.paper_simulation(on_violation="record"))
    out["law:BC-paper-signs"] = paper_setup("BC", sim=base.sim, signs="paper")
    out["law:PID"] = rep(base, controller=PID(), observer=None)
    out["law:OCNCS-observer-feed"] = rep(base, controller=OCNCS.paper_simulation(
        use_estimates=True, feed="observer", on_violation="record"))
    bench = experiment_setup("ESMO-OCNCS", duration=0.3)
    out["mode:sampled-euler"] = rep(bench, sim=rep(bench.sim, observer_discretisation="euler"),
                                    observer=ESMO.paper_simulation())
    out["mode:continuous-two-chamber"] = rep(
        experiment_setup("BC", duration=0.1), bench=None,
        sim=SimSettings(duration=0.1, dt=1e-6, log_rate=2000.0),
        controller=rep(experiment_setup("BC").controller, feed="true"))
    out["mode:sampled-filter"] = rep(bench, controller=rep(bench.controller, derivative="filter"))
    out["mode:sampled-numeric"] = rep(bench, controller=rep(bench.controller,
                                                            derivative="simulink"))
    return out


def fingerprint(result) -> dict:
    """sha256 of every logged signal's float64 bytes, plus the run's stats and status."""
    sig = {k: hashlib.sha256(np.ascontiguousarray(v, dtype=np.float64).tobytes()).hexdigest()[:24]
           for k, v in result.signals.items()}
    stats = {k: v for k, v in result.stats.items() if k not in ("wall_time_s", "ns_per_step")}
    return {"status": result.status, "n": len(result), "stats": stats, "signals": sig}


def run(sc):
    from ehss import simulate

    return simulate(sc, raise_on_failure=False)
