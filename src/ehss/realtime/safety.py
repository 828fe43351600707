"""The target's safety layer: the state machine, the fault checks and the output limiter.

States (what an xPC Target / Simulink Real-Time user expects; :data:`STATE_NAMES`)::

    INIT --arm--> ARMED --start--> RUN --stop / end of run--> STOPPED --arm--> ARMED
                                    |
                                    +--any fault--> FAULT (latched) --reset--> ARMED

* Only ``RUN`` evaluates the law and drives the valve with its command; every other state
  writes the safe command, 0 V (valve centred).
* ``FAULT`` is latched: nothing but an explicit :meth:`Safety.reset` leaves it (back to
  ``ARMED``, never straight to ``RUN``). Entering it makes the loop write 0 V in the same tick.
* Each fault is recorded once, with its tick, cause (:data:`CAUSES`) and the values that
  tripped it; later faults while latched are counted, not recorded.

Faults (thresholds in :class:`SafetyLimits`)
--------------------------------------------
``wire_break``       a loop current below 3.6 mA (NE43), from the A/D code or the
                     conditioner's status
``over_range``       a loop current above 21 mA, or the conditioner's over-range status
``bad_reading``      a non-finite reading, an A/D code outside the converter, or a bench that
                     reports its plant non-finite (its flag, or non-finite state fields in
                     its reply) or past its limits
``bad_command``      a non-finite command from the law, or a non-finite state of the law
                     (an observer estimate, a controller state) after its step
``stroke``           the measured rod position beyond +- the stroke limit
``barrier``          |z1| >= k_b (``on_barrier = 'fault'``; with ``'record'`` it is counted)
``link_timeout``     ``max_missed`` consecutive ticks without the expected reply
``link_errors``      missed replies and corrupted, foreign, duplicated, stale or reordered
                     datagrams: a leaky counter (+1 each, minus ``link_error_decay`` per
                     tick) reaching ``link_error_limit`` (default 2.5: a lone lost datagram
                     is tolerated, three link errors within about 50 ticks are not)
``overrun``          ticks that end after the next deadline: a leaky counter (+1 each, minus
                     ``overrun_decay`` per tick) reaching ``overrun_limit``, not counted during
                     the first ``overrun_grace`` ticks (start-up: page faults, first calls);
                     every overrun is still counted in the run's statistics
``heartbeat``        an attached host silent for ``heartbeat_timeout`` seconds
``io_error``         the backend's read or write raised (a driver or socket error)
``law_error``        the law raised (a plug-in's ``raise`` inside its compiled law)

Every check runs each tick before the command is written, so the tick that detects a fault
writes 0 V (the D/A's mid-scale code): readings, transmitters, link and heartbeat before the
law, its command and state after it; an exception of the law or of the backend's read is
caught in the tick and 0 V written in its place, one of the write is followed at once by a
second, safe write.

The limiter (:meth:`Safety.limit`) clamps the command to ``[u_min, u_max]`` and limits its slew
rate to ``slew_rate`` V/s; in a non-RUN state it returns 0 V and resets the slew memory.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ehss.constraint import at_barrier
from ehss.core.jit import inline_law
from ehss.core.slots import codes
from ehss.core.validate import positive
from ehss.errors import ParameterError
from ehss.plant.signal_chain import I_OVER_RANGE_MA, I_WIRE_BREAK_MA, STATUS_OK

STATE_NAMES = ("INIT", "ARMED", "RUN", "FAULT", "STOPPED")
INIT, ARMED, RUN, FAULT, STOPPED = codes("state", STATE_NAMES)

#: the causes of a FAULT; a log's ``fault_cause`` column holds the index (new causes are only
#: ever appended, so older logs keep their codes)
CAUSES = ("none", "wire_break", "over_range", "bad_reading", "bad_command", "stroke", "barrier",
          "link_timeout", "link_errors", "overrun", "heartbeat", "io_error", "law_error")
(C_NONE, C_WIRE_BREAK, C_OVER_RANGE, C_BAD_READING, C_BAD_COMMAND, C_STROKE, C_BARRIER,
 C_LINK_TIMEOUT, C_LINK_ERRORS, C_OVERRUN, C_HEARTBEAT, C_IO_ERROR,
 C_LAW_ERROR) = codes("cause", CAUSES)
CHANNELS = ("displacement", "pressure_1", "pressure_2")

#: Slots of :attr:`Safety.vec`, the limits and the limiter's memory as the compiled tick
#: (:mod:`ehss.realtime.tick`) reads them (constants ``V_<NAME>``)
SAFETY_V = codes("safety_vector", (
    "u_min", "u_max",  # the output range [V]
    "du",  # the slew step per tick [V]
    "stroke",  # [m]
    "kb",  # k_b [m] (0: no barrier check)
    "barrier_fault",  # 1: reaching k_b is a fault ('fault'), 0: it is counted ('record')
    "wire_break", "over_range",  # the loop-current window [mA]
    "u_prev",  # the last limited command [V]
))
(V_U_MIN, V_U_MAX, V_DU, V_STROKE, V_KB, V_BARRIER_FAULT, V_WIRE_BREAK, V_OVER_RANGE,
 V_U_PREV) = SAFETY_V
NV = len(SAFETY_V)


# ----------------------------------------------------------------------------- the checks
# One definition of each check and of the limiter, compiled: the loop's compiled tick calls
# them, and the methods of Safety below (the host side, the tests, a law given as a Python
# callable) call the same functions (numba compiles a callable copy of each for Python).
@inline_law
def transmitter_fault(i_mA, status, wire_break_mA, over_range_mA):
    """The fault of one transmitter (C_NONE when sound): its loop current [mA] and the
    conditioner's status (0 ok, 1 wire break, 2 over-range, 3 invalid)."""
    if status != STATUS_OK or not (wire_break_mA <= i_mA <= over_range_mA):
        if status == 1 or (i_mA == i_mA and i_mA < wire_break_mA):
            return C_WIRE_BREAK
        if status == 2 or i_mA > over_range_mA:
            return C_OVER_RANGE
        return C_BAD_READING
    return C_NONE


@inline_law
def reading_fault(y1, y3, stroke):
    """C_BAD_READING for a non-finite x1 [m] or p_L [Pa], C_STROKE for |x1| > stroke."""
    if not (math.isfinite(y1) and math.isfinite(y3)):
        return C_BAD_READING
    if abs(y1) > stroke:
        return C_STROKE
    return C_NONE


@inline_law
def command_fault(u, q):
    """C_BAD_COMMAND for a non-finite command u [V] or Q_L [m^3/s]."""
    if not (math.isfinite(u) and math.isfinite(q)):
        return C_BAD_COMMAND
    return C_NONE


@inline_law
def state_fault(X):
    """The index of the first non-finite entry of the law's state vector X, -1 when all are
    finite (an observer estimate or a controller state the law's step made NaN or inf)."""
    for i in range(X.size):
        if not math.isfinite(X[i]):
            return i
    return -1


@inline_law
def limit_command(run, u, vec):
    """The command to write: in RUN clamped to [u_min, u_max] and slew-limited against the
    last one (vec[V_U_PREV], updated); otherwise 0 V, and the slew memory restarts at 0."""
    if not run:
        vec[V_U_PREV] = 0.0
        return 0.0
    u = min(max(u, vec[V_U_MIN]), vec[V_U_MAX])
    du = vec[V_DU]
    up = vec[V_U_PREV]
    if u > up + du:
        u = up + du
    elif u < up - du:
        u = up - du
    vec[V_U_PREV] = u
    return u



@dataclass(frozen=True)
class SafetyLimits:
    """Thresholds of the safety layer (SI units; ticks are control periods; the faults they
    trip are listed in the module docstring).

    Parameters
    ----------
    stroke : float
        Stroke fault: largest measured |x1| [m].
    kb : float
        Barrier fault: the bound k_b on |z1| [m] (0: no barrier check).
    on_barrier : {'fault', 'record'}
        What reaching k_b does: latch a fault, or count it.
    wire_break_mA : float
        Wire-break fault below this loop current [mA] (NE43: 3.6 mA).
    over_range_mA : float
        Over-range fault above this loop current [mA] (NE43: 21 mA).
    max_missed : int
        Link-timeout fault after this many consecutive ticks without a reply.
    link_error_limit : float
        Link-errors fault when the leaky counter of link errors reaches this.
    link_error_decay : float
        What the link-error counter loses per tick, in [0, 1).
    overrun_limit : float
        Overrun fault when the leaky counter of overruns reaches this.
    overrun_decay : float
        What the overrun counter loses per tick, in [0, 1).
    overrun_grace : int
        Ticks at the start whose overruns are not counted towards the fault.
    heartbeat_timeout : float
        Heartbeat fault when an attached host is silent this long [s].
    u_min, u_max : float
        The command's range [V], u_min <= 0 <= u_max.
    slew_rate : float
        Largest rate of change of the command [V/s] (inf: none).
    extra : dict
        Thresholds of a plug-in's own checks (not read from the ``[rt]`` table).
    """

    stroke: float = 0.1
    kb: float = 0.0  # 0: no barrier check
    on_barrier: str = "fault"
    wire_break_mA: float = I_WIRE_BREAK_MA
    over_range_mA: float = I_OVER_RANGE_MA
    max_missed: int = 3
    link_error_limit: float = 2.5
    link_error_decay: float = 0.01
    overrun_limit: float = 10.0
    overrun_decay: float = 0.01
    overrun_grace: int = 100
    heartbeat_timeout: float = 0.5
    u_min: float = -10.0
    u_max: float = 10.0
    slew_rate: float = math.inf
    extra: dict = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self):
        positive("rt.stroke", self.stroke, "m")
        if not (self.kb >= 0 and math.isfinite(self.kb)):
            raise ParameterError(f"rt.kb must be >= 0 m, got {self.kb!r}", field="rt.kb")
        if self.on_barrier not in ("fault", "record"):
            raise ParameterError(f"rt.on_barrier must be 'fault' or 'record', got "
                                 f"{self.on_barrier!r}", field="rt.on_barrier")
        if not (isinstance(self.max_missed, int) and self.max_missed >= 1):
            raise ParameterError(f"rt.max_missed must be an integer >= 1, got "
                                 f"{self.max_missed!r}", field="rt.max_missed")
        if not (isinstance(self.overrun_grace, int) and self.overrun_grace >= 0):
            raise ParameterError(f"rt.overrun_grace must be an integer >= 0 ticks, got "
                                 f"{self.overrun_grace!r}", field="rt.overrun_grace")
        for name in ("link_error_limit", "overrun_limit", "heartbeat_timeout"):
            positive(f"rt.{name}", getattr(self, name), "")
        if not self.slew_rate > 0:  # inf: no slew limit
            raise ParameterError(f"rt.slew_rate must be > 0 V/s (inf: none), got "
                                 f"{self.slew_rate!r}", field="rt.slew_rate")
        for name in ("link_error_decay", "overrun_decay"):
            v = getattr(self, name)
            if not (0.0 <= v < 1.0):
                raise ParameterError(f"rt.{name} must be in [0, 1) per tick, got {v!r}",
                                     field=f"rt.{name}")
        if not (math.isfinite(self.u_min) and math.isfinite(self.u_max)
                and self.u_min <= 0.0 <= self.u_max and self.u_min < self.u_max):
            raise ParameterError(f"rt.u_min, rt.u_max must be finite with u_min <= 0 <= u_max,"
                                 f" got {self.u_min!r}, {self.u_max!r}", field="rt.u_min")


class Safety:
    """The state machine and the checks of one target (see the module docstring). All
    methods are called from the loop's thread; the host link calls :meth:`request` with a
    state change that the loop applies at its next tick boundary."""

    def __init__(self, limits: SafetyLimits, Ts: float):
        self.Ts = float(Ts)
        self.vec = np.zeros(NV)
        self.limits = limits
        self.state = INIT
        self.faults: list[dict] = []
        self.faults_while_latched = 0
        self.barrier_hits = 0
        self.overruns = 0
        self.missed = 0
        self.link_errors = 0
        self.host_attached = False
        self.last_heartbeat_ns = 0
        self._clear_counters()

    @property
    def limits(self) -> SafetyLimits:
        return self._limits

    @limits.setter
    def limits(self, lim: SafetyLimits) -> None:
        self._limits = lim
        v = self.vec
        v[V_U_MIN] = lim.u_min
        v[V_U_MAX] = lim.u_max
        v[V_DU] = lim.slew_rate * self.Ts
        v[V_STROKE] = lim.stroke
        v[V_KB] = lim.kb
        v[V_BARRIER_FAULT] = 1.0 if lim.on_barrier == "fault" else 0.0
        v[V_WIRE_BREAK] = lim.wire_break_mA
        v[V_OVER_RANGE] = lim.over_range_mA

    @property
    def u_prev(self) -> float:
        """The last command the limiter let through [V] (its slew memory)."""
        return float(self.vec[V_U_PREV])

    @u_prev.setter
    def u_prev(self, u: float) -> None:
        self.vec[V_U_PREV] = u

    def _clear_counters(self) -> None:
        self.missed_run = 0
        self.link_level = 0.0
        self.overrun_level = 0.0
        self.u_prev = 0.0
        self.fault_tick = -1
        self.cause = C_NONE

    # -------------------------------------------------------------- transitions
    def arm(self) -> bool:
        if self.state in (INIT, STOPPED):
            self.state = ARMED
            self._clear_counters()
            return True
        return False

    def start(self) -> bool:
        if self.state == ARMED:
            self.state = RUN
            return True
        return False

    def stop(self) -> bool:
        if self.state in (RUN, ARMED, INIT):
            self.state = STOPPED
            return True
        return False

    def reset(self) -> bool:
        """FAULT -> ARMED, the only way out of FAULT; the fault records are kept."""
        if self.state == FAULT:
            self.state = ARMED
            self._clear_counters()
            return True
        return False

    def trip(self, tick: int, cause: int, **values) -> bool:
        """Enter FAULT (latched) for ``cause`` at ``tick``; returns True (a fault)."""
        if self.state == FAULT:
            self.faults_while_latched += 1
            return True
        self.state = FAULT
        self.fault_tick = tick
        self.cause = cause
        self.faults.append({"tick": int(tick), "cause": CAUSES[cause],
                            "time_s": tick * self.Ts,
                            "values": {k: _jsonable(v) for k, v in values.items()}})
        return True

    # -------------------------------------------------------------- checks (True: a fault)
    def check_transmitters(self, tick, i0, i1, i2, s0, s1, s2) -> bool:
        lim = self.limits
        for c, (i, s) in enumerate(((i0, s0), (i1, s1), (i2, s2))):
            cause = transmitter_fault(i, s, lim.wire_break_mA, lim.over_range_mA)
            if cause != C_NONE:
                return self.trip(tick, cause, channel=CHANNELS[c], current_mA=i, status=s)
        return False

    def check_reading(self, tick, y1, y3) -> bool:
        cause = reading_fault(y1, y3, self.limits.stroke)
        if cause == C_BAD_READING:
            return self.trip(tick, C_BAD_READING, x1=y1, p_L=y3)
        if cause == C_STROKE:
            return self.trip(tick, C_STROKE, x1=y1, stroke=self.limits.stroke)
        return False

    def check_command(self, tick, u, q, X=None) -> bool:
        """A non-finite command u [V], Q_L [m^3/s], or (``X`` given) a non-finite state of the
        law (:func:`state_fault`: the first such entry of X is recorded)."""
        if command_fault(u, q) != C_NONE:
            return self.trip(tick, C_BAD_COMMAND, u=u, Q_L=q)
        if X is not None:
            i = state_fault(X)
            if i >= 0:
                return self.trip(tick, C_BAD_COMMAND, u=u, Q_L=q, state_index=int(i),
                                 state=float(X[i]))
        return False

    def io_error(self, tick, during: str, exc: BaseException) -> bool:
        """The backend's read or write (``during``) raised ``exc``: FAULT ``io_error``."""
        return self.trip(tick, C_IO_ERROR, during=during, error=_describe(exc))

    def law_error(self, tick, exc: BaseException) -> bool:
        """The law raised ``exc`` during its step: FAULT ``law_error``."""
        return self.trip(tick, C_LAW_ERROR, error=_describe(exc))

    def check_barrier(self, tick, z1) -> bool:
        kb = self.limits.kb
        if at_barrier(z1, kb):
            self.barrier_hits += 1
            if self.limits.on_barrier == "fault":
                return self.trip(tick, C_BARRIER, z1=z1, kb=kb)
        return False

    def reply_ok(self) -> None:
        self.missed_run = 0

    def reply_missed(self, tick) -> bool:
        """No valid reply for this tick: counts towards the link timeout and, like a bad
        datagram, into the link-error level."""
        self.missed += 1
        self.missed_run += 1
        if self.missed_run >= self.limits.max_missed:
            return self.trip(tick, C_LINK_TIMEOUT, missed_in_a_row=self.missed_run)
        self.link_level += 1.0
        if self.link_level >= self.limits.link_error_limit:
            return self.trip(tick, C_LINK_ERRORS, last="missed reply", level=self.link_level)
        return False

    def link_error(self, tick, what: str) -> bool:
        self.link_errors += 1
        self.link_level += 1.0
        if self.link_level >= self.limits.link_error_limit:
            return self.trip(tick, C_LINK_ERRORS, last=what, level=self.link_level)
        return False

    def overrun(self, tick, late_s: float) -> bool:
        self.overruns += 1
        if tick < self.limits.overrun_grace:
            return False
        self.overrun_level += 1.0
        if self.overrun_level >= self.limits.overrun_limit:
            return self.trip(tick, C_OVERRUN, late_s=late_s, level=self.overrun_level)
        return False

    def heartbeat(self, now_ns: int) -> None:
        self.host_attached = True
        self.last_heartbeat_ns = now_ns

    def check_heartbeat(self, tick, now_ns: int) -> bool:
        if not self.host_attached:
            return False
        silent = (now_ns - self.last_heartbeat_ns) * 1e-9
        if silent > self.limits.heartbeat_timeout:
            return self.trip(tick, C_HEARTBEAT, silent_s=silent)
        return False

    def decay(self) -> None:
        """Once per tick: the leaky counters drain."""
        lim = self.limits
        self.link_level = max(0.0, self.link_level - lim.link_error_decay)
        self.overrun_level = max(0.0, self.overrun_level - lim.overrun_decay)

    # -------------------------------------------------------------- output
    def limit(self, u: float) -> float:
        """The command to write: clamped and slew-limited in RUN, 0 V otherwise
        (:func:`limit_command`)."""
        return limit_command(self.state == RUN, u, self.vec)

    def summary(self) -> dict:
        return {"state": STATE_NAMES[self.state], "faults": list(self.faults),
                "faults_while_latched": self.faults_while_latched,
                "barrier_hits": self.barrier_hits, "overruns": self.overruns,
                "missed_replies": self.missed, "link_errors": self.link_errors}


def _describe(exc: BaseException) -> str:
    """``'ValueError: the message'``: an exception in one line for a fault record."""
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _jsonable(v):
    if isinstance(v, float) and not math.isfinite(v):
        return repr(float(v))
    if isinstance(v, int | float | str | bool) or v is None:
        return v
    try:
        f = float(v)
        return f if math.isfinite(f) else repr(f)
    except (TypeError, ValueError):
        return str(v)


__all__ = ["ARMED", "CAUSES", "C_IO_ERROR", "C_LAW_ERROR", "NV", "FAULT", "INIT", "RUN",
           "STATE_NAMES", "STOPPED", "Safety", "SafetyLimits"]


def default_limits(scenario) -> dict:
    """The safety limits of ``scenario`` as :class:`SafetyLimits` keywords: the stroke fault
    (the configured limit, else half the two-chamber cylinder's stroke, else the simulator's),
    the barrier ``kb`` of a barrier law (a fault with ``on_violation='raise'``, else recorded) and
    the command range (the bench actuator's D/A range, else +-u_max)."""
    c = scenario.controller
    plant = scenario.plant
    # the stroke fault: |x1| past the configured limit, else past the cylinder's end stop
    # (half its stroke) for the two-chamber plant, else the simulator's limit
    if plant.limits.stroke is None and plant.stroke is not None:
        stroke = plant.stroke / 2
    else:
        stroke = plant.resolved_stroke_limit
    lim = {"stroke": float(stroke)}
    kb = float(getattr(c, "kb", 0.0) or 0.0)
    lim["kb"] = kb
    barrier = bool(getattr(c, "barrier", False))
    lim["on_barrier"] = ("fault" if barrier and getattr(c, "on_violation", "raise") == "raise"
                         else "record")
    bench = scenario.bench
    if bench is not None and getattr(bench, "actuator", None) is not None:
        lo, hi = bench.actuator.dac_range
        lim["u_min"], lim["u_max"] = float(min(lo, 0.0)), float(max(hi, 0.0))
    else:
        um = float(scenario.plant.params.u_max) if hasattr(scenario.plant, "params") else 10.0
        lim["u_min"], lim["u_max"] = -um, um
    return lim
