"""The study of the unstated choices: every variant run for every controller it applies to,
scored on the same steady-state window (:func:`run_sensitivity`), into the rows of
:mod:`~ehss.paper.unstated_choices.rows`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from ehss.errors import ConfigError
from ehss.paper.runs import run_many, score
from ehss.paper.unstated_choices.analysis import (
    fit_phasor,
    linear_prediction,
    reference_frequency,
)
from ehss.paper.unstated_choices.rows import SensitivityRow, SensitivityStudy
from ehss.paper.unstated_choices.variants import (
    SENS_DURATION,
    VARIANTS,
    Variant,
    apply_changes,
)
from ehss.simulation.family import shared_loops

__all__ = ["needs_only_the_continuous_loop", "run_sensitivity"]


def _decimated(result, k: int):
    if k <= 1:
        return result
    from ehss.simulation import Result

    return Result(signals={n: v[::k].copy() for n, v in result.signals.items()},
                  units=dict(result.units), config=result.config, seed=result.seed,
                  version=result.version, status=result.status, message=result.message,
                  stats=result.stats)


def _analyse(row: SensitivityRow, result, scenario) -> None:
    """Fit the fundamentals on the row's window and evaluate the linear prediction."""
    if result is None or row.window is None or row.metrics is None:
        return
    t = result.t
    m = (t >= row.window[0]) & (t <= row.window[1])
    if np.count_nonzero(m) < 8:
        return
    if scenario.plant.input == "valve" and "u" in result:
        umax = scenario.plant.true_params.u_max
        row.saturation = float(np.mean(np.abs(result["u"][m]) >= (1 - 1e-9) * umax))
    f = reference_frequency(scenario)
    row.z1 = fit_phasor(t[m], result["z1"][m], f)
    if scenario.observer is not None and scenario.controller.use_estimates:
        row.d1_err = fit_phasor(t[m], result["Delta1"][m] - result["Delta_hat1"][m], f)
        row.d2_err = fit_phasor(t[m], result["Delta2"][m] - result["Delta_hat2"][m], f)
        row.d1hat = fit_phasor(t[m], result["Delta_hat1"][m], f)
        rate = 1j * 2.0 * math.pi * f * row.d1hat
        row.prediction = linear_prediction(scenario, row.d1_err, row.d2_err, rate)
    elif not scenario.controller.use_estimates:
        row.prediction = linear_prediction(scenario)


def needs_only_the_continuous_loop(scenario) -> bool:
    """Whether ``scenario`` runs on the built-in continuous-time loop alone (fixed-step RK4, no
    command filters to start): once that loop is compiled, nothing else is."""
    from ehss.simulation.family import family_key

    return (scenario.sim.mode == "continuous" and scenario.sim.method == "rk4"
            and getattr(scenario.controller, "derivative", None) != "filter"
            and family_key(scenario) == (None, None))


@shared_loops()  # many controllers and variants: one loop per mode for them all
def run_sensitivity(settings, level: str = "quick", main=None,
                    progress: Callable[[str], None] | None = None,
                    store=None, before_others: Callable[[], None] | None = None
                    ) -> SensitivityStudy:
    """Run every :data:`~ehss.paper.unstated_choices.variants.VARIANTS` entry of ``level`` ('quick'
    or 'full') for the controllers of ``settings`` (a
    :class:`~ehss.paper.settings.ReproduceSettings`).

    ``main`` is the :class:`~ehss.paper.reproduction.Reproduction` of the default runs: rows that
    only score differently reuse its runs (the first 3 s of a 5 s run are the 3 s run).
    ``store`` (a :class:`~ehss.paper.runs.RunStore`) keeps each run as it finishes and
    gives back the runs an interrupted study finished, so that a resumed study does not run
    them again.

    ``before_others`` (a cold start, :mod:`ehss.paper.warmup`): the runs that need only the
    continuous-time loop (:func:`needs_only_the_continuous_loop`) go first, then
    ``before_others()`` is called (it waits until the other kernels are compiled) and the rest
    run. The runs and rows are the same either way.
    """
    say = progress or (lambda _m: None)
    t_start = time.perf_counter()
    duration = min(SENS_DURATION, settings.duration)
    base = settings.replace(duration=duration, window=None)
    window = base.metric_window()
    main_window = main.window if main is not None else settings.metric_window()
    levels = ("quick",) if level == "quick" else ("quick", "full")
    study = SensitivityStudy(level, base, window, main_window)
    jobs = [(v, name) for v in VARIANTS if v.level in levels
            for name in settings.controllers if v.applies(name)]
    if main is None or main_window == window:
        jobs = [(v, n) for v, n in jobs if v.key != "report_window"]
    n_jobs = len(jobs)

    def settings_of(v: Variant):
        return base if v.changes is None else apply_changes(base, v.changes)

    def key_of(v: Variant, name: str):
        return (repr(sorted(dict(v.changes or {}).items(), key=str)), name)

    # the runs: reuse the default runs where only the scoring differs, run the rest in batches
    need: dict[tuple, tuple] = {}
    invalid: dict[str, str] = {}  # variant key -> why it cannot run under these settings
    for v, name in jobs:
        if v.changes is None and main is not None and name in main.runs:
            continue
        try:
            need.setdefault(key_of(v, name), (settings_of(v), name))
        except ConfigError as exc:  # e.g. Ts not a multiple of a user-chosen dt
            invalid[v.key] = str(exc)
    cache = {}
    if store is not None:
        for k in need:
            run = store.get(k, *need[k])
            if run is not None:
                cache[k] = run
    keys = [k for k in need if k not in cache]
    kept = f" ({len(cache)} kept from the unfinished run)" if cache else ""
    say(f"sensitivity: {len(keys)} runs of {duration:g} s for {n_jobs} rows{kept} ...")
    parts = [keys]
    if before_others is not None:
        first = [k for k in keys if needs_only_the_continuous_loop(need[k][0].scenario(k[1]))]
        parts = [first, [k for k in keys if k not in first]]
    done = 0
    for i, part in enumerate(parts):
        if not part:
            continue
        if i > 0 and before_others is not None:
            before_others()
        base_done = done
        runs = run_many([need[k] for k in part],
                        progress=lambda d, _n, b=base_done: say(
                            f"[sensitivity {b + d}/{len(keys)} runs]"),
                        finished=None if store is None else
                        (lambda j, run, part=part: store.put(part[j], run)))
        cache.update(zip(part, runs, strict=True))
        done += len(part)
    for v, name in jobs:
        if v.key in invalid:
            study.rows.append(SensitivityRow(v, name, None, "not_applicable", invalid[v.key]))
            continue
        s = settings_of(v)
        if v.window == "sens":
            win = s.metric_window()
        elif v.window == "main":
            win = main_window
        elif v.window == "whole":
            win = (0.0, settings.duration if v.changes is None else s.duration)
        else:
            win = (float(v.window[0]), min(float(v.window[1]), s.duration))
        if v.changes is None and main is not None and name in main.runs:
            run = main.runs[name]  # same run: only the scoring differs
            wall = 0.0
        else:
            run = cache[key_of(v, name)]
            wall = run.wall_s
        res = _decimated(run.result, v.decimate) if run.result is not None else None
        metrics = score(res, win, run.scenario.controller.kb)
        if run.ok:
            status, msg = "ok", ""
        elif run.result is None:
            status, msg = "not_started", run.error or ""
        else:
            status, msg = run.result.status, run.error or run.result.message
        if metrics is None and status == "ok":
            status = "no_samples"
        row = SensitivityRow(v, name, metrics if status == "ok" else None, status, msg, win,
                             wall, run.stop_time)
        _analyse(row, res, run.scenario)
        study.rows.append(row)
    study.wall_s = time.perf_counter() - t_start
    say(f"sensitivity: {n_jobs} rows in {study.wall_s:.1f} s")
    return study
