"""The ``ehss`` command.

::

    ehss reproduce --out results/paper        # Sect. 4: Tables 2-3, Figs 3-7, report
    ehss simulate examples/paper_esmo_ocncs.toml --out out/esmo_ocncs
    ehss compare examples/paper_comparison.toml --out out/compare
    ehss explain examples/custom_controller.toml  # the compiled dispatch it runs
    ehss --version

Exit codes: 0 success; 1 a simulation stopped early (everything else is still written); 2 a
bad command line, configuration or scenario, refused before anything runs or is written (one
line on stderr naming the offending field, no traceback: an empty, binary or non-regular config
file, a missing [sim] or [controller], a barrier law starting at |z1(0)| >= k_b, a log over the
memory limit, a run estimated to take longer than the run-time limit, an --out that is not a
writable folder or holds another run, an option that does not apply); 130 interrupted by
Ctrl-C, 143 by
SIGTERM (the run in progress stops within a few ms of work, its partial result is written with
status 'interrupted', the remaining runs are skipped; ``--resume`` continues the run later);
3 an internal error (a bug in ehss or an unforeseen failure): one line on stderr naming the
exception and the path of a saved report with its traceback (``~/.cache/ehss/reports/``, or
``EHSS_REPORT_DIR``), never a traceback on the terminal; a folder being written keeps its
journal, so it is visibly incomplete.

The same table holds for every command: ``simulate``, ``compare``, ``reproduce``, ``explain``,
``validate``, ``study run|merge|report``, ``cache``, ``config``, ``rt``, ``bench`` and ``host``.

One grammar: every command that runs something (``simulate``, ``compare``, ``reproduce``,
``study run``, ``rt run``, ``rt check``) takes ``--out DIR``, ``--json``, ``--seed N``,
``--duration S``, ``-q/--quiet`` and ``-v/--verbose``, each with the one meaning of
:data:`ehss.cli.common.SHARED_OPTIONS` (``reproduce --seed`` applies with ``--experiment``,
the simulation study having no randomness: exit 2 otherwise). Commands with subcommands take
them as real subcommands (``study run|merge|report``, ``rt run|check|monitor``, ``bench
serve``, ``cache info|clear|warm``, ``config schema|validate``), each with its own ``--help``;
an option typo prints that subcommand's usage and the closest option. ``ehss study FILE`` is
kept as short for ``ehss study run FILE``, ``rt check --seconds`` as a deprecated alias of
``--duration``.

For the real-time target (:mod:`ehss.cli.rt`): ``rt run`` exits 0 when the run ended in STOPPED,
and on ``--resume`` of a folder that already holds the complete run (nothing to do); 1 when it
ended in FAULT (the log, faults.json, result.npz and metrics.json still written), and after
``rt run --resume`` of a killed target's folder (a real-time run cannot be continued: it is
finished from its log, result status 'interrupted'); 2 for a bad ``--inject`` spec (a kind,
tick or channel that does not exist; also ``bench serve --inject``) or a port that cannot be
bound (busy or privileged: ``rt run --host-link``, ``bench serve --port``, ``host --port``),
refused before the folder is touched; 130 on Ctrl-C, 143 on SIGTERM, with the result written:
the loop writes 0 V, then the log, rt_summary.json, result.npz, faults.json and metrics.json of
the ticks run are written and the folder committed (result status 'interrupted'). A
damaged or incomplete input folder (a study, batch or result whose files no longer match their
manifest, :class:`ehss.errors.IntegrityError`) is bad input: exit 2.
The table is tested for every command (``tests/test_exit_codes.py``).
"""

from __future__ import annotations

import argparse
import math
import shlex
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from ehss._version import __version__
from ehss.cli.common import (
    NO_CONVERGED_HELP,
    add_dev,
    add_verbosity,
    dev_scope,
    fit_window,
    one_line,
    open_run,
    precheck,
    warn,
)
from ehss.errors import ConfigError, EhssError, IntegrityError, ParameterError

EXIT_OK, EXIT_RUN_FAILED, EXIT_USAGE, EXIT_INTERRUPTED, EXIT_TERMINATED = 0, 1, 2, 130, 143
#: An internal error: one line and the path of the saved traceback report (module docstring).
EXIT_INTERNAL = 3


def save_report(exc: BaseException, argv: Sequence[str] | None = None) -> Path | None:
    """Write the traceback of ``exc`` (with the command, ehss, Python and platform versions)
    to a new file in ``EHSS_REPORT_DIR``, else ``~/.cache/ehss/reports``, else the temporary
    folder; returns its path (None when nothing could be written)."""
    import os
    import platform
    import tempfile
    import traceback

    text = (f"ehss {__version__}, Python {platform.python_version()}, {platform.platform()}\n"
            f"command: ehss {' '.join(shlex.quote(a) for a in (argv or []))}\n"
            f"time: {time.strftime('%Y-%m-%dT%H:%M:%S%z')}\n\n"
            + "".join(traceback.format_exception(type(exc), exc, exc.__traceback__)))
    stamp = time.strftime("%Y%m%dT%H%M%S")
    dirs = [os.environ.get("EHSS_REPORT_DIR"),
            Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "ehss" / "reports",
            Path(tempfile.gettempdir()) / "ehss-reports"]
    for d in dirs:
        if not d:
            continue
        try:
            Path(d).mkdir(parents=True, exist_ok=True)
            path = Path(d) / f"ehss-error-{stamp}-{os.getpid()}.txt"
            path.write_text(text, encoding="utf-8")
            return path
        except OSError:
            continue
    return None


# ----------------------------------------------------------------------------- helpers
class _Progress:
    """Progress lines on stderr, each stamped with the elapsed time."""

    def __init__(self, quiet: bool = False):
        self.quiet = quiet
        self.t0 = time.perf_counter()

    def __call__(self, message: str) -> None:
        if not self.quiet:
            print(f"[{time.perf_counter() - self.t0:6.1f} s] {message}", file=sys.stderr,
                  flush=True)


def _error(message: str) -> None:
    print(f"ehss: error: {one_line(message)}", file=sys.stderr)


def _positive_float(name: str):
    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not math.isfinite(v) or v <= 0:
            raise argparse.ArgumentTypeError(f"{name} must be > 0, got {text!r}")
        return v
    return parse


def _window(text: str) -> tuple[float, float]:
    parts = text.replace(":", ",").split(",")
    try:
        t0, t1 = (float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"window must be T0,T1 in seconds (e.g. 3,5), got {text!r}") from None
    if not t0 < t1:
        raise argparse.ArgumentTypeError(f"window needs T0 < T1, got {text!r}")
    return t0, t1


def _controllers(text: str) -> tuple[str, ...]:
    from ehss.paper.published import CONTROLLERS

    names = tuple(p.strip() for p in text.split(",") if p.strip())
    bad = [n for n in names if n not in CONTROLLERS]
    if bad or not names:
        raise argparse.ArgumentTypeError(
            f"unknown controller(s) {', '.join(bad) or repr(text)}; choose from "
            f"{', '.join(CONTROLLERS)} (comma-separated)")
    return names


def _derivative(text: str):
    from ehss.paper.settings import parse_derivative

    try:
        return parse_derivative(text)
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _solver_options(p, default="rk4"):
    """--method and --rtol (ehss.simulation.scenario.SimSettings; README "Solvers")."""
    p.add_argument("--method", choices=("rk4", "radau"), default=default,
                   help="continuous-mode integrator: rk4 (fixed step dt, the paper's study) or "
                        "radau (adaptive stiff Radau IIA, order 5, at --rtol; dt then only sets "
                        "the log grid)" + (" (default: rk4)" if default else
                                           " (default: [sim] method, else rk4)"))
    p.add_argument("--rtol", type=_positive_float("rtol"), default=None if default is None
                   else 1e-8, metavar="R",
                   help="relative tolerance of --method radau (default: 1e-8"
                        + (")" if default else "; or [sim] rtol)"))


# ----------------------------------------------------------------------------- parser
def build_parser() -> argparse.ArgumentParser:
    from ehss.cli import tools
    from ehss.paper.published import CONTROLLERS
    from ehss.paper.settings import DERIVATIVE_MODES, INITIAL_MODES
    from ehss.simulation.result_io import FORMATS

    p = tools.SuggestingParser(
        prog="ehss",
        description="Electro-hydraulic servo systems: simulate scenarios, compare controllers "
                    "and reproduce the paper's simulation study (ESMO-based OCNCS).",
        epilog="Run 'ehss COMMAND --help' for the options of a command. Exit codes: 0 ok, "
               "1 a run stopped early (results still written), 2 bad command line or config, "
               "3 internal error (traceback saved to a report file).",
    )
    p.add_argument("--version", action="version", version=f"ehss {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    r = sub.add_parser(
        "reproduce", help="the paper's simulation study: Tables 2-3, Figs 3-7, report",
        description="Run BC, OCNCS, ESMO-RABC and ESMO-OCNCS under the conditions of Sect. 4, "
                    "print Tables 2-3 beside the published values and write results.json, "
                    "table2.csv, table3.csv, the figures, the sensitivity study and "
                    "report.html/report.md into --out.")
    r.add_argument("--out", type=Path, default=Path("results/paper"), metavar="DIR",
                   help="output directory (default: results/paper)")
    r.add_argument("--controllers", type=_controllers, default=CONTROLLERS, metavar="LIST",
                   help=f"comma-separated subset of {','.join(CONTROLLERS)} (default: all)")
    r.add_argument("--duration", type=_positive_float("duration"), default=5.0, metavar="S",
                   help="simulated time per run [s] (default: 5)")
    r.add_argument("--dt", type=_positive_float("dt"), default=1e-6, metavar="S",
                   help="RK4 step [s] (default: 1e-6)")
    r.add_argument("--window", type=_window, default=None, metavar="T0,T1",
                   help="metric window [s] (default: the last 2 s of the run)")
    r.add_argument("--derivative", type=_derivative, default="simulink", metavar="MODE",
                   help=f"virtual-control derivatives: one of {', '.join(DERIVATIVE_MODES)} "
                        "for all, or NAME=MODE,... per controller (default: simulink)")
    _solver_options(r)
    r.add_argument("--initial", choices=INITIAL_MODES, default="rest",
                   help="plant at rest on the reference, or on the reference trajectory "
                        "(default: rest)")
    r.add_argument("--log-rate", type=_positive_float("log-rate"), default=1000.0,
                   metavar="HZ", help="logging rate [Hz]; sets the sample count (default: 1000)")
    r.add_argument("--format", choices=FORMATS, default="npz",
                   help="file format of each run's saved result (default: npz)")
    r.add_argument("--sensitivity", nargs="?", const="full", default="quick",
                   choices=("none", "quick", "full"),
                   help="sensitivity study to run and report: none, quick (default) or full "
                        "(adds dt = 1e-7 and a 10 kHz log; not with --experiment, whose "
                        "section has one level); the bare flag means full")
    r.add_argument("--experiment", action="store_true",
                   help="the experimental study instead (Tables 4-5 analogue on a simulated "
                        "bench: two-chamber plant, sensors, 1 ms sampled control)")
    r.add_argument("--seeds", type=int, default=16, metavar="N",
                   help="--experiment: noise seeds per controller (default: 16; the "
                        "sensitivity rows use half as many)")
    r.add_argument("--no-converged", action="store_true", help=NO_CONVERGED_HELP)
    r.add_argument("--no-figures", action="store_true", help="skip the figures")
    r.add_argument("--overwrite", action="store_true",
                   help="replace the previous ehss run in --out (only its files are removed)")
    r.add_argument("--resume", action="store_true",
                   help="continue an unfinished run of the same options in --out, keeping "
                        "the controller runs and sensitivity rows it finished")
    add_verbosity(r)
    r.set_defaults(func=cmd_reproduce)

    for name, helptext, func in (
        ("simulate", "run one scenario from a TOML file", cmd_simulate),
        ("compare", "run several controllers ([[controllers]]) on one scenario", cmd_compare),
    ):
        s = sub.add_parser(name, help=helptext, description=helptext + ". Numbers are SI; "
                           "strings with units ('1 us', '8 MPa', '30 L/min') are converted. "
                           "See examples/README.md.")
        s.add_argument("config", type=Path, metavar="CONFIG.toml", help="scenario file")
        s.add_argument("--out", type=Path, default=None, metavar="DIR",
                       help="output directory (default: out/<config name>)")
        s.add_argument("--format", choices=FORMATS, default="npz",
                       help="result file format (default: npz)")
        s.add_argument("--duration", type=_positive_float("duration"), default=None,
                       metavar="S", help="override sim.duration [s]")
        s.add_argument("--dt", type=_positive_float("dt"), default=None, metavar="S",
                       help="override sim.dt [s]")
        s.add_argument("--window", type=_window, default=None, metavar="T0,T1",
                       help="metric window [s] (default: [metrics] window, else the whole run)")
        _solver_options(s, default=None)
        s.add_argument("--no-figures", action="store_true", help="skip the figures")
        s.add_argument("--overwrite", action="store_true",
                       help="replace the previous ehss run in --out (only its files are removed)")
        s.add_argument("--resume", action="store_true",
                       help="continue an unfinished run of the same scenario in --out, "
                            "keeping the runs it finished")
        add_dev(s)
        add_verbosity(s)
        s.set_defaults(func=func)
    e = sub.add_parser("explain", help="print the compiled dispatch a scenario file runs",
                       description="Print the Python source of the dispatch from the compiled "
                       "loop to the laws the scenario (or each [[controllers]] entry) runs, as "
                       "ehss.simulation.explain gives it.")
    e.add_argument("config", type=Path, metavar="CONFIG.toml", help="scenario file")
    e.set_defaults(func=cmd_explain)
    from ehss.cli import host, rt, study

    study.register(sub)  # ehss study, ehss study merge
    rt.register(sub)  # ehss rt run|check|monitor, ehss bench serve
    host.register(sub)  # ehss host: the page for a target's host link
    tools.register(sub)  # validate, cache; --json, --seed, --threads (ehss.cli.tools)
    return p


# ----------------------------------------------------------------------------- commands
#: Options of ``reproduce`` that the experimental study does not use: refused with
#: ``--experiment`` rather than silently ignored (the bench runs at its own fixed step and
#: T_s = 1 ms, logs every sample, and writes its own tables and figures).
EXPERIMENT_REFUSES = {
    "dt": "the bench plant integrates at its own step (dt = 1e-4 s, control at T_s = 1 ms); "
          "change it from Python: experiment_setup(name, sim=SimSettings(...))",
    "derivative": "the bench laws use analytic derivatives of the measured signals; change it "
                  "from Python: experiment_setup(name, derivative=...)",
    "initial": "the bench starts at rest on the reference",
    "log_rate": "the bench logs every 1 ms control sample",
    "format": "the experiment writes results.json and tables, not result files",
    "method": "the bench's rows run their plant by RK4 at dt between the samples; their "
              "converged rows (the plant by Radau at rtol 1e-9) come beside them unless "
              "--no-converged",
    "rtol": "the bench's converged rows run at the converged rows' rtol (1e-9); change it "
            "from Python: bench_study.converged_rows(..., rtol=...)",
}


def _given(args: argparse.Namespace) -> set[str]:
    """The options the command line gave explicitly (not defaults), by destination."""
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    cmd = sub.choices[args.command]
    saved = [(a, a.default) for a in cmd._actions]
    try:
        for a, _ in saved:
            a.default = argparse.SUPPRESS
        ns = parser.parse_args(args.argv)
    finally:
        for a, d in saved:
            a.default = d
    return set(vars(ns)) - {"command", "func"}


def cmd_experiment(args: argparse.Namespace) -> int:
    import time

    from ehss.paper.bench_report import table_text
    from ehss.paper.bench_study import run_experiment_study

    for dest in sorted(_given(args) & set(EXPERIMENT_REFUSES)):
        raise ConfigError(f"--{dest.replace('_', '-')} does not apply with --experiment: "
                          f"{EXPERIMENT_REFUSES[dest]}", path=dest)
    if args.sensitivity == "full":
        raise ConfigError("--sensitivity full does not apply with --experiment: the bench "
                          "study has one sensitivity section (quick, the default, or none)",
                          path="sensitivity")
    say = _Progress(args.quiet)
    out = args.out if args.out != Path("results/paper") else Path("results/experiment")
    window = args.window if args.window is not None else (0.5, None)
    if args.seeds < 1:
        _error(f"--seeds must be at least 1, got {args.seeds}")
        return EXIT_USAGE
    window = _experiment_window(window, args.duration, explicit=args.window is not None)
    txn = open_run(args, out, {"controllers": list(args.controllers), "duration": args.duration,
                            "window": list(window), "seeds": args.seeds,
                            "seed": getattr(args, "seed", None) or 0,
                            "sensitivity": args.sensitivity != "none",
                            "converged": not args.no_converged})
    if _already_complete(txn, out):
        return EXIT_OK
    say(f"simulated bench: {', '.join(args.controllers)} for {args.duration} s at T_s = 1 ms, "
        f"{args.seeds} noise seeds")
    t0 = time.perf_counter()
    data = run_experiment_study(out, controllers=args.controllers, duration=args.duration,
                                window=window, figures=not args.no_figures, seeds=args.seeds,
                                seed=getattr(args, "seed", None) or 0,
                                sensitivity=args.sensitivity != "none",
                                sensitivity_seeds=max(1, args.seeds // 2),
                                converged=not args.no_converged)
    txn.commit()
    print(table_text(data), end="")
    print(f"wrote {out} in {time.perf_counter() - t0:.1f} s (report: {out / 'report.html'})")
    failed = [n for n in args.controllers if data[n]["metrics"]["status"] != "ok"]
    for name in failed:
        _error(f"{name} did not finish: {data[name]['metrics']['status']}")
    return EXIT_RUN_FAILED if failed else EXIT_OK


#: The bench's control period [s] (the experiment logs every sample).
_BENCH_TS = 1e-3


def _experiment_window(window, duration: float, explicit: bool):
    """The experiment's metric window for a run of ``duration`` s, checked before anything is
    written: a --window outside the run, or one holding fewer than the 3 samples the metrics
    need, is refused (exit 2); the default window (from 0.5 s, past the start-up transient)
    falls back to the whole run, with a warning, when --duration is shorter than that."""
    w0, w1 = window
    end = duration if w1 is None else min(w1, duration)
    if w0 >= duration:
        if explicit:
            raise ConfigError(f"--window {w0:g},{w1:g} starts after the run's end "
                              f"(--duration {duration:g} s): choose a window inside the run",
                              path="window")
        warn(f"the default metric window starts at {w0:g} s, after the run's end "
             f"(--duration {duration:g} s): scoring the whole run")
        w0, window = 0.0, (0.0, w1)
    if (end - w0) / _BENCH_TS + 1 < 3:
        raise ConfigError(f"the metric window [{w0:g}, {end:g}] s holds fewer than the 3 "
                          f"control samples (one every {_BENCH_TS * 1e3:g} ms) the metrics "
                          "need: lengthen --duration or widen --window", path="window")
    return window


def cmd_reproduce(args: argparse.Namespace) -> int:
    from ehss.paper.reproduce import reproduce
    from ehss.paper.reproduction_outputs import format_tables
    from ehss.paper.settings import ReproduceSettings

    if args.experiment:
        return cmd_experiment(args)
    if "seeds" in _given(args):
        raise ConfigError("--seeds applies with --experiment only: the simulation study has "
                          "no measurement noise (its disturbances are the paper's signals)",
                          path="seeds")

    settings = ReproduceSettings(
        controllers=args.controllers, duration=args.duration, dt=args.dt, window=args.window,
        derivative=args.derivative, initial=args.initial, log_rate=args.log_rate,
        result_format=args.format, method=args.method, rtol=args.rtol,
        converged=not args.no_converged,
    )
    say = _Progress(args.quiet)
    command = "ehss " + " ".join(shlex.quote(a) for a in args.argv)
    txn = open_run(args, args.out, {"settings": repr(settings), "sensitivity": args.sensitivity})
    if _already_complete(txn, args.out):
        return EXIT_OK
    say(f"virtual-control derivatives: {args.derivative} (--derivative; the Python "
        "paper_setup() defaults to 'analytic': pass derivative='simulink' there for these "
        "numbers)")
    rep = reproduce(settings, args.out, sensitivity=args.sensitivity,
                    figures=not args.no_figures, progress=say, command=command, txn=txn)
    txn.commit()
    print(format_tables(rep), end="")
    st = rep.sensitivity
    if st is not None:
        from ehss.paper.unstated_choices import conclusions

        verdict = conclusions(st).get("verdict per row", [])
        if verdict:
            print("Sensitivity (details in report.md):")
            for line in verdict:
                print("  - " + line)
            print()
    print(f"wrote {len(rep.files)} files into {args.out} in {rep.wall_s:.1f} s "
          f"(report: {args.out / 'report.html'})")
    if rep.failed:
        for name in rep.failed:
            _error(f"{name} did not finish: {rep.runs[name].error}")
        return EXIT_RUN_FAILED
    return EXIT_OK


def _already_complete(txn, out: Path) -> bool:
    """--resume of a folder that holds the complete run of these options: say so."""
    if txn.complete:
        print(f"nothing to resume: {out} holds the complete run of these options "
              "(manifest verified)")
    return txn.complete


class _Terminated(KeyboardInterrupt):
    """SIGTERM, raised like Ctrl-C so that a run stops the same way (exit 143)."""

    signal_number = 15


def _on_sigterm(signum, frame):
    raise _Terminated()


def _result_path(out: Path, label: str, fmt: str, single: bool) -> Path:
    return out / f"{'result' if single else 'runs/' + label}.{fmt}"


def _run_all(scenarios: dict, say, txn=None, out: Path | None = None, fmt: str = "npz") -> dict:
    """Run each scenario: label -> (scenario, result or None, error text or None, wall [s],
    saved result file or None). Each result is saved into ``out`` as soon as it exists, before
    anything scores it; a run whose file a resumed ``txn`` finished is loaded, not run again.
    An interrupt stops the run in progress (its partial result is kept, status
    'interrupted') and skips the rest; ``_run_all.interrupted`` holds the signal number."""
    from ehss.errors import RunInterrupted, SimulationError
    from ehss.simulation import simulate
    from ehss.simulation.result import load_result
    from ehss.simulation.result_io import csv_sidecar

    runs = {}
    _run_all.interrupted = 0
    n = len(scenarios)
    for i, (label, sc) in enumerate(scenarios.items(), 1):
        if _run_all.interrupted:
            break
        for what, (want, got) in sc.sim.adjustments().items():
            warn(f"{label}: {what.replace('_', ' ')} {want:.9g} s is not a whole number of "
                  f"steps dt = {sc.sim.dt:g} s; simulating {got:.9g} s (stored in the result)")
        path = None if out is None else _result_path(out, label, fmt, n == 1)
        if path is not None and txn is not None and txn.finished(path) and (
                path.suffix != ".csv" or txn.finished(csv_sidecar(path))):
            res = load_result(path)
            if res.status != "interrupted":  # an interrupted run is run again
                err = None if res.status == "ok" else (res.message or res.status)
                runs[label] = (sc, res, err, float(res.stats.get("wall_time_s", 0.0)), path)
                say(f"[{i}/{n}] {label}: kept from the unfinished run ({path.name})")
                continue
        say(f"[{i}/{n}] {label}: simulating {sc.sim.duration:g} s at dt = {sc.sim.dt:g} s ...")
        t0 = time.perf_counter()
        try:
            res, err = simulate(sc), None
        except SimulationError as exc:
            res, err = exc.result, str(exc)
        except RunInterrupted as exc:
            res, err = exc.result, str(exc)
            _run_all.interrupted = exc.signal_number
        except ParameterError as exc:
            res, err = None, str(exc)
        wall = time.perf_counter() - t0
        saved = None
        if res is not None and path is not None:
            saved = res.save(path)  # before anything scores or plots it
        runs[label] = (sc, res, err, wall, saved)
        say(f"[{i}/{n}] {label}: {'ok' if err is None else 'FAILED'} in {wall:.2f} s")
    return runs


def _metrics_entry(sc, res, err, wall, window) -> dict:
    from ehss.metrics import METRIC_KEYS, window_metrics
    from ehss.reports.tables import json_num

    w = fit_window(window, sc)
    try:
        m = None if res is None else window_metrics(res.t, res["y"], res["y_d"], w,
                                                    kb=sc.controller.kb)
    except (ArithmeticError, ValueError) as exc:  # a metric that cannot be computed: null
        warn(f"metrics of this run could not be computed ({type(exc).__name__}: {exc}); "
              "they are null, the result is saved")
        m = None
    steps = res.stats.get("kb_violation_steps") if res is not None else None
    return {
        "metrics": {k: (json_num(m[k]) if m else None) for k in METRIC_KEYS},
        "extra_metrics": ({k: json_num(v) for k, v in m.items() if k not in METRIC_KEYS}
                          if m else {}),
        "window_s": list(w),
        # unknown (not "yes") for a run too short to score
        "kb_held_whole_run": (None if res is None or m is None else
                              bool(res.status == "ok" and err is None and steps == 0)),
        "status": "not_started" if res is None else res.status,
        "message": err or "",
        "wall_time_s": round(wall, 4),
    }


def _print_metrics(entries: dict) -> None:
    from ehss.metrics import METRIC_KEYS, METRIC_LABELS
    from ehss.reports.tables import fmt, text_table

    rows = [["metric"] + list(entries)]
    for k in METRIC_KEYS:
        rows.append([METRIC_LABELS[k]] + [fmt(e["metrics"][k], k) for e in entries.values()])
    rows.append(["|z1| < k_b whole run"] + [fmt(e["kb_held_whole_run"])
                                            for e in entries.values()])
    rows.append(["status"] + [e["status"] for e in entries.values()])
    for line in text_table(rows):
        print(line)


def _write_outputs(runs: dict, window, out: Path, figures: bool, say) -> list[Path]:
    from ehss._version import __version__ as version
    from ehss.reports.tables import write_json

    out.mkdir(parents=True, exist_ok=True)
    files: list[Path] = []
    entries = {}
    single = len(runs) == 1
    for label, (sc, res, err, wall, saved) in runs.items():
        if saved is not None:  # saved by _run_all, before anything scores or plots it
            files.append(saved)
            if saved.suffix == ".csv":  # and its metadata sidecar
                from ehss.simulation.result_io import csv_sidecar

                files.append(csv_sidecar(saved))
        fit_window(window, sc, say)
        entries[label] = _metrics_entry(sc, res, err, wall, window)
        entries[label]["scenario"] = sc.to_dict()
        if saved is not None:
            entries[label]["result_file"] = saved.name
    doc = ({"version": version, **next(iter(entries.values()))} if single
           else {"version": version, "runs": entries})
    files.append(write_json(out / "metrics.json", doc))
    if not single:
        files += _write_compare_tables(entries, out)
    if figures:
        say("drawing figures ...")
        files += _figures(runs, window, out, single)
    _print_metrics(entries)
    return files


def _write_compare_tables(entries: dict, out: Path) -> list[Path]:
    from ehss.metrics import ERROR_STATISTICS_KEYS, FIT_KEYS
    from ehss.reports.tables import write_csv

    paths = []
    for fname, keys in (("table2.csv", FIT_KEYS + ("kb_violations",)),
                        ("table3.csv", ERROR_STATISTICS_KEYS)):
        header = ["label", *keys, "n", "window_start_s", "window_end_s", "kb_held_whole_run",
                  "status"]
        rows = [[label, *(e["metrics"][k] for k in keys), e["extra_metrics"].get("n"),
                 e["window_s"][0], e["window_s"][1], e["kb_held_whole_run"], e["status"]]
                for label, e in entries.items()]
        paths.append(write_csv(out / fname, header, rows))
    return paths


def _figures(runs: dict, window, out: Path, single: bool) -> list[Path]:
    from ehss.reports.figures import figure_comparison, figure_estimates, figure_tracking
    from ehss.reports.plots import save_figure

    files: list[Path] = []
    ok = {label: res for label, (sc, res, err, wall, saved) in runs.items()
          if res is not None and len(res) >= 2}
    for label, res in ok.items():
        sc = runs[label][0]
        stem = "tracking" if single else f"tracking_{label}"
        w = fit_window(window, sc)
        files += save_figure(figure_tracking(res, label or "run", w), out / stem,
                             ("png", "svg"))
        if sc.observer is not None:
            stem = "estimates" if single else f"estimates_{label}"
            files += save_figure(figure_estimates(res, label or "run"), out / stem,
                                 ("png", "svg"))
    if len(ok) > 1:
        files += save_figure(figure_comparison(ok, window), out / "tracking-errors",
                             ("png", "svg"))
    return files


def _overrides(args) -> dict:
    return {"duration": args.duration, "dt": args.dt, "seed": getattr(args, "seed", None),
            "method": args.method, "rtol": args.rtol}


def cmd_simulate(args: argparse.Namespace) -> int:
    with dev_scope(args):  # --dev: plug-in laws linked by address (ehss.dev_laws)
        return _simulate(args)


def _simulate(args: argparse.Namespace) -> int:
    from ehss.cli.config import load_scenario

    cfg = load_scenario(args.config, _overrides(args))
    say = _Progress(args.quiet)
    sc = cfg.scenario
    label = sc.name or args.config.stem
    out = args.out or Path("out") / args.config.stem
    precheck({label: sc}, args.window or cfg.window)
    txn = open_run(args, out, {"scenario": sc.to_dict(), "format": args.format})
    if _already_complete(txn, out):
        return EXIT_OK
    runs = _run_all({label: sc}, say, txn, out, args.format)
    files = _write_outputs(runs, args.window or cfg.window, out, _figures_wanted(args), say)
    _finish(txn, out)
    print(f"wrote {len(files)} files into {out}")
    err = runs[label][2]
    if err is not None:
        _error(f"{label} did not finish: {err}")
        return _interrupted_code() or EXIT_RUN_FAILED
    return EXIT_OK


def cmd_explain(args: argparse.Namespace) -> int:
    from ehss.cli.config import load_compare, load_scenario, load_toml
    from ehss.simulation import explain

    if "controllers" in load_toml(args.config):
        scenarios = load_compare(args.config).scenarios
    else:
        cfg = load_scenario(args.config)
        scenarios = {cfg.scenario.name or args.config.stem: cfg.scenario}
    for i, (label, sc) in enumerate(scenarios.items()):
        print(("\n" if i else "") + f"# --- {label}")
        print(explain(sc), end="")
    return EXIT_OK


def _finish(txn, out: Path) -> None:
    """Commit the folder (its manifest), unless the last _run_all was interrupted: then its
    outputs stay as written (the partial result, metrics.json) but the journal is kept, so the
    folder is visibly incomplete (``verify_output`` refuses it) and ``--resume`` runs the
    interrupted run and the skipped ones (a manifest would claim the whole run is there)."""
    if not getattr(_run_all, "interrupted", 0):
        txn.commit()
        return
    txn.close()
    warn(f"interrupted: {out} is incomplete (no manifest); --resume continues the run, "
          "--overwrite replaces it")


def _figures_wanted(args) -> bool:
    """Figures, unless --no-figures or the run was interrupted: then the partial result and
    metrics.json are written at once (drawing would keep a Ctrl-C waiting about a second for
    matplotlib) and ``--resume`` draws them with the finished run."""
    if args.no_figures:
        return False
    if getattr(_run_all, "interrupted", 0):
        warn("interrupted: figures skipped (--resume draws them when the run finishes)")
        return False
    return True


def _interrupted_code() -> int:
    """130 (SIGINT) or 143 (SIGTERM) when the last _run_all was interrupted, else 0."""
    sig = getattr(_run_all, "interrupted", 0)
    return 0 if not sig else (EXIT_TERMINATED if sig == 15 else EXIT_INTERRUPTED)


def cmd_compare(args: argparse.Namespace) -> int:
    with dev_scope(args):  # --dev: plug-in laws linked by address (ehss.dev_laws)
        return _compare(args)


def _compare(args: argparse.Namespace) -> int:
    from ehss.cli.config import load_compare

    cfg = load_compare(args.config, _overrides(args))
    say = _Progress(args.quiet)
    out = args.out or Path("out") / args.config.stem
    precheck(cfg.scenarios, args.window or cfg.window)
    txn = open_run(args, out, {"scenarios": {k: v.to_dict() for k, v in cfg.scenarios.items()},
                            "format": args.format})
    if _already_complete(txn, out):
        return EXIT_OK
    from ehss.simulation.family import loops_for

    with loops_for(cfg.scenarios.values()):  # several built-in pairs: one shared loop
        runs = _run_all(cfg.scenarios, say, txn, out, args.format)
    files = _write_outputs(runs, args.window or cfg.window, out, _figures_wanted(args), say)
    _finish(txn, out)
    print(f"wrote {len(files)} files into {out}")
    failed = [label for label, (_, _, err, _, _) in runs.items() if err is not None]
    for label in failed:
        _error(f"{label} did not finish: {runs[label][2]}")
    return _interrupted_code() or (EXIT_RUN_FAILED if failed else EXIT_OK)


# ----------------------------------------------------------------------------- entry point
def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``ehss`` command; returns the exit code (see the module docstring).

    Called as the command itself (``argv`` None), an interrupted run exits as soon as its
    outputs are written: the interpreter's own shutdown (numba's compiled code, the batch
    threads of a study's dropped chunk) would keep a Ctrl-C waiting for up to a second."""
    code = _main(argv)
    if argv is None and code in (EXIT_INTERRUPTED, EXIT_TERMINATED):
        import os

        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
        os._exit(code)
    return code


def _cache_dir() -> str:
    from ehss.core import cache as _cache

    try:
        return str(_cache.current_dir())
    except OSError as exc:  # pragma: no cover - an unreadable cache is said, not raised
        return f"unavailable ({exc})"


def _main(argv: Sequence[str] | None) -> int:
    from ehss.cli.study import study_argv

    argv = study_argv(list(sys.argv[1:] if argv is None else argv))
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version, usage errors
        return int(exc.code or 0) if isinstance(exc.code, int | None) else EXIT_USAGE
    if args.command is None:
        parser.print_help()
        return EXIT_USAGE
    args.argv = argv
    import signal
    import threading

    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    import logging

    from ehss.cli.tools import log_to_stderr

    # a command shows logger 'ehss' on stderr for its own duration only: called from Python
    # (a notebook, a test), it leaves the logger's level and handlers as it found them
    log = logging.getLogger("ehss")
    saved_level, saved_handlers = log.level, list(log.handlers)
    verbose = getattr(args, "verbose", False)
    if verbose:  # -v: the debug records of logger 'ehss' on stderr, from this one on
        import platform

        log_to_stderr(True, verbose=True)
        logging.getLogger("ehss.cli").debug(
            "debug: ehss %s, Python %s, numba cache %s; command: ehss %s", __version__,
            platform.python_version(), _cache_dir(), " ".join(shlex.quote(a) for a in argv))
    try:
        if getattr(args, "quiet", False) and not getattr(args, "json", False):
            from ehss.cli.common import chatter

            with chatter(args):  # -q: nothing on stdout; errors still reach stderr
                return args.func(args)
        return args.func(args)
    except (ConfigError, ParameterError, IntegrityError) as exc:
        where = getattr(args, "config", None)
        for err in getattr(exc, "errors", [exc]):  # every error of a file, one line each
            _error(f"{where}: {err}" if where is not None and str(where) not in str(err)
                   else err)
        return EXIT_USAGE
    except EhssError as exc:
        _error(exc)
        return EXIT_RUN_FAILED
    except BrokenPipeError:  # stdout closed early (ehss ... | head): stop quietly
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK
    except OSError as exc:
        _error(f"{exc.filename or ''}: {exc.strerror or exc}")
        return EXIT_RUN_FAILED
    except KeyboardInterrupt as exc:
        _error("interrupted")
        return EXIT_TERMINATED if getattr(exc, "signal_number", 2) == 15 else EXIT_INTERRUPTED
    except Exception as exc:  # a bug or an unforeseen failure: no traceback reaches the user
        report = save_report(exc, argv)
        where = (f"the traceback is saved in {report}" if report is not None
                 else "no report could be saved")
        _error(f"internal error: {type(exc).__name__}: {one_line(exc)[:300]} ({where}; "
               "please report it with that file)")
        return EXIT_INTERNAL
    finally:
        log_to_stderr(False)
        log.setLevel(saved_level)
        for h in saved_handlers:
            if h not in log.handlers:
                log.addHandler(h)
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
