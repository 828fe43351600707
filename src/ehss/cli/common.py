"""What the commands of ``ehss`` share: one-line messages on stderr, the run folder a command
writes into (:func:`open_run`), and what is refused before anything runs (:func:`precheck`)."""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import shlex
import sys
from pathlib import Path

from ehss.errors import ConfigError, ParameterError

__all__ = ["NO_CONVERGED_HELP", "SHARED_OPTIONS", "add_dev", "add_verbosity", "answer",
           "chatter", "dev_scope",
           "fit_window", "one_line", "open_run", "precheck", "warn"]

#: The options every command that runs something takes, with one meaning each (issue 24,
#: "One CLI grammar"; the table is tested by ``tests/test_cli_grammar.py``):
SHARED_OPTIONS = {
    "--out DIR": "the folder the command writes its files into (a transaction: manifest last)",
    "--json": "one JSON document on stdout (the command's main output file, or its answer); "
              "tables and progress go to stderr",
    "--seed N": "the seed of the run's random parts (sensor noise, a study's draws), "
                "recorded in the output's configuration",
    "--duration S": "the simulated (or measured) time of each run [s]",
    "-q, --quiet": "nothing on stdout or stderr but errors (with --json: the document only)",
    "-v, --verbose": "also the debug messages of logger 'ehss' on stderr",
}


#: ``reproduce --no-converged``, one meaning for the simulation study and ``--experiment``:
#: each row of the study is also run with its continuous parts converged by the stiff
#: integrator (Radau IIA, :mod:`ehss.simulation.radau`) and reported beside it with the
#: difference; the flag skips those runs.
NO_CONVERGED_HELP = (
    "skip the converged rows: each row again by the stiff integrator (Radau IIA at rtol "
    "1e-9), reported beside it with the difference. Tables 2-3: the continuous-time closed "
    "loop; --experiment: the bench's plant between the samples, the same sampled controller "
    "and sensor noise")


def add_dev(parser) -> None:
    """``--dev``: the development mode of plug-in laws (:func:`ehss.dev_laws`)."""
    parser.add_argument("--dev", action="store_true",
                        help="development mode for plug-in laws: the loop calls them through "
                             "their compiled address, so an edit of a law recompiles the law "
                             "alone (about a second) instead of the whole loop; a little slower "
                             "per step, the same results (EHSS_DEV_LAWS=1 does the same)")


def dev_scope(args: argparse.Namespace):
    """The scope a command runs in: :func:`ehss.dev_laws` with ``--dev``, else nothing."""
    if getattr(args, "dev", False):
        from ehss.simulation.law_pointer import dev_laws

        return dev_laws()
    return contextlib.nullcontext()


def add_verbosity(parser, quiet: str = "nothing on stdout or stderr but errors") -> None:
    """Add ``-q/--quiet`` and ``-v/--verbose`` (mutually exclusive) to ``parser``, with the
    meanings of :data:`SHARED_OPTIONS`."""
    g = parser.add_mutually_exclusive_group()
    g.add_argument("-q", "--quiet", action="store_true", help=quiet)
    g.add_argument("-v", "--verbose", action="store_true",
                   help="also the debug messages of logger 'ehss' on stderr")


#: The stdout each :func:`chatter` block found (the outermost first): where :func:`answer`
#: writes.
_STDOUT: list = []


def answer(text: str) -> None:
    """Print ``text`` on the command's own stdout even inside :func:`chatter` (with ``-q``
    too): a line a caller must read to go on, such as the port a target's host link opened
    (``host link on 127.0.0.1:PORT``)."""
    print(text, file=_STDOUT[0] if _STDOUT else sys.stdout, flush=True)


@contextlib.contextmanager
def chatter(args: argparse.Namespace):
    """Where a command's human-readable output (tables, "wrote ..." lines) goes while the
    block runs: stdout normally, stderr with ``--json`` (stdout then holds the document
    alone), nowhere with ``-q`` (errors still reach stderr). ``sys.stdout`` is the process's:
    a command run from another thread (``main`` called in a thread, beside other work) keeps
    its output on stdout rather than silencing every thread's."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _STDOUT.append(sys.stdout)
    try:
        if getattr(args, "quiet", False):
            with open(os.devnull, "w", encoding="utf-8") as sink, \
                    contextlib.redirect_stdout(sink):
                yield
        elif getattr(args, "json", False):
            with contextlib.redirect_stdout(sys.stderr):
                yield
        else:
            yield
    finally:
        _STDOUT.pop()


class DeprecatedAlias(argparse.Action):
    """An old spelling of an option (``rt check --seconds``): stored where the new one is
    (``dest``), with a warning on stderr naming the new spelling."""

    def __init__(self, option_strings, dest, new: str = "", **kw):
        self.new = new
        super().__init__(option_strings, dest, **kw)

    def __call__(self, parser, namespace, values, option_string=None):
        warn(f"{option_string} is deprecated: use {self.new} (the same meaning)")
        setattr(namespace, self.dest, values)


def one_line(text: str) -> str:
    return " ".join(str(text).split())


def warn(message: str) -> None:
    print(f"ehss: warning: {one_line(message)}", file=sys.stderr)


def open_run(args: argparse.Namespace, out: Path, config=None):
    """Open ``out`` as one run's folder (:mod:`ehss.outputs`): refused when it holds another
    run (unless --overwrite) or files ehss did not write; journal until the manifest."""
    from ehss.outputs import open_output

    command = "ehss " + " ".join(shlex.quote(a) for a in args.argv)
    txn = open_output(out, command=command, config=config,
                      overwrite=getattr(args, "overwrite", False),
                      resume=getattr(args, "resume", False))
    if txn.resumed and not txn.complete:
        warn(f"resuming the unfinished run in {out}: keeping {len(txn.kept)} finished "
             "file(s)")
    return txn


def precheck(scenarios: dict, window=None) -> None:
    """What can be refused before anything runs (exit 2, nothing written): a barrier law
    starting at |z1(0)| >= k_b, a log larger than the limit, a run estimated to take longer
    than the limit, a plug-in law numba cannot compile (compiled here, before the folder is
    opened; the run reuses it), a metric window (``window``, else the whole run) that would
    hold fewer than the 3 logged samples scoring needs (the output folder is checked by
    :func:`open_run`)."""
    from ehss.simulation.simulator import (
        check_compiles,
        check_initial_constraint,
        check_log_size,
        check_run_time,
    )

    for label, sc in scenarios.items():
        try:
            check_initial_constraint(sc, sc.initial_state())
            check_log_size(sc)
            check_run_time(sc)
        except ParameterError as exc:
            raise ParameterError(f"{label}: {exc}", field=exc.field, value=exc.value) from None
        _check_scored_samples(label, sc, window)
    for label, sc in scenarios.items():  # a plug-in's law compiles before anything is written
        try:
            check_compiles(sc)
        except ConfigError as exc:
            raise ConfigError(f"{label}: {exc}", path=exc.path) from None


def _check_scored_samples(label: str, sc, window) -> None:
    """Refuse (exit 2) a run whose metric window, as :func:`fit_window` makes it, holds fewer
    than 2 of the planned log rows (t0 + i every dt, and the last step): a window outside the
    run or between two samples, which exited 0 with every metric blank and no word why; warn
    before running when it holds 2 (metrics need 3: they will be blank, "|z1| < k_b" unknown).
    Counted half a step generously at both edges, so a window is never refused for less than
    it holds."""
    sim = sc.sim
    w0, w1 = fit_window(window, sc)
    every, n, dt = sim.log_every, sim.steps, sim.dt
    lo = max(0, math.ceil((w0 - sim.t0 - 0.5 * dt) / (every * dt)))
    hi = min(n // every, math.floor((w1 - sim.t0 + 0.5 * dt) / (every * dt)))
    count = max(0, hi - lo + 1)
    t_end = sim.t0 + n * dt
    if n % every and w0 - 0.5 * dt <= t_end <= w1 + 0.5 * dt:
        count += 1  # the last step is always logged
    what = (f"{label}: the metric window [{w0:g}, {w1:g}] s would hold {count} logged "
            f"sample(s) (one every {every * dt:g} s from {sim.t0:g} s to {t_end:g} s)")
    if count < 2:
        raise ConfigError(f"{what}; scoring needs at least 2 (3 for the metrics): widen the "
                          "window, lengthen the run or raise log_rate", path="metrics.window")
    if count < 3:
        warn(f"{what}: too few for the metrics (3 needed), which will be blank")


def fit_window(window, sc, say=None):
    """The metric window for a run of ``sc``: the whole run when none is given; one that
    starts after the run ends (a shortened --duration) falls back to the whole run."""
    t0, t1 = sc.sim.t0, sc.sim.t0 + sc.sim.duration
    if window is None:
        return (t0, t1)
    if window[0] >= t1:
        if say is not None:
            say(f"metric window {window[0]:g}-{window[1]:g} s lies after the run's end "
                f"({t1:g} s): scoring the whole run")
        return (t0, t1)
    return (window[0], min(window[1], t1))


def port_number(text: str) -> int:
    """argparse type: a TCP/UDP port number (0..65535)."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"port must be an integer, got {text!r}") from None
    if not 0 <= v <= 65535:
        raise argparse.ArgumentTypeError(f"port must be in 0..65535, got {v}")
    return v


def positive_seconds(text: str) -> float:
    """argparse type: a finite number > 0 (seconds, or a rate in Hz)."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds, got {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"expected seconds > 0, got {text!r}")
    return v
