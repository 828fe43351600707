"""Run a sampled-data controller in a real-time loop against a bench.

The controller is the compiled :func:`ehss.simulation.kernel.control_sample` of a scenario, the
very function the simulator calls at each sample instant in ``mode='sampled'``: observer
injections, the control law, the numeric-derivative memory, the D/A, and one forward-Euler step
of the observer and controller states. What changes on a bench is where the readings come from
and where the command goes, through a :class:`BenchIO`:

* a real bench implements ``read() -> (x1 [m], p_L [Pa])`` (already converted to SI by its
  drivers) and ``write(u [V], Q_L [m^3/s])`` (a valve-driven bench uses ``u``);
* :class:`SimulatedBench` integrates the scenario's plant between samples with the simulator's
  own plant step and reads it through the scenario's sensor chain, so a loop against it
  reproduces ``ehss.simulate`` of the same sampled scenario sample for sample.

The clock and the sleep are injected (``RealtimeLoop(clock=..., sleep=...)``); ``paced=False``
runs as fast as possible (tests, hardware-in-the-loop rehearsals).
"""

from __future__ import annotations

import time
from typing import Protocol

import numpy as np

from ehss._version import __version__
from ehss.controllers.base import TERMS
from ehss.core import layout as L
from ehss.errors import ParameterError
from ehss.observers.base import EST
from ehss.plant.dynamics import plant_deriv_call
from ehss.signals import eval_signals
from ehss.simulation.family import kernels_for
from ehss.simulation.kernel import WS, Loop, advance_plant, sample_sensors, workspace
from ehss.simulation.result import Result
from ehss.simulation.scenario import Scenario


class BenchIO(Protocol):
    """What :class:`RealtimeLoop` needs of a bench: read the sensors, write the command."""

    def read(self) -> tuple[float, float]:
        """Current readings: x1 [m], p_L [Pa]."""

    def write(self, u: float, Q_L: float) -> None:
        """Apply the command: valve voltage u [V] (and the load flow Q_L it stands for)."""


class SampledController:
    """The observer + controller of a sampled scenario, stepped one sample at a time.

    Parameters
    ----------
    scenario : Scenario
        Must use ``sim.mode = 'sampled'`` and a controller fed by measurements or the observer
        (a bench has no true states to feed).
    """

    def __init__(self, scenario: Scenario):
        if scenario.sim.mode != "sampled":
            raise ParameterError(
                "a real-time controller runs at T_s: use sim.mode='sampled' with sim.Ts",
                field="sim.mode", value=scenario.sim.mode,
            )
        if scenario.controller.feed == "true":
            raise ParameterError(
                "a bench has no true states: use controller.feed='measured' or 'observer'",
                field="controller.feed", value="true",
            )
        self.scenario = scenario
        self.Ts = float(scenario.sim.Ts)
        self.reset()

    def reset(self) -> None:
        P, I, S, X = self.scenario.pack()
        I[L.I_SENSORS] = 1  # readings arrive through mem[M_Y1], mem[M_Y3]
        self.P, self.I, self.S, self.X = P, I, S, X
        self._W = workspace()
        fam = kernels_for(self.scenario)
        self._control_sample = fam.control_sample
        fam.init_command_filters(self.scenario.sim.t0, X, S, P, I, self._W)
        self._W[:] = 0.0
        self._mem = self._W[WS.mem]
        self._sv = self._W[WS.sv0]
        self._tmp = self._W[WS.tmp]
        self._aux = self._W[WS.aux]
        self._inj = self._W[WS.inj]
        self._io = self._W[WS.io]
        self._dX = self._W[WS.dxs]
        self._loop = Loop(P, I, self._mem, self._aux, self._inj, self._io)
        self._X0 = X.copy()  # the law's initial states, for restart()

    def restart(self) -> None:
        """Restart the law's memory from the scenario's initial values, in place (the arrays
        a running loop holds stay the same): the observer and controller states (integrators,
        adaptive estimates, command filters) back to their initial values, the
        numeric-derivative and velocity-difference history and the held command cleared, as
        a fresh controller has them. The parameters (gains changed while running) stay."""
        np.copyto(self.X, self._X0)
        self._W[:] = 0.0

    def step(self, t: float, x1: float, p_L: float) -> tuple[float, float]:
        """One control instant at time t [s] with readings x1 [m], p_L [Pa]; returns the
        voltage u [V] to apply (after the D/A when the scenario has a bench) and Q_L [m^3/s]."""
        self._mem[L.M_Y1] = x1
        self._mem[L.M_Y3] = p_L
        eval_signals(self.S, t, self._sv, self._tmp)
        self._control_sample(t, self.X, self._sv, self._dX, self._loop)
        return float(self._mem[L.M_UP]), float(self._mem[L.M_QP])

    @property
    def terms(self) -> dict[str, float]:
        """The law's internal terms and the observer estimates after the last step."""
        a, X = self._aux, self.X
        out = {"y_d": float(self._sv[L.SV_YD])}
        for name, o in zip(TERMS.names, TERMS.offsets, strict=True):
            out[name] = float(a[o])
        for name, o in zip(EST.names, EST.offsets, strict=True):
            out[name] = float(X[o])
        return out


class SimulatedBench:
    """The scenario's plant as a bench: integrated at ``sim.dt`` between samples by the
    simulator's plant step, read through the scenario's sensor chain (ideal sensors when the
    scenario has no ``bench``)."""

    def __init__(self, scenario: Scenario):
        from ehss.simulation.logtable import plant_signals

        P, I, S, X = scenario.pack()
        self.P, self.I, self.S, self.X = P, I, S, X
        self._plant_rows = plant_signals(scenario.plant)
        self.dt = scenario.sim.dt
        self.t0 = scenario.sim.t0
        self._k = 0  # integration steps taken
        self._W = workspace()
        self._mem = self._W[WS.mem]
        self._stats = np.zeros(L.NS)
        self._n = 0
        self._Q = 0.0
        self._u = 0.0

    def read(self) -> tuple[float, float]:
        if self.I[L.I_SENSORS] == 1:
            sample_sensors(self.X, self.P, self.I, self._mem, self._stats, self._n)
            self._mem[L.M_N] += 1.0
            y1, y3 = float(self._mem[L.M_Y1]), float(self._mem[L.M_Y3])
        else:
            y1, y3 = float(self.X[L.X_X1]), float(self.X[L.X_X3])
        self._n += 1
        return y1, y3

    def write(self, u: float, Q_L: float) -> None:
        self._u = u
        self._Q = Q_L

    def advance(self, duration: float) -> None:
        """Integrate the plant for ``duration`` [s] under the held command."""
        W = self._W
        sv0, sv1, tmp, k1 = W[WS.sv0], W[WS.sv1], W[WS.tmp], W[WS.k1]
        n = int(round(duration / self.dt))
        dt = self.dt
        for _ in range(n):
            t = self.t0 + self._k * dt
            if self._k == 0:
                eval_signals(self.S, t, sv0, tmp)
            else:  # carried over from the previous step, as the simulator does
                sv0[:] = sv1
            plant_deriv_call(self.X, self._Q, self._u, sv0, self.P, self.I, k1)
            advance_plant(self.S, t, self.X, self._Q, self._u, self.P, self.I, W)
            self._k += 1

    @property
    def t(self) -> float:
        """Simulated time of the bench [s]."""
        return self.t0 + self._k * self.dt

    @property
    def true_position(self) -> float:
        return float(self.X[L.X_X1])

    @property
    def plant_signals(self) -> dict[str, tuple[float, str]]:
        """The plant's own states beyond (5) now, as name -> (value, unit): the chamber
        pressures ``p1``, ``p2`` [Pa] of the two-chamber model (and its cavity volumes), the
        spool opening ``spool`` [V] when modelled (what :func:`ehss.simulate` logs under the
        same names)."""
        return {n: (float(self.X[row]), unit) for n, unit, row in self._plant_rows}


class RealtimeLoop:
    """Read, compute, write every T_s, against a :class:`BenchIO`, under the target's safety
    layer (:class:`ehss.realtime.safety.Safety`, the one ``ehss rt run`` uses).

    Each sample k: read the bench; in RUN check the readings (finite, within the stroke),
    step the law, check its command and state (finite) and |z1| against k_b; write the
    command, clamped and slew-limited (:meth:`~ehss.realtime.safety.Safety.limit`), or 0 V
    in any other state. Any fault latches FAULT and writes 0 V in the sample that detects it:
    a NaN or out-of-stroke reading, a NaN command, the barrier (``on_barrier = 'fault'``), an
    exception of the bench's ``read`` or ``write`` (cause ``io_error``; after a failed write
    0 V is written at once) or of the law (``law_error``), persistent overruns (paced). The
    log is kept whatever happens: :meth:`run` returns the samples run, with status
    ``'interrupted'`` and the faults in ``stats['faults']`` after a fault; Ctrl-C writes 0 V
    and raises :class:`ehss.errors.RunInterrupted` carrying that result. When the loop ends,
    for any reason, 0 V is written once more.

    This is the loop in Python, for benches driven from Python and for tests; ``ehss rt run``
    (:class:`ehss.realtime.runtime.Target`) is the real-time target: the same checks in one
    compiled call per tick, nothing allocated in its loop, the log on disk.

    Parameters
    ----------
    controller : SampledController
        The scenario's law.
    bench : BenchIO
        ``read() -> (x1 [m], p_L [Pa])``, ``write(u [V], Q_L [m^3/s])`` (and, for a simulated
        bench, ``advance(T_s)``).
    clock, sleep : callable
        The monotonic clock [s] and the sleep (injected in tests).
    paced : bool
        Wait for the wall clock (``False``: as fast as possible).
    limits : SafetyLimits, optional
        The safety layer's thresholds; default the scenario's, as ``ehss rt run`` derives
        them (:func:`ehss.realtime.safety.default_limits`).

    Notes
    -----
    The result's ``u`` is the law's command (what :func:`ehss.simulate` logs; 0 V where the
    law did not run), ``u_cmd`` the command written, ``state`` and ``fault_cause`` the safety
    layer's state and latched cause (codes of :data:`~ehss.realtime.safety.STATE_NAMES` and
    :data:`~ehss.realtime.safety.CAUSES`). Timing: the computation time of each sample and
    its lateness against the schedule; a sample whose work exceeds T_s is an overrun.
    """

    def __init__(self, controller: SampledController, bench: BenchIO, *,
                 clock=time.monotonic, sleep=time.sleep, paced: bool = True, limits=None):
        self.controller = controller
        self.bench = bench
        self.clock = clock
        self.sleep = sleep
        self.paced = paced
        self.limits = limits
        self.safety = None

    def _safe_write(self) -> None:
        try:
            self.bench.write(0.0, 0.0)
        except Exception:  # noqa: BLE001 (the fault is recorded; nothing more to do here)
            pass

    def run(self, duration: float, *, stop_on_fault: bool = True) -> Result:
        """Run ``duration`` seconds (``round(duration / T_s) + 1`` samples); returns the log
        (status ``'interrupted'`` when a fault stopped it, see the class docstring).

        Raises
        ------
        ParameterError
            For a duration that is not > 0.
        RunInterrupted
            On Ctrl-C, after 0 V is written; ``.result`` holds the samples run.
        """
        from ehss.errors import RunInterrupted
        from ehss.realtime.safety import FAULT, RUN, STOPPED, Safety, SafetyLimits, default_limits

        if not duration > 0:
            raise ParameterError(f"duration must be > 0 s, got {duration!r}", field="duration")
        c = self.controller
        Ts = c.Ts
        n = int(round(duration / Ts)) + 1
        t0 = c.scenario.sim.t0
        limits = self.limits or SafetyLimits(**default_limits(c.scenario))
        sf = self.safety = Safety(limits, Ts)
        sf.arm()
        sf.start()
        names = ("t", "y_d", "y", "z1", "u", "Q_L", "x_hat1", "x_hat2", "x_hat3", "Delta_hat1",
                 "Delta_hat2", "alpha1", "alpha2", "barrier", "compute_time", "lateness",
                 "u_cmd", "state", "fault_cause")
        log = {k: np.zeros(n) for k in names}
        units = {"compute_time": "s", "lateness": "s", "u_cmd": "V", "state": "",
                 "fault_cause": ""}
        plant0 = getattr(self.bench, "plant_signals", None) or {}
        for key, (_v, unit) in plant0.items():
            log[key] = np.zeros(n)
            units[key] = unit
        advance = getattr(self.bench, "advance", None)
        start = self.clock()
        overruns = 0
        rows = 0
        nan = float("nan")
        interrupted = None
        try:
            for k in range(n):
                t = t0 + k * Ts
                if self.paced:
                    wait = start + k * Ts - self.clock()
                    if wait > 0:
                        self.sleep(wait)
                began = self.clock()
                try:
                    x1, p_L = self.bench.read()
                    x1, p_L = float(x1), float(p_L)
                except Exception as exc:  # noqa: BLE001 (FAULT io_error, 0 V)
                    sf.io_error(k, "read", exc)
                    x1 = p_L = nan
                u = Q = 0.0
                if sf.state == RUN:
                    sf.check_reading(k, x1, p_L)
                if sf.state == RUN:
                    try:
                        u, Q = c.step(t, x1, p_L)
                    except Exception as exc:  # noqa: BLE001 (FAULT law_error, 0 V)
                        sf.law_error(k, exc)
                        u = Q = 0.0
                    else:
                        if not sf.check_command(k, u, Q, c.X):
                            sf.check_barrier(k, x1 - float(c._sv[L.SV_YD]))
                run = sf.state == RUN
                u_out = sf.limit(u if run else 0.0)  # 0 V in any state but RUN
                q_out = Q if run else 0.0
                try:
                    self.bench.write(u_out, q_out)
                except Exception as exc:  # noqa: BLE001 (FAULT io_error, then 0 V at once)
                    sf.io_error(k, "write", exc)
                    u_out = sf.limit(0.0)
                    self._safe_write()
                done = self.clock()
                terms = c.terms
                y = getattr(self.bench, "true_position", x1)
                log["t"][k] = t
                log["y"][k] = y
                log["u"][k] = u if run else 0.0
                log["Q_L"][k] = q_out
                log["u_cmd"][k] = u_out
                for key in ("y_d", "x_hat1", "x_hat2", "x_hat3", "Delta_hat1", "Delta_hat2",
                            "alpha1", "alpha2", "barrier"):
                    log[key][k] = terms[key]
                log["z1"][k] = y - terms["y_d"]
                if plant0:
                    for key, (v, _unit) in self.bench.plant_signals.items():
                        log[key][k] = v
                log["compute_time"][k] = done - began
                log["lateness"][k] = began - (start + k * Ts) if self.paced else 0.0
                if done - began > Ts:
                    overruns += 1
                    if self.paced:
                        sf.overrun(k, done - began - Ts)
                sf.decay()
                log["state"][k] = sf.state
                log["fault_cause"][k] = sf.cause
                rows = k + 1
                if stop_on_fault and sf.state == FAULT:
                    break
                if advance is not None and k < n - 1:
                    advance(Ts)
        except KeyboardInterrupt as exc:
            interrupted = exc
        finally:
            self._safe_write()  # the valve centred when the loop ends, whatever ended it
            if sf.state != FAULT:
                sf.stop()
        log = {k: v[:rows] for k, v in log.items()}
        ct = log["compute_time"]
        stats = {
            "samples": rows, "overruns": overruns,
            "compute_time_max_s": float(ct.max()) if rows else 0.0,
            "compute_time_mean_s": float(ct.mean()) if rows else 0.0, "paced": self.paced,
            "lateness_max_s": float(log["lateness"].max()) if rows else 0.0,
            "target": {k: v for k, v in sf.summary().items() if k != "faults"},
            "faults": list(sf.faults),
        }
        said = [f"FAULT {f['cause']} at sample {f['tick']}" for f in sf.faults]
        if interrupted is not None:
            said.append(f"interrupted at sample {rows}")
        status = "ok" if sf.state == STOPPED and interrupted is None else "interrupted"
        res = Result.from_signals(
            log, config=c.scenario.to_dict(), seed=c.scenario.seed, version=__version__,
            units=units, stats=stats, status=status,
            message="" if status == "ok" else "; ".join(said),
        )
        if interrupted is not None:
            raise RunInterrupted(res.message, time=rows * Ts, result=res,
                                 signal_number=getattr(interrupted, "signal_number", 2))
        return res


__all__ = ["BenchIO", "RealtimeLoop", "SampledController", "SimulatedBench"]
