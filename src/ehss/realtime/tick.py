"""The compiled part of one tick of the real-time target (:class:`ehss.realtime.runtime.Target`).

Everything a tick does between reading the backend and writing it that is arithmetic runs in
one compiled call, :func:`rt_tick`, over buffers allocated before RUN: the raw readings to SI
(:func:`ehss.simulation.kernel.readings_from_codes`, the scaling the simulated sensor chain
uses), the checks of the readings and of the command (:mod:`ehss.realtime.safety`'s compiled
predicates), the scenario's :func:`~ehss.simulation.kernel.control_sample` (the simulator's
own, built-in or a plug-in family's compiled copy), the output limiter, the D/A code and the
log row (:func:`~ehss.simulation.kernel.write_log`, the simulator's columns, then the
target's). The Python side of a tick is then the clock, the backend's ``poll`` and ``send``,
this one call, and the safety layer's bookkeeping (link counters, the heartbeat).

The call never changes the safety layer's state: it returns which check tripped
(:data:`K_NONE` when none), and once the command is sent the loop records the fault through
the Python method of the same check (:class:`~ehss.realtime.safety.Safety`, which calls the
same compiled predicate), so the record (tick, cause, values) has one definition. Its command
already is the one of the new state: 0 V in the tick a check trips.

:func:`rt_tick` is :func:`tick_pre`, the law, :func:`tick_post`. A law given as a Python
callable (tests wrap the compiled one to inject faults) runs through the same two compiled
halves with the law called between them from Python (:meth:`Target.run` picks the path).
"""

from __future__ import annotations

import math
from collections import namedtuple

from ehss.constraint import at_barrier
from ehss.core import layout as L
from ehss.core.jit import law, rebind
from ehss.core.slots import codes
from ehss.plant.signal_chain import dac_code
from ehss.realtime import protocol as pr
from ehss.realtime.safety import (
    C_NONE,
    V_BARRIER_FAULT,
    V_KB,
    V_OVER_RANGE,
    V_STROKE,
    V_WIRE_BREAK,
    command_fault,
    limit_command,
    reading_fault,
    state_fault,
    transmitter_fault,
)
from ehss.signals import eval_signals
from ehss.simulation.kernel import (
    WS,
    LoopVectors,
    control_sample,
    loop_of,
    readings_from_codes,
    write_log,
)

#: the target's own columns, after the simulator's (:data:`ehss.core.layout.LOG_CORE` and the
#: scenario's terms): (name, unit)
EXTRA_COLUMNS = (
    ("tick", ""), ("state", ""), ("fault_cause", ""), ("reply_missed", ""),
    ("lateness", "s"), ("compute_time", "s"), ("round_trip", "s"), ("u_cmd", "V"),
    ("param_epoch", ""), ("io_time", "s"),
)
(E_TICK, E_STATE, E_CAUSE, E_MISSED, E_LATE, E_COMPUTE, E_RTT, E_UCMD, E_EPOCH,
 E_IO) = range(len(EXTRA_COLUMNS))
NCOLS = L.NL + len(EXTRA_COLUMNS)

#: what :func:`rt_tick` returns: the check that tripped (the loop records it), or
#: K_BARRIER_HIT for |z1| >= k_b under ``on_barrier = 'record'`` (counted, no fault);
#: K_TRUTH: the bench's state fields (a simulated bench's plant, an ideal bench's readings)
#: not finite
(K_NONE, K_CODES, K_BENCH_FLAGS, K_TRANSMITTER, K_READING, K_COMMAND, K_BARRIER,
 K_BARRIER_HIT, K_TRUTH) = codes("tick_check", (
     "none", "codes", "bench_flags", "transmitter", "reading", "command", "barrier",
     "barrier_hit", "truth"))

#: slots of the tick's float vector T (the loop's own state across ticks and this tick's
#: outputs; constants ``T_<NAME>``)
TICK_T = codes("tick_vector", (
    "u_out",  # the command written [V]
    "q_out",  # its load flow [m^3/s]
    "u_prev",  # the command of the previous tick [V] (logged under a computation delay)
    "code",  # the D/A code written
    "ran",  # whether the law ran
    "y1", "y3",  # the readings x1 [m] and p_L [Pa] of this tick
    "z1",  # z1 [m]
    "channel",  # the transmitter that tripped
))
(T_U_OUT, T_Q_OUT, T_U_PREV, T_CODE, T_RAN, T_Y1, T_Y3, T_Z1, T_CHANNEL) = TICK_T
NT = len(TICK_T)


#: What a tick reads and writes that is bound once before RUN
#: (:meth:`ehss.realtime.runtime.Target.run`): the backend's A/D codes, transmitter statuses
#: and bench truth, the A/D full scale per channel (``top``), the readings vector (``rd``,
#: :data:`ehss.core.layout.RD`), the controller's state X and the logged copy Xlog, P, I, S, the
#: kernel workspace W, the safety vector (``vec``, :data:`ehss.realtime.safety.SAFETY_V`), the
#: tick vector T (:data:`TICK_T`); and the run's constants: ideal sensors, whether the bench
#: reports its truth, whether the D/A is modelled and its range and bits, the computation
#: delay in steps.
TickSetup = namedtuple("TickSetup", (
    "codes", "status", "truth", "top", "rd", "X", "Xlog", "P", "I", "S", "W", "vec", "T",
    "ideal", "truth_known", "dac_on", "dac_lo", "dac_hi", "dac_bits", "delay"))

#: The tick's inputs of this tick, slots of a float vector (``inp``, :func:`tick_inputs`; one
#: vector, written in place, costs the Python side of a tick less than a record of scalars):
#: in RUN, a reply received, the reply's flags, the sample time t [s], the tick k, the plant's
#: time of the sample tlog [s], whether a log row is kept, whether the reply was missed, the
#: lateness [s], the round trip [s], the parameter epoch.
TICK_IN = codes("tick_input", ("run", "got", "flags", "t", "k", "tlog", "log_it", "missed",
                               "late_s", "rtt_s", "epoch"))
(IN_RUN, IN_GOT, IN_FLAGS, IN_T, IN_K, IN_TLOG, IN_LOG_IT, IN_MISSED, IN_LATE_S, IN_RTT_S,
 IN_EPOCH) = TICK_IN
NIN = len(TICK_IN)


def tick_setup(**fields) -> tuple:
    """A :data:`TickSetup` as the plain tuple the compiled tick takes from Python (the compiled
    functions name its fields again, ``TickSetup(*setup)``, at no cost): numba types a plain
    tuple argument at C speed, while a named tuple costs a Python-level typing on every call
    (about 6 us) and leaves a little memory behind each time, in a loop that must not grow."""
    return tuple(TickSetup(**fields))


def tick_inputs(inp, run, got, flags, t, k, tlog, log_it, missed, late_s, rtt_s, epoch):
    """Write one tick's inputs into ``inp`` (:data:`TICK_IN`; Python side, not compiled)."""
    inp[IN_RUN] = 1.0 if run else 0.0
    inp[IN_GOT] = 1.0 if got else 0.0
    inp[IN_FLAGS] = flags
    inp[IN_T] = t
    inp[IN_K] = k
    inp[IN_TLOG] = tlog
    inp[IN_LOG_IT] = 1.0 if log_it else 0.0
    inp[IN_MISSED] = missed
    inp[IN_LATE_S] = late_s
    inp[IN_RTT_S] = rtt_s
    inp[IN_EPOCH] = epoch
    return inp


@law
def tick_pre(setup, inp):
    """The readings and their checks (``setup`` a :data:`TickSetup` as a plain tuple, see
    :func:`tick_setup`; ``inp`` this tick's :data:`TICK_IN`); returns (check, 1) when the law is
    to run (RUN, a reply, no fault), and sets T and the law's inputs mem[M_Y1], mem[M_Y3] and
    the signals at t."""
    a = TickSetup(*setup)
    T = a.T
    rd = a.rd
    T[T_RAN] = 0.0
    if not (inp[IN_RUN] != 0.0 and inp[IN_GOT] != 0.0):
        return K_NONE, 0
    flags = int(inp[IN_FLAGS])
    if a.ideal or (flags & pr.R_IDEAL) != 0:
        y1 = a.truth[L.TRUTH_X1]
        y3 = a.truth[L.TRUTH_X3]
        for c in range(L.NCH):  # mid-range loop currents: nothing for the checks to flag
            rd[L.RD_I_X + c] = 12.0
    else:
        for c in range(L.NCH):
            if not (0.0 <= a.codes[c] <= a.top[c]):
                return K_CODES, 0
        readings_from_codes(a.codes, a.P, rd)
        y1 = rd[L.RD_X1]
        y3 = rd[L.RD_P_L]
    T[T_Y1] = y1
    T[T_Y3] = y3
    if (flags & (pr.R_PLANT_LIMIT | pr.R_PLANT_NONFINITE)) != 0:
        return K_BENCH_FLAGS, 0
    vec = a.vec
    for c in range(L.NCH):
        if transmitter_fault(rd[L.RD_I_X + c], a.status[c], vec[V_WIRE_BREAK],
                             vec[V_OVER_RANGE]) != C_NONE:
            T[T_CHANNEL] = c
            return K_TRANSMITTER, 0
    if reading_fault(y1, y3, vec[V_STROKE]) != C_NONE:
        return K_READING, 0
    if a.truth_known:  # the state the bench reports (logged as the plant's): finite
        for j in range(a.truth.size):
            if not math.isfinite(a.truth[j]):
                return K_TRUTH, 0
    W = a.W
    mem = W[WS.mem]
    mem[L.M_Y1] = y1
    mem[L.M_Y3] = y3
    eval_signals(a.S, inp[IN_T], W[WS.sv0], W[WS.tmp])
    return K_NONE, 1


@law
def tick_post(check, ran, setup, inp, row):
    """The command's checks, the command to write (T[T_U_OUT], T[T_CODE]) and the log row (into
    ``row`` when inp[IN_LOG_IT]); returns the check that tripped (or ``check``, a reading's,
    from :func:`tick_pre`); ``ran``: the law ran this tick."""
    a = TickSetup(*setup)
    T = a.T
    W = a.W
    vec = a.vec
    mem = W[WS.mem]
    sv = W[WS.sv0]
    t = inp[IN_T]
    u = 0.0
    q = 0.0
    if ran:
        T[T_RAN] = 1.0
        u = mem[L.M_UP]
        q = mem[L.M_QP]
        if command_fault(u, q) != C_NONE or state_fault(a.X) >= 0:
            check = K_COMMAND
        else:
            z1 = T[T_Y1] - sv[L.SV_YD]
            T[T_Z1] = z1
            if at_barrier(z1, vec[V_KB]):
                check = K_BARRIER if vec[V_BARRIER_FAULT] != 0.0 else K_BARRIER_HIT
    run = inp[IN_RUN] != 0.0
    run_now = run and (check == K_NONE or check == K_BARRIER_HIT)
    if run_now:
        if ran:
            u_out = limit_command(True, u, vec)
            T[T_Q_OUT] = q
        else:  # a missed reply: hold the last command
            u_out = limit_command(True, T[T_U_OUT], vec)
    else:  # 0 V: valve centred
        u_out = limit_command(False, 0.0, vec)
        T[T_Q_OUT] = 0.0
    T[T_U_OUT] = u_out
    T[T_CODE] = dac_code(u_out, a.dac_lo, a.dac_hi, a.dac_bits) if a.dac_on else 0.0
    if inp[IN_LOG_IT] != 0.0:
        if not ran:  # the reference of this tick even when the law did not run
            eval_signals(a.S, t, sv, W[WS.tmp])
        Xlog = a.Xlog
        for i in range(L.NX):
            Xlog[i] = a.X[i]
        # the plant's state of the last reply received (on a missed tick: the previous one,
        # as the measured columns hold the last readings)
        io = W[WS.io]
        if a.truth_known:
            Xlog[L.X_X1] = a.truth[L.TRUTH_X1]
            Xlog[L.X_X2] = a.truth[L.TRUTH_X2]
            Xlog[L.X_X3] = a.truth[L.TRUTH_X3]
        else:  # a real bench: the measured state stands for the truth
            Xlog[L.X_X1] = mem[L.M_Y1]
            Xlog[L.X_X2] = io[L.IO_V_MEASURED]
            Xlog[L.X_X3] = mem[L.M_Y3]
        io[L.IO_Q_APPLIED] = T[T_Q_OUT]
        io[L.IO_U] = u_out if a.delay == 0 else T[T_U_PREV]
        # logged at the plant's time of the sample, t0 + (k m) dt, as the simulator logs it
        # (the law's t0 + k T_s differs by round-off)
        write_log(row, inp[IN_TLOG], Xlog, LoopVectors(sv, mem, W[WS.aux], W[WS.inj], io),
                  math.nan, math.nan, a.P, a.I)
        x = L.NL
        row[x + E_TICK] = inp[IN_K]
        row[x + E_MISSED] = inp[IN_MISSED]
        row[x + E_LATE] = inp[IN_LATE_S]
        row[x + E_RTT] = inp[IN_RTT_S]
        row[x + E_UCMD] = u_out
        row[x + E_EPOCH] = inp[IN_EPOCH]
    T[T_U_PREV] = u_out
    return check


@law
def rt_tick(setup, inp, row):
    """One tick's arithmetic (the module docstring): :func:`tick_pre`, the scenario's
    :func:`~ehss.simulation.kernel.control_sample`, :func:`tick_post`; returns the check
    that tripped (``K_*``)."""
    check, go = tick_pre(setup, inp)
    if go:
        a = TickSetup(*setup)
        W = a.W
        control_sample(inp[IN_T], a.X, W[WS.sv0], W[WS.dxs], loop_of(a.P, a.I, W))
    return tick_post(check, go == 1, setup, inp, row)


_TICKS: dict = {}


def tick_for(family):
    """:func:`rt_tick` over ``family``'s compiled ``control_sample`` (a plug-in's family gets
    its own compiled copy, cached on disk under the family's tag, like the kernel's)."""
    if family.tag == "builtin":
        return rt_tick
    fn = _TICKS.get(family.tag)
    if fn is None:
        fn = _TICKS[family.tag] = rebind(rt_tick, {"control_sample": family.control_sample},
                                         family.tag)
    return fn


__all__ = ["EXTRA_COLUMNS", "NCOLS", "NIN", "NT", "TICK_IN", "TickSetup", "rt_tick", "tick_for",
           "tick_inputs", "tick_setup", "tick_post", "tick_pre"]
