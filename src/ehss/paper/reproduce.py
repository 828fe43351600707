"""Reproduce the paper's simulation study (Sect. 4): the four controllers under one set of
conditions (:class:`~ehss.paper.settings.ReproduceSettings`), Tables 2-3 next to the published
values, Figs 3-7, the study of the unstated choices and a report, all written into one folder
(:func:`reproduce`).

Usage (the same as ``ehss reproduce --out results/paper``; ``tests/test_reproduce.py`` runs
it)::

    from ehss.paper.reproduce import reproduce
    from ehss.paper.reproduction_outputs import format_tables
    from ehss.paper.settings import ReproduceSettings

    rep = reproduce(ReproduceSettings(), "results/paper")   # sensitivity='quick' by default
    print(format_tables(rep))                               # Tables 2-3: ours, paper, ratio

The order of the work keeps two cores busy (see :func:`reproduce`); a cold cache is compiled by
two processes at once (:mod:`ehss.paper.warmup`).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ehss.core import cache as _cache
from ehss.errors import ConfigError, ParameterError
from ehss.paper import unstated_choices as sens
from ehss.paper import warmup
from ehss.paper.reproduction import Converged, Reproduction, run_file_stem
from ehss.paper.reproduction_outputs import make_figures, write_results_json, write_tables
from ehss.paper.reproduction_report import write_report
from ehss.paper.runs import Run, RunStore, run_controller, run_from_file, score
from ehss.paper.settings import CONVERGED_RTOL, ReproduceSettings, converged_settings
from ehss.simulation.family import shared_loops
from ehss.simulation.result_io import csv_sidecar

__all__ = ["converged_runs", "reproduce"]


def converged_runs(settings: ReproduceSettings, window: tuple[float, float],
                   say: Callable[[str], None]) -> dict[str, Converged]:
    """Run :func:`~ehss.paper.settings.converged_settings` for every controller and score each
    on ``window``."""
    conv = converged_settings(settings)
    if conv is None or not settings.converged:
        return {}
    out: dict[str, Converged] = {}
    for name in settings.controllers:
        try:
            run = run_controller(conv, name)
        except (ConfigError, ParameterError) as exc:  # e.g. feed='measured': needs RK4
            out[name] = Converged(None, None, f"not computed: {exc}")
            say(f"{name}: no converged row ({exc})")
            continue
        m = score(run.result, window, run.scenario.controller.kb)
        out[name] = Converged(run, m, "" if run.ok else f"stopped early: {run.error}")
        pe = f"PE = {m['pe']:.6g} m" if m is not None else "no metrics"
        steps = run.result.stats.get("accepted_steps") if run.result is not None else None
        say(f"{name}: converged continuous-time run in {run.wall_s:.2f} s ({steps} Radau "
            f"steps), {pe}")
    return out




@shared_loops()  # four controllers and their variants: one loop per mode for them all
def reproduce(
    settings: ReproduceSettings | None = None,
    out: str | Path = "results/paper",
    *,
    sensitivity: str = "quick",
    figures: bool = True,
    report: bool = True,
    progress: Callable[[str], None] | None = None,
    command: str = "",
    txn=None,
) -> Reproduction:
    """Run the study, score it against Tables 2-3 and write every output file into ``out``.

    Writes ``results.json``, ``table2.csv``, ``table3.csv``, ``runs/<controller>.<format>``,
    the figures ``fig3_bc`` ... ``fig6_esmo-ocncs``, ``fig7_esmo-estimates`` and
    ``tracking-errors`` (PNG and SVG; :func:`~ehss.paper.reproduction_outputs.figure_stem`), the
    sensitivity tables (``sensitivity.csv``) and ``report.html`` / ``report.md``. Runs that stop
    early are kept (partial results) and reported; use :attr:`Reproduction.failed` to see which.

    Parameters
    ----------
    sensitivity : {'none', 'quick', 'full'}
        How much of :mod:`ehss.paper.unstated_choices` to run and report.
    progress : callable, optional
        Called with one line of text per step (the CLI prints it to stderr).
    txn : ehss.outputs.OutputRun, optional
        The open output folder. When it resumes an unfinished run, the controller runs and
        sensitivity runs that run finished are loaded back instead of run again (the scratch
        checkpoints of the sensitivity runs go away with the commit).
    """
    settings = settings or ReproduceSettings()
    if sensitivity not in sens.LEVELS:
        raise ConfigError(
            f"sensitivity: choose one of {', '.join(sens.LEVELS)}, got {sensitivity!r}",
            path="sensitivity",
        )
    say = progress or (lambda _msg: None)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    window = settings.metric_window()
    runs: dict[str, Run] = {}
    metrics: dict[str, dict | None] = {}
    rep = Reproduction(settings, runs, metrics, window, command=command)
    # a cold cache: a second process compiles what only the sensitivity study runs
    cold = _cache.is_cold()
    second = warmup.start() if sensitivity != "none" else None
    try:
        _main_runs(settings, out, rep, say, txn)
    except BaseException:
        if second is not None:
            second.kill()
        raise
    rep.timings["simulation"] = time.perf_counter() - t_start

    # The order keeps both cores busy: the figures hold the GIL (matplotlib), the compiled
    # runs release it. Warm cache: the sensitivity study and the converged rows run in
    # threads beside the figures. Cold cache, with the second process compiling the other
    # kernels: the sensitivity study's runs that need only the continuous-time loop (compiled
    # by now) run in a thread beside the figures, the rest once the second process has
    # compiled the sampled loop and the filters (its ready line), and the converged rows once
    # it has compiled the integrator (its exit). Cold without a second process: figures,
    # sensitivity, then the converged rows (two compilations in one process share its GIL:
    # 92 s against 72 s cold with EHSS_WARMUP=0).
    pending = None
    converge = settings.converged and converged_settings(settings) is not None

    def converged_job() -> Any:
        say(f"converged continuous-time rows (Radau IIA, rtol {CONVERGED_RTOL:g}) ...")
        return converged_runs(settings, window, say)

    def sensitivity_job(before_others=None) -> Callable[[], Any]:
        def job():
            t0 = time.perf_counter()
            study = sens.run_sensitivity(
                settings, level=sensitivity, main=rep, progress=say,
                store=None if txn is None else RunStore(txn), before_others=before_others)
            rep.timings["sensitivity"] = time.perf_counter() - t0
            return study
        return job

    try:
        if converge and (not cold or second is not None):
            pending = _Background(converged_job,
                                  None if second is None else lambda: warmup.wait(second))
        early = None
        if sensitivity != "none" and (second is not None or not cold):
            early = _Background(sensitivity_job(
                None if second is None else lambda: warmup.wait_ready(second)))
        if figures:
            _draw_figures(rep, out, say)
        if sensitivity != "none":
            rep.sensitivity = early.result() if early is not None else sensitivity_job()()
            rep.files += rep.sensitivity.write(out)
    except BaseException:
        if second is not None:
            second.kill()
        raise
    if converge and pending is None:
        pending = _Background(converged_job)
    return _finish(rep, out, t_start, report=report, pending=pending)


def _draw_figures(rep: Reproduction, out: Path, say) -> None:
    t0 = time.perf_counter()
    say("drawing figures ...")
    rep.figures = make_figures(rep, out)
    rep.files += [p for paths in rep.figures.values() for p in paths]
    rep.timings["figures"] = time.perf_counter() - t0


class _Background:
    """A call run in a daemon thread (after ``wait_first()``, when given, which ``wall`` does
    not count); :meth:`result` waits for it in short slices, so Ctrl-C still reaches the main
    thread, and re-raises its error there."""

    def __init__(self, fn: Callable[[], Any], wait_first: Callable[[], Any] | None = None):
        self.value: Any = None
        self.error: BaseException | None = None
        self.wall = 0.0
        self._done = threading.Event()

        def work():
            t0 = time.perf_counter()
            try:
                if wait_first is not None:
                    wait_first()
                    t0 = time.perf_counter()
                self.value = fn()
            except BaseException as exc:  # handed to the caller's thread
                self.error = exc
            finally:
                self.wall = time.perf_counter() - t0
                self._done.set()

        threading.Thread(target=work, name="ehss-background", daemon=True).start()

    def result(self) -> Any:
        while not self._done.wait(0.05):
            pass
        if self.error is not None:
            raise self.error
        return self.value


def _main_runs(settings: ReproduceSettings, out: Path, rep: Reproduction, say, txn) -> None:
    """The study's four runs, each saved before it is scored (or loaded back from the
    unfinished run ``txn`` resumes)."""
    runs, metrics, window = rep.runs, rep.metrics, rep.window
    n = len(settings.controllers)
    for i, name in enumerate(settings.controllers, 1):
        path = out / "runs" / f"{run_file_stem(name)}.{settings.result_format}"
        run = None
        if txn is not None and txn.finished(path) and (
                path.suffix != ".csv" or txn.finished(csv_sidecar(path))):
            run = run_from_file(settings, name, path)
        if run is not None:
            say(f"[{i}/{n}] {name}: kept from the unfinished run ({path.name})")
        else:
            say(f"[{i}/{n}] {name}: simulating {settings.duration:g} s at dt = "
                f"{settings.dt:g} s ({settings.derivative_for(name)} derivatives) ...")
            run = run_controller(settings, name)
            if run.result is not None:  # saved before anything scores it
                run.result.save(path)
        runs[name] = run
        if run.result is not None:
            rep.files.append(path)
            if path.suffix == ".csv":  # its metadata sidecar
                rep.files.append(csv_sidecar(path))
        metrics[name] = score(run.result, window, run.scenario.controller.kb)
        m = metrics[name]
        pe = f"PE = {m['pe']:.4g} m" if m is not None else "no metrics"
        state = "ok" if run.ok else f"FAILED: {run.error}"
        say(f"[{i}/{n}] {name}: {state} in {run.wall_s:.2f} s, {pe}")


def _finish(rep: Reproduction, out: Path, t_start: float, *, report: bool,
            pending: _Background | None = None) -> Reproduction:
    """Tables, results.json and the report of a study that has run (``pending``: the
    converged rows, which may still be running)."""
    if pending is not None:
        rep.converged = pending.result()
        rep.timings["converged"] = pending.wall  # (in a thread: it overlaps other steps)
    rep.files += write_tables(rep, out)
    rep.wall_s = time.perf_counter() - t_start
    rep.files.append(write_results_json(rep, out))
    if report:
        t0 = time.perf_counter()
        rep.files += write_report(rep, out)
        rep.timings["report"] = time.perf_counter() - t0
        rep.wall_s = time.perf_counter() - t_start
        write_results_json(rep, out)  # again, with the final timings
    return rep
