"""Running and scoring the studies' controllers: one run (:func:`run_controller`), many in
parallel (:func:`run_many`), the metrics on a window (:func:`score`) and ours / paper
(:func:`ratio`).

Shared by :mod:`ehss.paper.reproduce` and :mod:`ehss.paper.unstated_choices`; it imports
neither. A "settings" object here is anything with a ``scenario(name)`` method returning the
:class:`~ehss.simulation.scenario.Scenario` of controller ``name`` (e.g.
:class:`~ehss.paper.settings.ReproduceSettings`).
"""

from __future__ import annotations

import hashlib
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numba
import numpy as np

from ehss.errors import (
    ConstraintViolationError,
    DivergenceError,
    ParameterError,
    SimulationError,
)
from ehss.metrics import window_metrics
from ehss.simulation import Result, Scenario, batch, load_result, simulate
from ehss.simulation.simulator import check_initial_constraint

__all__ = [
    "Run",
    "RunStore",
    "ScenarioSource",
    "ratio",
    "run_controller",
    "run_from_file",
    "run_many",
    "score",
    "stop_time_text",
]


class ScenarioSource(Protocol):
    """What :func:`run_controller` and :func:`run_many` need of a settings object."""

    def scenario(self, name: str) -> Scenario: ...


@dataclass
class Run:
    """One controller's run: its scenario, the (possibly partial) result and why it stopped.

    ``failure`` is the error the run stopped with: the :class:`~ehss.errors.SimulationError`
    of a run that stopped early (its ``time`` is when), or the
    :class:`~ehss.errors.ParameterError` of one refused before it started; ``error`` is its
    message.
    """

    name: str
    scenario: Scenario
    result: Result | None
    error: str | None = None
    wall_s: float = 0.0
    failure: SimulationError | ParameterError | None = None

    @property
    def ok(self) -> bool:
        return self.error is None and self.result is not None and self.result.status == "ok"

    @property
    def stop_time(self) -> float | None:
        """Simulated time [s] at which the run stopped early (None if it did not)."""
        return self.failure.time if isinstance(self.failure, SimulationError) else None

    @property
    def kb_held(self) -> bool | None:
        """|z_1| < k_b at every integration step of the whole run (None if it did not run)."""
        if self.result is None:
            return None
        steps = self.result.stats.get("kb_violation_steps")
        if steps is None:  # fall back on the logged samples
            kb = self.scenario.controller.kb
            return bool(np.all(np.abs(self.result["z1"]) < kb))
        return self.ok and steps == 0

    @property
    def max_abs_z1(self) -> float | None:
        if self.result is None:
            return None
        v = self.result.stats.get("max_abs_z1")
        return float(v) if v is not None else float(np.max(np.abs(self.result["z1"])))


def stop_time_text(t: float | None) -> str:
    """' at t = 1.23 s' for a run that stopped at ``t``, '' when it did not stop early."""
    return "" if t is None else f" at t = {t:.3g} s"


def run_controller(settings: ScenarioSource, name: str) -> Run:
    """Simulate controller ``name``; a run that stops early is returned with its partial result
    and the error instead of raising."""
    sc = settings.scenario(name)
    t0 = time.perf_counter()
    failure: SimulationError | ParameterError | None = None
    try:
        res = simulate(sc)
    except SimulationError as exc:
        res, failure = exc.result, exc
    except ParameterError as exc:  # refused to start
        res, failure = None, exc
    err = None if failure is None else str(failure)
    return Run(name, sc, res, err, time.perf_counter() - t0, failure)


def _batch_failure(sc: Scenario, res: Result) -> SimulationError:
    """The error :func:`~ehss.simulation.simulate` would have raised for this stopped run (the
    batch runner returns the partial result instead)."""
    t_stop = sc.sim.t0 + res.stats["steps"] * sc.sim.dt
    if res.stats.get("method") == "radau":  # adaptive steps: the time it stopped at
        t_stop = sc.sim.t0 + res.stats["simulated_duration_s"]
    cls = ConstraintViolationError if res.status == "constraint_violated" else DivergenceError
    return cls(res.message or res.status, time=t_stop, result=res)


def run_from_file(settings: ScenarioSource, name: str, path) -> Run | None:
    """The Run of controller ``name`` that an earlier, unfinished study saved at ``path``
    (what :func:`run_controller` returned then, but the wall time, which comes from the
    result's stats); None for a run that was interrupted (it is to be run again)."""
    res = load_result(path)
    if res.status == "interrupted":
        return None
    sc = settings.scenario(name)
    failure = None if res.status == "ok" else _batch_failure(sc, res)
    return Run(name, sc, res, None if failure is None else str(failure),
               float(res.stats.get("wall_time_s", 0.0)), failure)


class RunStore:
    """Runs checkpointed in an open output folder's scratch area
    (:attr:`ehss.outputs.OutputRun.scratch`), so that a resumed study does not run them
    again. Each run is one result file, named by a hash of its key; the folder's journal
    records it when whole (:meth:`ehss.outputs.OutputRun.finished`)."""

    def __init__(self, txn):
        self.txn = txn

    def path(self, key) -> Path:
        digest = hashlib.sha256(repr(key).encode()).hexdigest()[:32]
        return self.txn.scratch / "runs" / f"{digest}.npz"

    def get(self, key, settings: ScenarioSource, name: str) -> Run | None:
        p = self.path(key)
        return run_from_file(settings, name, p) if self.txn.finished(p) else None

    def put(self, key, run: Run) -> None:
        if run.result is not None and run.result.status != "interrupted":
            run.result.save(self.path(key))


def run_many(jobs: Sequence[tuple[ScenarioSource, str]],
             progress: Callable[[int, int], None] | None = None,
             finished: Callable[[int, Run], None] | None = None) -> list[Run]:
    """Run several (settings, controller) pairs in parallel over scenarios (the batch
    runner's chunks, :class:`ehss.simulation.batch.Chunk`: the same kernel, the same results
    as :func:`run_controller`), each thread taking the next run as it finishes one (no batch
    waits for its slowest run); ``finished(k, run)`` is called as job k's run completes and
    ``progress(done, total)`` every few runs. A run's ``wall_s`` is its own kernel's time."""
    scenarios = [s.scenario(name) for s, name in jobs]
    runs: list[Run | None] = [None] * len(jobs)
    todo = []
    for k, sc in enumerate(scenarios):
        try:
            check_initial_constraint(sc, sc.initial_state())
            todo.append(k)
        except ParameterError as exc:  # refused to start: no result
            runs[k] = Run(jobs[k][1], sc, None, str(exc), failure=exc)
    for k in [k for k in todo if scenarios[k].sim.method != "rk4"]:
        # the stiff integrator (not in the batch runner's fixed-step kernels): one at a time
        t0 = time.perf_counter()
        res = simulate(scenarios[k], raise_on_failure=False)
        failure = None if res.status == "ok" else _batch_failure(scenarios[k], res)
        runs[k] = Run(jobs[k][1], scenarios[k], res, None if failure is None else str(failure),
                      time.perf_counter() - t0, failure)
        todo.remove(k)
    workers = max(1, numba.get_num_threads())
    every = 2 * workers
    done = len(jobs) - len(todo)
    items = [scenarios[k] for k in todo]
    bounds = batch.chunk_bounds([batch.log_rows(sc) for sc in items], None, workers,
                                [sc.sim.steps for sc in items])
    for a, b in bounds:
        chunk = batch.Chunk(items[a:b], a)

        def completed(js: list[int], chunk=chunk, a=a) -> None:
            nonlocal done
            for j in js:
                k = todo[a + j]
                res = chunk.result(j)
                failure = None if res.status == "ok" else _batch_failure(scenarios[k], res)
                runs[k] = Run(jobs[k][1], scenarios[k], res,
                              None if failure is None else str(failure), float(chunk.walls[j]),
                              failure)
                if finished is not None:
                    finished(k, runs[k])
                done += 1
                if progress is not None and (done % every == 0 or done == len(jobs)):
                    progress(done, len(jobs))

        chunk.run(False, completed)  # (no lane groups: studies mix structures)
        del chunk
    return [r for r in runs if r is not None]


def score(result: Result | None, window: tuple[float, float], kb: float) -> dict | None:
    """Tables 2-3 metrics of ``result`` on ``window`` (None when fewer than 3 samples lie in
    the window, e.g. a run that stopped before it): :func:`ehss.metrics.window_metrics`."""
    if result is None:
        return None
    return window_metrics(result.t, result["y"], result["y_d"], window, kb=kb)


def ratio(ours: Any, paper: Any) -> float | None:
    """ours / paper, or None where either is missing, non-finite or the paper's value is 0."""
    if ours is None or paper is None:
        return None
    try:
        o, p = float(ours), float(paper)
    except (TypeError, ValueError):
        return None
    if not (math.isfinite(o) and math.isfinite(p)) or p == 0.0:
        return None
    return o / p
