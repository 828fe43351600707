"""Gain tuning (``kind = "tune"``): optuna searches one controller's gains to minimise a
metric, or a weighted sum of metrics, averaged over a scenario set, subject to |z1| < k_b in
every run and the valve command staying within its range.

The study file::

    [study]
    kind = "tune"
    scenario = "paper_comparison.toml"
    controllers = ["OCNCS"]        # the controller tuned (one label)
    n = 8                          # scenario set: n Monte Carlo draws of [[study.parameters]]
    seed = 1                       # (none: the nominal scenario alone)

    [study.tune]
    trials = 40
    sampler = "tpe"                # tpe | cmaes
    objective = { pe = 1.0, rmse = 0.5 }   # weighted sum of the set's mean metrics
    [[study.tune.gains]]
    path = "controller.k1"
    low = 50.0
    high = 800.0
    log = true

Each trial runs the whole set in one :func:`~ehss.simulation.simulate_batch` call. A trial is
feasible when every run finished with |z1| < k_b at every step and the valve voltage the law
asks for, u = u_max sqrt(dp_r / (p_s - sign(Q_L) p_L)) Q_L / Q_r (the inverse of (4)), stays
within +-u_max at every logged sample; an infeasible trial scores ``PENALTY`` plus its
violation, so the samplers steer away from it, and is never chosen as the best. The samplers
are seeded and the trials run one after another: the same file gives the same history.

Writes (an :mod:`ehss.outputs` transaction): ``tune.json`` (every trial: gains, objective,
metrics, feasibility), ``history.png``/``.svg`` (the objective per trial and the best feasible
so far) and ``best.toml``, the base scenario with the best gains: ``ehss simulate best.toml``
runs it, and ``ehss.Scenario.from_dict(tomllib.load(open('best.toml', 'rb')))`` builds it.
"""

from __future__ import annotations

import copy
import math
import os
from pathlib import Path

import numpy as np

from ehss.errors import ConfigError, EhssError
from ehss.study.spec import StudySpec, get_path, set_path

__all__ = ["PENALTY", "run_tune", "tune_problem"]

#: Objective of an infeasible trial (plus its violation measure).
PENALTY = 1e3
_TUNE_KEYS = {"trials", "sampler", "objective", "gains"}


def tune_problem(spec: StudySpec) -> dict:
    """The checked tuning options of ``spec.tune``: label, gains, objective weights, trials,
    sampler (one-line ConfigErrors)."""
    from ehss.simulation import Scenario
    from ehss.simulation.batch_store import METRIC_COLUMNS

    t = dict(spec.tune)
    unknown = sorted(set(t) - _TUNE_KEYS)
    if unknown:
        raise ConfigError(f"study.tune.{unknown[0]}: unknown field; valid fields: "
                          f"{', '.join(sorted(_TUNE_KEYS))}", path=f"study.tune.{unknown[0]}")
    if len(spec.labels) != 1:
        raise ConfigError(f"study.controllers: a tune study tunes one controller; name one of "
                          f"{', '.join(spec.labels)}", path="study.controllers")
    trials = t.get("trials", 30)
    if isinstance(trials, bool) or not isinstance(trials, int) or trials < 1:
        raise ConfigError(f"study.tune.trials: an integer >= 1, got {trials!r}",
                          path="study.tune.trials")
    sampler = t.get("sampler", "tpe")
    if sampler not in ("tpe", "cmaes"):
        raise ConfigError(f"study.tune.sampler: 'tpe' or 'cmaes', got {sampler!r}",
                          path="study.tune.sampler")
    obj = t.get("objective", {"pe": 1.0})
    if not isinstance(obj, dict) or not obj:
        raise ConfigError("study.tune.objective: a table of metric = weight", path="study.tune")
    for k, w in obj.items():
        if k not in METRIC_COLUMNS or k in ("index", "name", "seed", "status"):
            raise ConfigError(f"study.tune.objective.{k}: unknown metric; choose from pe, rmse, "
                              "max_abs_z1, ...", path=f"study.tune.objective.{k}")
        if isinstance(w, bool) or not isinstance(w, int | float) or not math.isfinite(w):
            raise ConfigError(f"study.tune.objective.{k}: a finite weight, got {w!r}",
                              path=f"study.tune.objective.{k}")
    gains = t.get("gains")
    if not isinstance(gains, list) or not gains:
        raise ConfigError("study.tune.gains: missing; add [[study.tune.gains]] tables (path, "
                          "low, high, log)", path="study.tune.gains")
    label = spec.labels[0]
    base = spec.scenarios[label]
    out = []
    for i, g in enumerate(gains):
        where = f"study.tune.gains[{i}]"
        if not isinstance(g, dict) or set(g) - {"path", "low", "high", "log"}:
            raise ConfigError(f"{where}: a table of path, low, high and log", path=where)
        path = g.get("path")
        if not isinstance(path, str) or not path.startswith(("controller.", "observer.")):
            raise ConfigError(f"{where}.path: a controller or observer field "
                              f"('controller.k1'), got {path!r}", path=f"{where}.path")
        get_path(base, path)
        lo, hi, log = g.get("low"), g.get("high"), g.get("log", False)
        if not all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
                   for v in (lo, hi)) or not lo < hi or (log and lo <= 0):
            raise ConfigError(f"{where}: needs finite low < high (> 0 with log = true)",
                              path=where)
        for v in (lo, hi):
            d = copy.deepcopy(base)
            set_path(d, path, float(v))
            try:
                Scenario.from_dict(d)
            except EhssError as exc:
                raise ConfigError(f"{where}: {path} = {v!r} is outside its valid range: {exc}",
                                  path=where) from None
        out.append({"path": path, "low": float(lo), "high": float(hi), "log": bool(log)})
    return {"label": label, "gains": out, "objective": {k: float(w) for k, w in obj.items()},
            "trials": trials, "sampler": sampler}


def _scenario_set(spec: StudySpec, label: str) -> list[dict]:
    if not spec.parameters:
        return [copy.deepcopy(spec.scenarios[label])]
    mc = StudySpec(**{**spec.__dict__, "kind": "montecarlo", "tune": {}})
    cols, seeds = mc.design()
    return [mc.scenario_dict(label, {k: v[j] for k, v in cols.items()}, int(seeds[j]))
            for j in range(len(seeds))]


def _valve_excess(res, sc) -> float:
    """max |u| / u_max - 1 over the logged samples, u the voltage (4) asks for (> 0: out of
    range)."""
    p = sc.plant.params
    q, pl = res["Q_L"], res["x3"]
    drop = p.p_s - np.sign(q) * pl
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.where(drop > 0, p.u_max * np.sqrt(p.dp_r / np.maximum(drop, 1e-300)) * q / p.Q_r,
                     np.where(q == 0, 0.0, np.inf))
    return float(np.max(np.abs(u)) / p.u_max - 1.0) if u.size else 0.0


def run_tune(spec: StudySpec, out: str | os.PathLike, *, overwrite: bool = False,
             quiet: bool = True, command: str = "ehss study (tune)") -> Path:
    """Run the tuning study ``spec`` into folder ``out`` (module docstring); returns the path
    of ``best.toml``. Raises EhssError when no trial was feasible (the history is still
    written)."""
    import optuna

    from ehss.outputs import open_output
    from ehss.reports.plots import save_figure
    from ehss.reports.tables import write_json
    from ehss.simulation import Scenario, simulate_batch
    from ehss.study.worst import scenario_toml

    prob = tune_problem(spec)
    label = prob["label"]
    base_set = _scenario_set(spec, label)
    for d in base_set:
        Scenario.from_dict(d)
    folder = Path(out)
    txn = open_output(folder, command=command, config=spec.to_dict(), overwrite=overwrite)
    history: list[dict] = []

    def gains_of(trial) -> dict[str, float]:
        return {g["path"]: trial.suggest_float(g["path"], g["low"], g["high"], log=g["log"])
                for g in prob["gains"]}

    def objective(trial) -> float:
        gains = gains_of(trial)
        scs = []
        for d in base_set:
            d = copy.deepcopy(d)
            for path, v in gains.items():
                set_path(d, path, v)
            scs.append(Scenario.from_dict(d))
        results = simulate_batch(scs)
        metrics = [r.metrics(window=spec.window) if r.status == "ok" else None
                   for r in results]
        held = [r.status == "ok" and r.stats.get("kb_violation_steps", 1) == 0 for r in results]
        excess = max(_valve_excess(r, sc) for r, sc in zip(results, scs, strict=True))
        means = {k: (float(np.mean([m[k] if k in m else r.stats[k]
                                    for m, r in zip(metrics, results, strict=True)]))
                     if all(m is not None for m in metrics) else math.nan)
                 for k in prob["objective"]}
        value = sum(w * means[k] for k, w in prob["objective"].items())
        feasible = all(held) and excess <= 0 and math.isfinite(value)
        score = value if feasible else PENALTY * (1 + held.count(False) + max(excess, 0.0)
                                                  if math.isfinite(excess) else 2 * PENALTY)
        history.append({"trial": trial.number, "gains": gains, "objective": value,
                        "score": score, "feasible": feasible, "runs_held": held.count(True),
                        "runs": len(held), "valve_excess": excess, "metrics": means})
        return score

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    sampler = (optuna.samplers.TPESampler(seed=spec.seed) if prob["sampler"] == "tpe"
               else optuna.samplers.CmaEsSampler(seed=spec.seed))
    study = optuna.create_study(direction="minimize", sampler=sampler)
    study.optimize(objective, n_trials=prob["trials"], show_progress_bar=not quiet)
    feas = [h for h in history if h["feasible"]]
    best = min(feas, key=lambda h: (h["objective"], h["trial"])) if feas else None
    files = [write_json(folder / "tune.json", {"problem": prob, "seed": spec.seed,
                                               "scenarios": len(base_set), "trials": history,
                                               "best": best})]
    files += save_figure(_fig_history(history, prob), folder / "history", ("png", "svg"))
    if best is None:
        txn.commit(files)
        raise EhssError(f"no feasible trial in {prob['trials']}: every trial broke |z1| < k_b "
                        "or the valve range; widen the gain ranges or add trials")
    d = copy.deepcopy(spec.scenarios[label])
    for path, v in best["gains"].items():
        set_path(d, path, v)
    d["name"] = f"{label} (tuned)"
    header = (f"Gains of {label} tuned by ehss study '{spec.name}' ({prob['sampler']}, "
              f"{prob['trials']} trials, seed {spec.seed}, {len(base_set)} scenario(s)):\n"
              + "".join(f"{p} = {v!r}\n" for p, v in best["gains"].items())
              + f"objective {prob['objective']} = {best['objective']!r}\n"
              + (f"metrics window [s]: {list(spec.window)}\n" if spec.window else "")
              + "Run it: ehss simulate best.toml --out DIR")
    path = folder / "best.toml"
    path.write_text(scenario_toml(d, header=header))
    files.append(path)
    txn.commit(files)
    return path


def _fig_history(history, prob):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7, 3.8), layout="constrained")
    ax = fig.subplots()
    t = [h["trial"] for h in history]
    feas = [h["feasible"] for h in history]
    v = np.array([h["objective"] for h in history], dtype=float)
    ax.scatter([x for x, f in zip(t, feas, strict=True) if f], v[np.array(feas, bool)],
               s=14, label="feasible trial")
    if not all(feas):
        ax.scatter([x for x, f in zip(t, feas, strict=True) if not f],
                   np.full(feas.count(False), np.nanmax(v[np.isfinite(v)]) if np.isfinite(v).any()
                           else 1.0), marker="x", c="r", s=14,
                   label="infeasible (|z1| >= k_b or valve out of range)")
    best, run = [], math.inf
    for h in history:
        if h["feasible"]:
            run = min(run, h["objective"])
        best.append(run)
    ax.step(t, best, where="post", c="k", label="best feasible so far")
    ax.set_yscale("log")
    ax.set_xlabel("trial")
    ax.set_ylabel(" + ".join(f"{w:g} {k}" for k, w in prob["objective"].items()))
    ax.set_title(f"tuning {prob['label']} ({prob['sampler']})")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return fig
