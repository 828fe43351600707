"""Run a :class:`~ehss.simulation.scenario.Scenario` through the compiled kernel and wrap the
output in a :class:`~ehss.simulation.result.Result`."""

from __future__ import annotations

import contextlib
import contextvars
import os
import time
from pathlib import Path

import numpy as np

from ehss._version import __version__
from ehss.constraint import at_barrier_array
from ehss.core import layout as L
from ehss.core.notice import compiling
from ehss.errors import (
    ConfigError,
    ConstraintViolationError,
    DivergenceError,
    ParameterError,
    RunInterrupted,
)
from ehss.observers.base import EST
from ehss.simulation.family import kernels_for
from ehss.simulation.kernel import workspace
from ehss.simulation.law_pointer import resolve as resolve_link
from ehss.simulation.result import Result
from ehss.simulation.scenario import Scenario

_STATE_NAMES = ("x1", "x2", "x3") + EST.names


def check_initial_constraint(scenario: Scenario, X0: np.ndarray) -> None:
    """Refuse to start a barrier law at |z_1(0)| >= k_b (the BLF (33) is undefined there)."""
    c = scenario.controller
    if not c.barrier:
        return
    yd0 = float(scenario.reference(scenario.sim.t0))
    x10 = float(X0[L.X_X1])
    z10 = x10 - yd0
    if at_barrier_array(z10, c.kb):
        raise ParameterError(
            f"|z1(0)| = |x1(0) - y_d(0)| = |{x10!r} - {yd0!r}| = {abs(z10)!r} m is not "
            f"below k_b = {c.kb!r} m: the barrier law (31) is undefined there. Start closer to "
            f"the reference (initial.x1) or enlarge kb.",
            field="initial.x1", value=float(X0[L.X_X1]),
        )


def log_to_signals(log: np.ndarray, scenario: Scenario) -> tuple[dict, dict]:
    """(signals, units) of a kernel log of ``scenario`` (:meth:`Scenario.log_columns`)."""
    sig = {}
    units = {}
    for name, unit, col in scenario.log_columns():
        sig[name] = np.ascontiguousarray(log[:, col])
        units[name] = unit
    sig["y"] = sig["x1"].copy()
    sig["z1"] = sig["x1"] - sig["y_d"]
    units["y"] = units["z1"] = "m"
    return sig, units


#: Result.status of each kernel status code.
STATUS_NAMES = {
    L.ST_OK: "ok",
    L.ST_NONFINITE: "diverged",
    L.ST_LIMIT: "diverged",
    L.ST_BARRIER: "constraint_violated",
    L.ST_INTERRUPTED: "interrupted",
    L.ST_STEPSIZE: "diverged",
}


def failure_message(scenario: Scenario, X: np.ndarray, stats: np.ndarray,
                    t_fail: float | None = None) -> str:
    """When and why a run stopped, with the state then (simulate() and the batch runner);
    ``t_fail`` where the run's time is not a whole number of steps (method 'radau')."""
    if t_fail is None:
        t_fail = scenario.sim.t0 + stats[L.S_STEP] * scenario.sim.dt
    why = {
        L.ST_NONFINITE: "the state became NaN/Inf",
        L.ST_LIMIT: "a state left its physical limits (plant.limits)",
        L.ST_BARRIER: (
            f"|z1| reached k_b = {scenario.controller.kb!r} m (use "
            "controller.on_violation='record' to continue and record violations)"
        ),
        L.ST_STEPSIZE: (
            "the stiff integrator's step size fell below its floor (10 ulps of t) or it took "
            "sim.max_steps steps; the loop may have a singularity there, or a sliding layer "
            "narrower than the tolerance (see the ToleranceWarning, if one was given: then "
            "tighten rtol)"
        ),
    }[int(stats[L.S_STATUS])]
    return (
        f"run stopped at t = {t_fail:.9g} s: {why}; state x1 = {X[L.X_X1]:.6g} m, "
        f"x2 = {X[L.X_X2]:.6g} m/s, x3 = {X[L.X_X3]:.6g} Pa"
    )


def build_result(scenario, log, stats, wall=None, solver=None) -> Result:
    """The Result of a kernel run; ``solver`` the stiff integrator that ran it
    (:class:`ehss.simulation.radau.RadauRun`), None for the RK4 loop."""
    nlog = int(stats[L.S_NLOG])
    st = STATUS_NAMES[int(stats[L.S_STATUS])]
    dt = scenario.sim.dt
    s = {
        "steps": int(stats[L.S_STEP]),
        "kb_violation_steps": int(stats[L.S_NVIOL]),
        "kb_first_violation": (
            None if stats[L.S_FIRSTVIOL] < 0 else float(stats[L.S_FIRSTVIOL])
        ),
        "kb_violation_time": float(stats[L.S_NVIOL]) * dt,
        "max_abs_z1": float(stats[L.S_MAXZ1]),
        # what the fixed step made of the request (duration/dt and the log interval round)
        "simulated_duration_s": scenario.sim.steps * dt,
        "log_interval_s": scenario.sim.log_every * dt,
    }
    if scenario.bench is not None and scenario.sim.mode == "sampled":
        # readings (x1 or p_L, each counted) that a flagged transmitter (wire break below
        # 3.6 mA, over-range above 21 mA) made the sampler hold at the last good value
        # (kernel.sample_sensors): a held reading is not silent
        s["sensor_readings_held"] = int(stats[L.S_NFAULT])
    if solver is not None:
        from ehss.simulation.radau import RS

        r = solver.rstats
        s["kb_violation_time"] = float(r[RS.viol_time])
        s["kb_violation_steps"] = int(stats[L.S_NVIOL])  # accepted steps ending beyond k_b
        s["simulated_duration_s"] = float(r[RS.t_stop]) - scenario.sim.t0
        s.update(solver.stats())
    if wall is not None:
        s["wall_time_s"] = wall
        s["ns_per_step"] = wall / max(1, s["steps"]) * 1e9
    cfg = scenario.to_dict()
    signals, units = log_to_signals(log[:nlog], scenario)
    return Result.from_signals(
        signals, config=cfg, seed=scenario.seed, version=__version__, units=units,
        status=st, stats=s,
    )


#: Default limit on the memory of one run's log [bytes]; ``simulate(max_log_bytes=...)`` or the
#: environment variable ``EHSS_MAX_LOG_BYTES`` raise it.
MAX_LOG_BYTES = 4 * 2**30


def _env_limit(name: str, default: float, what: str, example: str) -> float:
    """The limit the environment variable ``name`` sets (a number > 0, ``inf`` for none),
    else ``default``; a value that is not one is a one-line ParameterError (exit 2)."""
    import math
    import os

    env = os.environ.get(name)
    if env is None or not env.strip():
        return default
    try:
        v = float(env)
    except ValueError:
        v = math.nan
    if not v > 0:  # NaN too
        raise ParameterError(f"{name}={env!r}: expected {what} > 0 (e.g. {name}={example}, "
                             f"or inf for no limit); unset it for the default",
                             field=name, value=env)
    return v


def log_byte_limit(max_log_bytes: float | None = None) -> float:
    """The memory limit [bytes]: ``max_log_bytes``, else ``EHSS_MAX_LOG_BYTES``, else
    :data:`MAX_LOG_BYTES` (a bad variable is a one-line ParameterError)."""
    if max_log_bytes is not None:
        return max_log_bytes
    return _env_limit("EHSS_MAX_LOG_BYTES", MAX_LOG_BYTES, "a number of bytes", "8e9")


def run_seconds_limit(max_run_seconds: float | None = None) -> float:
    """The run-time limit [s]: ``max_run_seconds``, else ``EHSS_MAX_RUN_SECONDS``, else
    :data:`MAX_RUN_SECONDS` (a bad variable is a one-line ParameterError)."""
    if max_run_seconds is not None:
        return max_run_seconds
    return _env_limit("EHSS_MAX_RUN_SECONDS", MAX_RUN_SECONDS, "a number of seconds", "2e5")


def check_log_size(scenario: Scenario, max_log_bytes: int | None = None) -> int:
    """Rows of the run's log; refuses, with the numbers, a log larger than the limit before
    anything is allocated (``--duration 1e12`` asked for 227 PiB)."""
    limit = log_byte_limit(max_log_bytes)
    n_log = scenario.sim.steps // scenario.sim.log_every + 2
    need = n_log * L.NL * 8
    if need > limit:
        raise ParameterError(
            f"the run's log would take {need / 2**30:.3g} GiB ({n_log} samples of {L.NL} "
            f"signals) against a limit of {limit / 2**30:.3g} GiB: lower sim.log_rate or "
            "sim.duration, or raise the limit (simulate(..., max_log_bytes=N) or "
            "EHSS_MAX_LOG_BYTES)", field="sim.log_rate", value=scenario.sim.log_rate)
    return n_log


#: Default limit on one run's estimated wall time [s]; ``simulate(max_run_seconds=...)`` or
#: the environment variable ``EHSS_MAX_RUN_SECONDS`` raise it.
MAX_RUN_SECONDS = 24 * 3600.0
#: The step time the estimate assumes [s]: about what one RK4 step of the paper's laws takes
#: on one core of a small VM (``benchmarks/README.md`` has the measured figures); a real run
#: may be faster or a few times slower, which is why only runs far beyond a day are refused.
STEP_SECONDS_ESTIMATE = 150e-9


def check_run_time(scenario: Scenario, max_run_seconds: float | None = None) -> float:
    """The run's estimated wall time [s] (steps x :data:`STEP_SECONDS_ESTIMATE`); refuses,
    with the numbers, a run estimated to take longer than the limit (default
    :data:`MAX_RUN_SECONDS`), before anything runs."""
    limit = run_seconds_limit(max_run_seconds)
    est = scenario.sim.steps * STEP_SECONDS_ESTIMATE
    if est > limit:
        raise ParameterError(
            f"the run would take about {est / 3600:.3g} h ({scenario.sim.steps} steps of "
            f"dt = {scenario.sim.dt:g} s at ~{STEP_SECONDS_ESTIMATE * 1e9:.0f} ns each) "
            f"against a limit of {limit / 3600:.3g} h: shorten sim.duration or enlarge sim.dt, "
            "or raise the limit (simulate(..., max_run_seconds=S) or EHSS_MAX_RUN_SECONDS)",
            field="sim.duration", value=scenario.sim.duration)
    return est


def compiled_loop(family, scenario: Scenario) -> tuple:
    """(the compiled function a run of ``scenario`` calls, what it is in words, its rough
    compile time [s] on two quiet cores, from benchmarks/README.md): what the first-run notice
    says (:func:`ehss.core.notice.compiling`)."""
    if scenario.sim.method == "radau":
        fn = family.fns["radau_sampled_run" if scenario.sim.mode == "sampled" else "radau_run"]
        what, seconds = "the stiff integrator (Radau IIA)", 15
    elif scenario.sim.mode == "sampled":
        fn, what, seconds = family.fns["simulate_sampled"], "the sampled-data loop", 20
    else:
        fn, what, seconds = family.fns["simulate_continuous"], "the continuous-time loop", 12
    if family.dispatch.source.count("law_pointer import"):
        what += (f" of linked plug-in laws (family {family.tag}: development mode, compiled "
                 "once for any law of this shape)")
        seconds += 12
    elif family.plugin:
        what += f" of the plug-in laws (family {family.tag})"
        seconds += 12
    return fn, what, seconds


def _run_interruptible(kernels, t0, X, S, P, I, log, stats) -> int:
    """Run the compiled loop in a worker thread (it releases the GIL) while this thread waits,
    so that Ctrl-C reaches Python: the first KeyboardInterrupt sets the workspace's stop
    request, which the loop honours within kernel.STOP_POLL + 1 steps, and the partial run
    comes back with status ST_INTERRUPTED. Returns the signal number of the interrupt (0: none)."""
    import threading

    from ehss.simulation.kernel import WS

    W = workspace()
    failure: list[BaseException] = []
    done = threading.Event()

    def work():
        try:
            kernels.simulate_into(t0, X, S, P, I, log, stats, W)
        except BaseException as exc:  # handed to the caller's thread
            failure.append(exc)
        finally:
            done.set()

    signum = 0
    if threading.current_thread() is not threading.main_thread():
        work()  # only the main thread receives signals: nothing to wait for
    else:
        worker = threading.Thread(target=work, name="ehss-kernel", daemon=True)
        worker.start()
        # wait on an Event, not Thread.join: a KeyboardInterrupt inside join() can leave
        # is_alive() false while the thread still runs (CPython gh-90882)
        while not done.is_set():
            try:
                done.wait(0.05)
            except KeyboardInterrupt as exc:
                W[WS.ctl, 0] = 1.0
                signum = getattr(exc, "signal_number", 2)
        worker.join()
    if failure:
        raise failure[0]
    return signum


def _run_python(family, t0, X, S, P, I, log, stats) -> int:
    """The loop as plain Python (:mod:`ehss.simulation.pyengine`), in the calling thread (so
    that ``breakpoint()`` in a law stops there)."""
    from types import SimpleNamespace

    from ehss.simulation import kernel as _k
    from ehss.simulation.pyengine import python_family_functions

    _k.simulate_into(t0, X, S, P, I, log, stats, workspace(),
                     SimpleNamespace(fns=python_family_functions(family)))
    return 0


_ENGINE = contextvars.ContextVar("ehss_engine", default=None)


@contextlib.contextmanager
def debug():
    """Within ``with ehss.debug():``, :func:`simulate` runs the Python engine by default
    (``engine='python'``: the laws as plain Python, ``breakpoint()`` and ``print`` work inside
    them; :mod:`ehss.simulation.pyengine`), as ``EHSS_DEBUG_LAWS=1`` does for a process."""
    token = _ENGINE.set("python")
    try:
        yield
    finally:
        _ENGINE.reset(token)


def _engine(engine: str | None) -> str:
    import os

    if engine is None:
        engine = _ENGINE.get()
    if engine is None:
        engine = "python" if os.environ.get("EHSS_DEBUG_LAWS", "") not in ("", "0") \
            else "compiled"
    if engine not in ("compiled", "python"):
        raise ParameterError(f"engine must be 'compiled' or 'python', got {engine!r}",
                             field="engine", value=engine)
    return engine


def _law_files(scenario) -> list[tuple[str, object]]:
    """(name, Python function) of the scenario's controller and observer laws that live outside
    ehss (plug-ins): where an error in compiled code is looked for."""
    import inspect

    out = []
    for part in (scenario.controller, scenario.observer):
        if part is None:
            continue
        mod = type(part).__module__
        if mod.startswith("ehss."):
            continue
        for attr in ("law", "project", "injections", "deriv", "discrete_step"):
            fn = getattr(type(part), attr, None)
            py = getattr(fn, "py_func", fn)
            if py is None or not callable(py):
                continue
            try:
                inspect.getsourcefile(py)
            except TypeError:
                continue
            out.append((attr, py))
    return out


def _is_compile_error(exc: BaseException) -> bool:
    try:
        from numba.core.errors import NumbaError
    except ImportError:  # pragma: no cover
        return False
    return isinstance(exc, NumbaError)


def compile_error(scenario, exc: BaseException) -> ConfigError:
    """The one-line ConfigError for numba failing to compile a scenario's laws: it names the
    plug-in file and line numba points at (the first location in a file outside ehss)."""
    import re

    text = str(exc)
    pkg = str(Path(__file__).resolve().parents[1])
    where = None
    for m in re.finditer(r'File "([^"]+)", line (\d+)', text):
        # numba writes a file below the working directory's parent relative to it: absolute
        # here, so the message names the file wherever the command was run from
        path = os.path.abspath(m.group(1))
        if not path.startswith(pkg):
            where = f"{path}:{m.group(2)}"
            break
    if where is None:
        import inspect

        laws = _law_files(scenario)
        if laws:
            fn = laws[0][1]
            where = f"{inspect.getsourcefile(fn)}:{inspect.getsourcelines(fn)[1]}"
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    what = next((ln for ln in lines if not ln.startswith(("File ", "During:", "^", ">"))),
                type(exc).__name__)
    what = re.sub(r"\x1b\[[0-9;]*m", "", what)[:240]
    return ConfigError(f"numba cannot compile the law at {where or 'an unknown place'}: "
                       f"{what} (plug-in laws are compiled in nopython mode: see "
                       "ehss.plugins for what the code may use)", path="controller.law")


def _raise_site(scenario, exc: BaseException) -> str:
    """``file:line`` of the ``raise`` of ``exc``'s class in the scenario's plug-in laws (numba
    keeps no Python traceback of compiled code), else of the law's first line."""
    import inspect

    first = None
    for _name, fn in _law_files(scenario):
        try:
            lines, start = inspect.getsourcelines(fn)
            file = inspect.getsourcefile(fn)
        except (OSError, TypeError):
            continue
        first = first or f"{file}:{start}"
        for i, line in enumerate(lines):
            if f"raise {type(exc).__name__}" in line:
                return f"{file}:{start + i}"
    return first or "?"


def mark_law_raised(scenario, log, stats) -> None:
    """Set ``stats`` of a run whose compiled loop raised (it had no chance to): status
    diverged, and the log rows it wrote, those up to the last one with a nonzero time (or
    the first one)."""
    nz = np.flatnonzero(log[:, L.L_T])
    nlog = int(nz[-1]) + 1 if nz.size else (1 if log.shape[0] and np.any(log[0]) else 0)
    stats[L.S_NLOG] = nlog
    stats[L.S_STEP] = max(0, (nlog - 1) * scenario.sim.log_every)
    stats[L.S_STATUS] = L.ST_NONFINITE


def law_raised_message(scenario, exc: BaseException, t_fail: float) -> str:
    """Why a run whose law raised stopped: the exception and the ``raise`` in the user's
    file."""
    return (f"run stopped at about t = {t_fail:.6g} s: the law raised "
            f"{type(exc).__name__}: {exc} (at {_raise_site(scenario, exc)})")


def _law_raised(scenario, exc, log, stats, X, wall, raise_on_failure):
    """A raise inside the compiled loop (a plug-in's law): stop like a divergence, with what
    the log holds so far (the loop had no chance to count its rows: they are the rows up to
    the last one with a nonzero time, or the first one)."""
    mark_law_raised(scenario, log, stats)
    result = build_result(scenario, log, stats, wall, None)
    t_fail = float(result.t[-1]) if len(result) else scenario.sim.t0
    msg = (f"{law_raised_message(scenario, exc, t_fail)}. {len(result)} logged samples up "
           f"to t = {t_fail:.6g} s are kept in the error's .result")
    result = Result(signals=result.signals, units=result.units, config=result.config,
                    seed=result.seed, version=result.version, status="diverged", message=msg,
                    stats=result.stats)
    if raise_on_failure:
        state = {"x1": float(X[L.X_X1]), "x2": float(X[L.X_X2]), "x3": float(X[L.X_X3])}
        raise DivergenceError(msg, time=t_fail, state=state, result=result) from None
    return result


def check_compiles(scenario: Scenario) -> None:
    """Compile a scenario whose controller or observer is a plug-in before anything is
    written (a few steps of the same compiled loop, which the run then reuses): numba's
    failure is a one-line ConfigError naming the plug-in file and line (exit 2). Nothing for
    the built-in laws (they compile)."""
    import dataclasses

    if not _law_files(scenario):
        return
    sim = scenario.sim
    step = max(sim.dt, sim.Ts or 0.0)
    short = dataclasses.replace(scenario, sim=dataclasses.replace(
        sim, duration=min(sim.duration, 4 * step), log_rate=None))
    try:
        simulate(short, raise_on_failure=False)
    except (DivergenceError, ConstraintViolationError, RunInterrupted):
        pass  # the real run reports those


def _linked(scenario, I):
    """The linked family of a development-mode run
    (:mod:`ehss.simulation.law_pointer`): each entry compiled (only the law: the notice says
    so) or loaded, its address written into ``I``; numba's failure to compile a law is the
    one-line ConfigError of :func:`compile_error`."""
    from ehss.simulation import law_pointer

    family = law_pointer.linked_family(scenario)
    entries = law_pointer.entries(scenario)
    try:
        for e in entries:
            with compiling(e.dispatcher, e.what, 1):
                e.address  # noqa: B018 - compiles or loads it
    except Exception as exc:
        if _is_compile_error(exc):
            raise compile_error(scenario, exc) from None
        raise
    law_pointer.bind(scenario, I)
    return family


def simulate(scenario: Scenario, *, raise_on_failure: bool = True,
             max_log_bytes: int | None = None, max_run_seconds: float | None = None,
             engine: str | None = None, link: str | None = None) -> Result:
    """Simulate one scenario.

    ``engine='python'`` runs the same loop with the laws as plain Python (nothing compiles;
    ``breakpoint()`` and ``print`` work inside a law; slow: a few ms of simulated time;
    :mod:`ehss.simulation.pyengine`); the default is ``'compiled'``, or ``'python'`` when the
    environment sets ``EHSS_DEBUG_LAWS=1``. The Python engine runs the RK4 loops (not
    ``method='radau'``) and does not catch Ctrl-C into a partial result.

    ``link`` says how the compiled loop reaches a plug-in controller's or observer's laws:
    ``'inline'`` (the default) compiles them into a copy of the loop (the fastest steps; an
    edit of the law recompiles the whole loop), ``'pointer'`` (the development mode, also
    ``with ehss.dev_laws():``, ``EHSS_DEV_LAWS=1`` or ``ehss simulate --dev``) calls them
    through their compiled address from a loop compiled once for any law, so an edit
    recompiles the law alone (about a second) at a cost per step; the results are the same
    bits (:mod:`ehss.simulation.law_pointer`). Built-in laws, and the Python engine, run the
    same either way.

    Raises
    ------
    ParameterError
        Before starting, when a barrier law would start at |z_1(0)| >= k_b, or when the log
        would be larger than ``max_log_bytes`` (default :data:`MAX_LOG_BYTES`), or when the
        run is estimated to take longer than ``max_run_seconds`` (default
        :data:`MAX_RUN_SECONDS`; :func:`check_run_time`).
    RunInterrupted
        On Ctrl-C during the run (a KeyboardInterrupt carrying the partial ``result``, status
        ``'interrupted'``); the loop stops within a few ms of work.
    DivergenceError, ConstraintViolationError
        When the run stops early (NaN/Inf, a state beyond its limit, or |z_1| >= k_b for a
        barrier law with ``on_violation='raise'``). The exception carries ``time``, ``state`` and
        the partial ``result`` with everything logged so far. With ``raise_on_failure=False``
        the partial result is returned instead (``result.status`` says why it stopped).
    """
    if not isinstance(scenario, Scenario):
        raise ParameterError("simulate() expects a Scenario", value=scenario)
    engine = _engine(engine)
    if engine == "python" and scenario.sim.method == "radau":
        raise ParameterError("the Python engine runs the RK4 loops; use method='rk4' to debug "
                             "a law", field="engine", value=engine)
    P, I, S, X = scenario.pack()
    check_initial_constraint(scenario, X)
    n_log = check_log_size(scenario, max_log_bytes)
    if engine == "compiled":
        check_run_time(scenario, max_run_seconds)
    log = np.zeros((n_log, L.NL))
    stats = np.zeros(L.NS)
    kernels = kernels_for(scenario)
    if engine == "compiled" and resolve_link(link) == "pointer":
        kernels = _linked(scenario, I)
    first, what, seconds = compiled_loop(kernels, scenario)
    solver = None
    if scenario.sim.method == "radau":
        from ehss.simulation.radau import RS, RadauRun

        kernels = solver = RadauRun(kernels, scenario)
    t_start = time.perf_counter()
    if engine == "python":
        signum = _run_python(kernels, scenario.sim.t0, X, S, P, I, log, stats)
    else:
        try:
            with compiling(first, what, seconds):  # the one-time notice, inputs validated above
                signum = _run_interruptible(kernels, scenario.sim.t0, X, S, P, I, log, stats)
        except Exception as exc:  # a compile error, or a raise inside a (plug-in's) compiled law
            if _is_compile_error(exc):
                raise compile_error(scenario, exc) from None
            return _law_raised(scenario, exc, log, stats, X, time.perf_counter() - t_start,
                               raise_on_failure)
    wall = time.perf_counter() - t_start
    result = build_result(scenario, log, stats, wall, solver)
    status = int(stats[L.S_STATUS])
    t_stop = scenario.sim.t0 + stats[L.S_STEP] * scenario.sim.dt
    if solver is not None:
        t_stop = float(solver.rstats[RS.t_stop])
    if status == L.ST_INTERRUPTED:
        msg = (f"interrupted at t = {t_stop:.9g} s; {len(result)} logged samples are kept in "
               "the result")
        result = Result(
            signals=result.signals, units=result.units, config=result.config,
            seed=result.seed, version=result.version, status=result.status, message=msg,
            stats=result.stats,
        )
        raise RunInterrupted(msg, time=t_stop, result=result, signal_number=signum)
    if status != L.ST_OK:
        t_fail = t_stop
        rows = (L.X_X1, L.X_X2, L.X_X3) + EST.offsets
        state = {n: float(X[i]) for n, i in zip(_STATE_NAMES, rows, strict=True)}
        msg = (
            f"{failure_message(scenario, X, stats, t_fail)}. {len(result)} logged samples up to "
            f"t = {result.t[-1] if len(result) else 0:.6g} s are kept in the error's .result"
        )
        result = Result(
            signals=result.signals, units=result.units, config=result.config,
            seed=result.seed, version=result.version, status=result.status, message=msg,
            stats=result.stats,
        )
        if raise_on_failure:
            cls = ConstraintViolationError if status == L.ST_BARRIER else DivergenceError
            raise cls(msg, time=t_fail, state=state, result=result)
    return result
