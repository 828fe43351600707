"""The batch kernel: the continuous RK4 loop of :func:`~ehss.simulation.kernel.simulate_into`
advancing ``LANES`` scenarios at once, in SIMD registers.

Why
---
One scenario's RK4 step is a chain of dependent divisions and multiplications that keeps a core
waiting on latencies (``benchmarks/bench_lanes.py``). Scenarios of one structure (same
controller, observer, modes, step count and signal terms; any parameters, gains, amplitudes,
frequencies) run the same instructions on different numbers, so the batch runner packs them
``LANES`` to a group and this kernel evaluates each law once per group with every value a vector
of scenarios: each AVX instruction does four scenarios' arithmetic, and the four registers of a
group give the core independent chains to overlap.

How, without a second copy of any law
-------------------------------------
The state of a group lives in one flat buffer ``B``: entry ``(row, lane)`` at ``row * LANES +
lane``, with every row offset a compile-time constant. :func:`lane_view` gives lane ``j`` of a
block of rows as an ordinary 1-D array (stride ``LANES``), and the stage loop calls the very
:func:`~ehss.simulation.kernel.closed_loop_rhs` of the single-run kernel on those views,
``for j in range(LANES)``. After numba inlines the laws, LLVM sees one loop over lanes whose
loads and stores are at constant distances, proves they do not overlap and vectorises it. What
makes that possible, and is why this kernel is generated per structure (:func:`lane_kernel`):

* the switch vector I is a compile-time constant of the generated kernel, so every mode dispatch
  of the laws (controller kind, observer, derivative mode, feed, plant) folds away and the lane
  loop has no branch the vectorizer cannot turn into a select;
* each signal row gets its own small compiled function, with the row's offset a constant (with a
  run-time offset LLVM cannot prove the loops free of overlap and they ran 1.6x slower); its
  sine is straight-line arithmetic (:func:`ehss.signals.sincos_cycles`), not a libm call, in
  one shared function (:func:`_sine_row`);
* the short loops (copies, the RK4 update, a sine row's term) run over
  :func:`nlanes` lanes, a count LLVM cannot see: numba leaves LLVM's SLP vectoriser off (it
  has miscompiled before), and a short loop of known length is unrolled before the loop
  vectoriser sees it, so it would stay scalar;
* only the rows of X whose derivative can be non-zero are integrated (:func:`live_rows`).

It is compiled with ``error_model="numpy"`` (a division by zero gives inf/NaN, which the
post-step check reports as a non-finite state, instead of raising). Each generated kernel is
cached on disk like every other (numba keys closures by their constants), so a structure
compiles once per machine; only the step loop and the small functions that call the row
functions compile again in each process (see ``_JIT_CALLER``; what both cost is in
``benchmarks/README.md``).

The results are the single-run kernel's bit for bit: the same laws, the same operations in the
same order (IEEE vector arithmetic rounds as scalar arithmetic does; no fast-math, no
contraction), the same signal values. ``tests/test_lanes.py`` checks it per structure.

Scope: the continuous study (``I_SAMPLED = 0``) without sensor sampling; sampled-data
scenarios, whose control instants and sensor chain are per-scenario work, run through the
single-run kernel in the batch runner's ``prange``.

What the lane count, the per-row signal functions and the rejected alternatives (512-bit
registers, FMA contraction, LLVM's SLP vectoriser) measured is in ``benchmarks/README.md``.
"""

from __future__ import annotations

import types as _pytypes
from collections import namedtuple
from functools import cache

import numpy as np
from numba import types
from numba.extending import intrinsic

from ehss.constraint import at_barrier
from ehss.core import layout as L
from ehss.core.jit import NO_NRT, inline_law, njit
from ehss.core.slots import packed

try:  # private numba API: building an array structure, for lane_view
    from numba.core import cgutils
    from numba.np.arrayobj import make_array, populate_array
except ImportError:  # fallback: lane_view slices (the same view, with the slice's clamping)
    cgutils = make_array = populate_array = None
from ehss.controllers.base import COMMON_I, COMMON_P, TERMS
from ehss.plant.dynamics import lumped_uncertainty
from ehss.signals import COL, other_term_values, sincos_cycles, sine_cycles, sine_values
from ehss.simulation import rk4
from ehss.simulation.kernel import (
    Loop,
    LoopVectors,
    closed_loop_rhs,
    controller_project,
    release,
    remember,
    write_log,
)
from ehss.simulation.step import beyond_limits, check

CI = COMMON_I.at
CP = COMMON_P.at
T = TERMS.at

LANES = 16
"""Scenarios per group: four AVX2 registers of float64 (enough independent work to hide the
latency of one RK4 stage's chain of divisions and multiplications)."""

# ----------------------------------------------------------------------------- buffer layout
#: Rows of the group buffer B (each row holds LANES values, one per scenario), by name and
#: count; the constants ``R_<NAME>`` are their first rows.
ROWS, R_S = packed("lane_rows", (
    ("x", L.NX),  # state X
    ("xs", L.NX),  # stage input state (X at stage 0, X + h k afterwards)
    ("k", L.NX),  # stage output dX (never cleared: absent blocks stay zero, as in the kernel)
    ("k1", L.NX), ("k2", L.NX), ("k3", L.NX), ("k4", L.NX),  # the four stage derivatives
    ("sv", L.NSV),  # signals at the stage time
    ("mem", L.NM),
    ("aux", L.NA),
    ("inj", L.NO),
    ("io", L.NIO),
    ("maxz1", 1),  # running max |z1| (the kernel's stats[S_MAXZ1])
    ("flag", 1),  # 1.0: the post-step check needs a closer look at this lane
    ("sc", 2),  # sin and cos of the last sine row evaluated
    ("p", L.NP),  # parameters
))
(R_X, R_XS, R_K, R_K1, R_K2, R_K3, R_K4, R_SV, R_MEM, R_AUX, R_INJ, R_IO, R_MAXZ1, R_FLAG, R_SC,
 R_P) = ROWS
# R_S, after them, the signal table (its length is the structure's, :func:`buffer_rows`): row
# r, column c at R_S + r * SIG_COLS + c; then, at R_S + NROW * SIG_COLS + r, 1.0 when sine row
# r has the frequency and phase of the sine row before it in every lane (it reuses R_SC, as
# eval_signals does)


#: A chunk of stacked scenarios as the group kernel reads them (one row per scenario): states,
#: signal tables, parameters, switches, the log rows of all scenarios and each one's first
#: row (``offsets``, one more than scenarios), the stats.
LaneChunk = namedtuple("LaneChunk", ("X", "S", "P", "I", "rows", "offsets", "stats"))

#: What the lanes' stage functions (:func:`ehss.simulation.rk4.step`) read besides the time:
#: the group buffer, the group's scenario indices, the chunk's log rows and their offsets, the
#: lane flags (Wk), the step count, the log interval and the rows each scenario may log.
LaneRun = namedtuple("LaneRun", ("B", "idx", "rows", "offsets", "Wk", "n", "every", "nlog_max"))


def workspace() -> np.ndarray:
    """The kernel workspace (:data:`ehss.simulation.kernel.WS`, for the command filters'
    start) plus one row for the lanes' running flags."""
    from ehss.simulation.kernel import NW, WCOLS

    return np.zeros((NW + 1, max(WCOLS, LANES)))


def buffer_rows(n_signal_rows: int) -> int:
    """Rows of the group buffer for a signal table of ``n_signal_rows`` rows (the table, then
    one sharing flag per row)."""
    return R_S + n_signal_rows * (L.SIG_COLS + 1)


def buffer(n_signal_rows: int) -> np.ndarray:
    """A zeroed group buffer (flat, 64-byte aligned so lane rows are whole vectors)."""
    n = buffer_rows(n_signal_rows) * LANES
    raw = np.zeros(n + 8)
    off = (-raw.ctypes.data % 64) // 8
    return raw[off : off + n]


@intrinsic
def _lane_view(typingctx, base, start, n):
    """``base[start : start + n * LANES : LANES]`` as a 1-D array view, built without the
    bounds clamping of a slice (which would hide from LLVM that consecutive lanes are
    consecutive addresses). The caller guarantees the range lies inside ``base``."""
    rettype = types.Array(types.float64, 1, "A")
    sig = rettype(base, start, n)

    def codegen(context, builder, sig, args):
        ary = make_array(sig.args[0])(context, builder, args[0])
        out = make_array(sig.return_type)(context, builder)
        populate_array(
            out,
            data=builder.gep(ary.data, [args[1]]),
            shape=cgutils.pack_array(builder, [args[2]]),
            strides=cgutils.pack_array(builder, [context.get_constant(types.intp, 8 * LANES)]),
            itemsize=context.get_constant(types.intp, 8),
            meminfo=None,
        )
        return out._getvalue()

    return sig, codegen


@inline_law
def _lane_slice(base, start, n):
    """:func:`lane_view`'s fallback where numba lacks ``make_array``: the same elements, as a
    slice (whose bounds clamping LLVM cannot see through, so slower)."""
    return base[start : start + n * LANES : LANES]


lane_view = _lane_slice if make_array is None else _lane_view
"""``base[start : start + n * LANES : LANES]`` as a 1-D array view (see :func:`_lane_view`)."""


@inline_law
def nlanes(B, brows):
    """LANES, as the length of a group buffer of ``brows`` rows over its row count: a number
    LLVM cannot see. A loop over lanes with a known, small trip count and a small body is fully
    unrolled before the loop vectoriser runs, and numba keeps LLVM's SLP vectoriser (which
    would vectorise the unrolled code) off, so such loops would stay scalar; over
    ``range(nlanes(B, brows))`` they are vectorised, behind a runtime overlap check. (Loops with
    large bodies, the stage and the sine rows, keep ``range(LANES)``: LLVM proves them free of
    overlap at compile time.)"""
    return B.shape[0] // brows


def live_rows(scenario) -> tuple:
    """The rows of X a scenario integrates: those whose derivative can be non-zero (the plant,
    and the rows its observer, controller, chamber and spool blocks declare). The single-run
    kernel integrates its first ``I[I_NXA]`` rows; the other rows among them have a derivative
    of exactly zero, so X + h * 0 = X there and skipping them changes no bit."""
    live = {L.X_X1, L.X_X2, L.X_X3}
    if scenario.observer is not None:
        live |= set(scenario.observer.state_rows())
    live |= set(scenario.controller.state_rows())
    if scenario.plant.model == "two_chamber":
        live |= {L.X_P1, L.X_P2}
        if scenario.plant.chambers.fluid.cavitation:
            live |= {L.X_VC1, L.X_VC2}
    if scenario.plant.spool is not None:
        live |= {L.X_SP, L.X_DSP}
    return tuple(sorted(live))


_JIT = {"cache": True, "error_model": "numpy", "nogil": True, **NO_NRT}
# For the functions that call other generated functions: numba keys a closure's cache entry on
# its captured values, and a captured dispatcher pickles differently in every process, so such
# an entry would never be found again and each process would add one more to the disk. These are
# small (calls and the step loop; the laws they call come from the cache) and compile each time.
_JIT_CALLER = {**_JIT, "cache": False}


@njit(**_JIT)
def _sine_row(B, o, t):
    """sin and cos of the sine row at offset o of a group buffer, for every lane, into R_SC
    (what :func:`ehss.signals.eval_signals` computes for a sine row)."""
    for j in range(LANES):
        sn, cs = sincos_cycles(sine_cycles(B[o + COL.b * LANES + j], B[o + COL.c * LANES + j], t))
        B[R_SC * LANES + j] = sn
        B[(R_SC + 1) * LANES + j] = cs


@inline_law
def _sine_term(B, j, ch, o, sn, cs):
    """Lane j's sine term (the row at offset o, with its sin sn and cos cs) into SV."""
    if ch == L.SIG_REF:
        v, d1, d2, d3 = sine_values(B[o + COL.a * LANES + j], B[o + COL.b * LANES + j], sn, cs)
        _add_reference(B, j, v, d1, d2, d3)
    else:
        B[(R_SV + ch) * LANES + j] += B[o + COL.a * LANES + j] * sn


@njit(**_JIT)
def _nothing(t, B):
    return


def _in_turn(fns: list):
    """One compiled function calling ``fns(t, B)`` in order: a call of up to eight per level,
    so that n functions compile with O(n) work (numba links a callee's code into its caller,
    and a chain of n calls would hold n (n + 1) / 2 of them)."""
    while len(fns) > 8:
        fns = [_in_turn(fns[i : i + 8]) for i in range(0, len(fns), 8)]
    f0, f1, f2, f3, f4, f5, f6, f7 = list(fns) + [_nothing] * (8 - len(fns))

    @njit(**_JIT_CALLER)
    def calls(t, B):
        f0(t, B)
        f1(t, B)
        f2(t, B)
        f3(t, B)
        f4(t, B)
        f5(t, B)
        f6(t, B)
        f7(t, B)

    return calls


@inline_law
def _add_reference(B, j, v, d1, d2, d3):
    """Lane j's reference term into SV (as :func:`ehss.signals.add_term` does for SIG_REF, at
    offsets the vectoriser can see are constant)."""
    B[(R_SV + L.SV_YD) * LANES + j] += v
    B[(R_SV + L.SV_DYD) * LANES + j] += d1
    B[(R_SV + L.SV_DDYD) * LANES + j] += d2
    B[(R_SV + L.SV_DDDYD) * LANES + j] += d3


def structure_key(I: np.ndarray, S: np.ndarray, live: tuple = (), family: str = "builtin"
                  ) -> tuple:
    """What a generated kernel is specialised on: the switches the laws read (not the step
    count, log interval, control period, delay or sensor noise keys, which the kernel reads at
    run time or the continuous loop does not use), the kind and channel of every signal row,
    the live rows of X (:func:`live_rows`) and the compiled family of the laws
    (:mod:`ehss.simulation.family`)."""
    sw = [int(v) for v in I]
    for i in (L.I_NSTEPS, L.I_LOG_EVERY, L.I_M, L.I_DELAY, L.I_KEY_X, L.I_KEY_P1, L.I_KEY_P2):
        sw[i] = 0
    kinds = [int(v) for v in S[:, 1]]
    while kinds and kinds[-1] == L.SK_NONE:  # padding rows of a stacked table
        kinds.pop()
    chans = tuple(int(S[r, COL.channel]) if kinds[r] != L.SK_NONE else 0 for r in range(len(kinds)))
    return tuple(sw), tuple(kinds), chans, tuple(live), family


def eligible(I: np.ndarray) -> bool:
    """Whether a scenario with switches I can run in a lane group."""
    return int(I[L.I_SAMPLED]) == 0 and int(I[L.I_SENSORS]) == 0


@cache
def lane_kernel(key: tuple):
    """The group kernel for one structure (a :func:`structure_key`): built by
    :func:`_build` with this module's laws, or, for a plug-in family, by a copy of
    :func:`_build` whose globals name the family's compiled loop functions."""
    tag = key[4]
    if tag == "builtin":
        return _build(key)
    from ehss.simulation.family import by_tag

    fns = by_tag(tag).overrides
    g = dict(globals())
    for name in ("closed_loop_rhs", "controller_project"):
        if name in fns:
            g[name] = fns[name]
    build = _pytypes.FunctionType(_build.__code__, g, "_build")
    return build(key)


def _build(key: tuple):
    SW, KINDS, CHANS, LIVE, TAG = key
    NROW = len(KINDS)
    NXA = SW[L.I_NXA]
    BROWS = buffer_rows(NROW)
    # numba keys a closure's disk-cache entry on its code and captured values, not its
    # globals: the functions that reach a law capture FAMILY, so two families never share one
    FAMILY = int(TAG, 16) if TAG != "builtin" else 0

    @njit(**_JIT)
    def stage(t, B):
        """The closed loop of every lane at (t, XS, SV) into K, AUX, INJ, IO."""
        if FAMILY < 0:
            return
        for j in range(LANES):
            closed_loop_rhs(
                t,
                lane_view(B, R_XS * LANES + j, L.NX),
                lane_view(B, R_SV * LANES + j, L.NSV),
                lane_view(B, R_K * LANES + j, L.NX),
                Loop(lane_view(B, R_P * LANES + j, L.NP), SW,
                     lane_view(B, R_MEM * LANES + j, L.NM),
                     lane_view(B, R_AUX * LANES + j, L.NA),
                     lane_view(B, R_INJ * LANES + j, L.NO),
                     lane_view(B, R_IO * LANES + j, L.NIO)),
            )

    @njit(**_JIT)
    def clear_signals(t, B):
        for i in range(L.NSV):
            for j in range(nlanes(B, BROWS)):
                B[(R_SV + i) * LANES + j] = 0.0

    def signal_row(r):
        """Signal row r's term into SV, its kind, channel and offsets constants of the
        generated code (so that its loops over lanes vectorise; with the row's offset a run-time
        value they do not). The sin and cos of a sine row come from the one compiled
        :func:`_sine_row`."""
        kind = KINDS[r]
        ch = CHANS[r]
        o = (R_S + r * L.SIG_COLS) * LANES
        shared = (R_S + NROW * L.SIG_COLS + r) * LANES

        @njit(**_JIT)
        def row(t, B):
            if kind == L.SK_NONE:
                return
            if kind == L.SK_SINE:
                if B[shared] == 0.0:  # not the sin and cos of the sine row before
                    _sine_row(B, o, t)
                for j in range(nlanes(B, BROWS)):
                    _sine_term(B, j, ch, o, B[R_SC * LANES + j], B[(R_SC + 1) * LANES + j])
            elif ch == L.SIG_REF:
                for j in range(LANES):
                    v, d1, d2, d3 = other_term_values(
                        kind, B[o + COL.a * LANES + j], B[o + COL.b * LANES + j],
                        B[o + COL.c * LANES + j], B[o + COL.d * LANES + j],
                        B[o + COL.e * LANES + j], t,
                    )
                    _add_reference(B, j, v, d1, d2, d3)
            else:
                for j in range(LANES):
                    v, _d1, _d2, _d3 = other_term_values(
                        kind, B[o + COL.a * LANES + j], B[o + COL.b * LANES + j],
                        B[o + COL.c * LANES + j], B[o + COL.d * LANES + j],
                        B[o + COL.e * LANES + j], t,
                    )
                    B[(R_SV + ch) * LANES + j] += v

        return row

    table = _in_turn([clear_signals] + [signal_row(r) for r in range(NROW)])

    @njit(**_JIT_CALLER)
    def signals(t, B):
        """:func:`ehss.signals.eval_signals` of every lane at t into SV: row by row, in order,
        with the same functions (and the same reuse of a sine's sin and cos)."""
        table(t, B)

    @inline_law
    def keep(B, rk):
        """Copy the stage output K to the stage derivative rows rk (after the last stage)."""
        for i in LIVE:
            for j in range(nlanes(B, BROWS)):
                B[(rk + i) * LANES + j] = B[(R_K + i) * LANES + j]

    @inline_law
    def keep_advance(B, rk, h):
        """Copy the stage output K to the stage derivative rows rk and set the next stage's
        input XS = X + h K over the live rows."""
        for i in LIVE:
            for j in range(nlanes(B, BROWS)):
                kv = B[(R_K + i) * LANES + j]
                B[(rk + i) * LANES + j] = kv
                B[(R_XS + i) * LANES + j] = rk4.stage_input(B[(R_X + i) * LANES + j], h, kv)

    @inline_law
    def update(B, dt):
        """The RK4 update of X (:func:`ehss.simulation.rk4.increment`)."""
        for i in LIVE:
            for j in range(nlanes(B, BROWS)):
                B[(R_X + i) * LANES + j] += rk4.increment(
                    dt, B[(R_K1 + i) * LANES + j], B[(R_K2 + i) * LANES + j],
                    B[(R_K3 + i) * LANES + j], B[(R_K4 + i) * LANES + j])

    @inline_law
    def remember_lanes(t, B):
        """What numeric derivatives and the velocity difference need, at the major step: the
        kernel's :func:`~ehss.simulation.kernel.remember` for every lane."""
        for j in range(nlanes(B, BROWS)):
            remember(lane_view(B, R_MEM * LANES + j, L.NM), t,
                     lane_view(B, R_AUX * LANES + j, L.NA), B[(R_X + L.X_X1) * LANES + j],
                     lane_view(B, R_IO * LANES + j, L.NIO))

    @inline_law
    def release_lanes(B):
        """The kernel's :func:`~ehss.simulation.kernel.release` for every lane."""
        for j in range(nlanes(B, BROWS)):
            release(lane_view(B, R_MEM * LANES + j, L.NM))

    @njit(**_JIT)
    def screen(B):
        """Vectorised part of the post-step check: running max |z1| and whether a lane may
        have failed (non-finite state, a state past its limit, |z1| >= k_b: the kernel's own
        predicates); returns the number of flagged lanes, which
        :func:`ehss.simulation.kernel.check` then examines."""
        count = 0  # an integer sum: LLVM vectorises it (a float sum it may not reorder)
        for j in range(LANES):
            nan = 0.0
            for i in LIVE:  # (the other rows are the finite constants of X0)
                nan += B[(R_X + i) * LANES + j] * 0.0  # NaN if any state is inf or NaN
            x1 = B[(R_X + L.X_X1) * LANES + j]
            z1 = abs(x1 - B[(R_SV + L.SV_YD) * LANES + j])
            kb = B[(R_P + CP.count_bound) * LANES + j]
            # | not 'or': no short-circuit branches, so the loop vectorises
            broken = (nan != 0.0) | beyond_limits(
                x1, B[(R_X + L.X_X2) * LANES + j], B[(R_X + L.X_X3) * LANES + j],
                B[(R_P + L.P_X1LIM) * LANES + j], B[(R_P + L.P_X2LIM) * LANES + j],
                B[(R_P + L.P_X3LIM) * LANES + j])
            m = B[R_MAXZ1 * LANES + j]
            # as _check: the max is not updated by a step that ends the run as broken
            whole = not broken
            B[R_MAXZ1 * LANES + j] = z1 if (z1 > m) & whole else m
            bad = broken | at_barrier(z1, kb)
            B[R_FLAG * LANES + j] = 1.0 if bad else 0.0
            count += 1 if bad else 0
        return count

    @njit(**_JIT)
    def clamp(B):
        if FAMILY < 0:
            return
        for j in range(LANES):
            controller_project(SW[CI.kind], lane_view(B, R_X * LANES + j, L.NX),
                               lane_view(B, R_P * LANES + j, L.NP), SW)

    @inline_law
    def lane_stage(c, s, t, dt):
        """Stage s (:func:`ehss.simulation.rk4.step`) of every lane: its input (XS = X over
        the live rows at stage 0, X + h K afterwards, keeping K as k_s; the signals at t + dt/2
        before stage 1 and at t + dt before stage 3), then the closed loop."""
        B = c.B
        if s == 0:
            for r in LIVE:
                for j in range(nlanes(B, BROWS)):
                    B[(R_XS + r) * LANES + j] = B[(R_X + r) * LANES + j]
        elif s == 1:
            signals(rk4.stage_time(1, t, dt), B)
            keep_advance(B, R_K1, rk4.stage_offset(1, dt))
        elif s == 2:
            keep_advance(B, R_K2, rk4.stage_offset(2, dt))
        else:
            keep_advance(B, R_K3, rk4.stage_offset(3, dt))
            signals(rk4.stage_time(3, t, dt), B)
        stage(rk4.stage_time(s, t, dt), B)

    @inline_law
    def lane_major(c, t, m):
        """After the first stage: the log rows of the running lanes (at the kernel's log
        steps), then :func:`remember_lanes`. ``m`` = (end the run, k, step of the next log row,
        rows logged)."""
        _end, k, next_log, nlog = m
        B = c.B
        Wk = c.Wk
        F = Wk.shape[0] - 1
        if k == next_log or k == c.n:
            next_log += c.every
            for j in range(LANES):
                if Wk[F, j] != 1.0:
                    continue
                i = c.idx[j]
                if nlog < c.nlog_max:
                    Xj = lane_view(B, R_X * LANES + j, L.NX)
                    Pj = lane_view(B, R_P * LANES + j, L.NP)
                    io = lane_view(B, R_IO * LANES + j, L.NIO)
                    d1, d2 = lumped_uncertainty(Xj, lane_view(B, R_K * LANES + j, L.NX),
                                                io[L.IO_Q_APPLIED], Pj)
                    v = LoopVectors(lane_view(B, R_SV * LANES + j, L.NSV),
                                    lane_view(B, R_MEM * LANES + j, L.NM),
                                    lane_view(B, R_AUX * LANES + j, L.NA),
                                    lane_view(B, R_INJ * LANES + j, L.NO), io)
                    write_log(c.rows[c.offsets[i] + nlog], t, Xj, v, d1, d2, Pj, SW)
            if nlog < c.nlog_max:
                nlog += 1
        end = k == c.n
        if not end:
            remember_lanes(t, B)
        return end, k, next_log, nlog

    @inline_law
    def lane_update(c, dt):
        keep(c.B, R_K4)
        update(c.B, dt)

    @njit(**_JIT)
    def finish(i, j, B, X, stats, status, k, nlog):
        """Hand lane j's outcome back to scenario i (as :func:`simulate_into` leaves it)."""
        for r in range(L.NX):
            X[i, r] = B[(R_X + r) * LANES + j]
        m = B[R_MAXZ1 * LANES + j]
        if m > stats[i, L.S_MAXZ1]:
            stats[i, L.S_MAXZ1] = m
        stats[i, L.S_STATUS] = status
        stats[i, L.S_STEP] = k
        stats[i, L.S_NLOG] = nlog

    @njit(**_JIT_CALLER)
    def run(t0, ch, idx, B, Wk):
        """Run scenarios ``idx`` (LANES indices into the stacked arrays of the chunk ``ch``, a
        :data:`LaneChunk`; an index may repeat to fill the group, only its first lane reports)
        from t0 for I[i, I_NSTEPS] steps, writing logs, stats and the final state as
        :func:`simulate_into` does; B the group buffer (:func:`buffer`), Wk the workspace
        (:func:`workspace`)."""
        X = ch.X
        S = ch.S
        P = ch.P
        I = ch.I  # noqa: E741 (the switch vector's name throughout ehss)
        rows = ch.rows
        offsets = ch.offsets
        stats = ch.stats
        dt = P[idx[0], L.P_DT]
        n = I[idx[0], L.I_NSTEPS]
        every = I[idx[0], L.I_LOG_EVERY]
        nlog_max = offsets[idx[0] + 1] - offsets[idx[0]]
        for v in range(B.shape[0]):
            B[v] = 0.0
        # lane state in Wk[F]: 1 running, 0 stopped (reported), -1 a repeated index (filler)
        F = Wk.shape[0] - 1
        alive = 0
        for j in range(LANES):
            first = j == 0 or idx[j] != idx[j - 1]
            Wk[F, j] = 1.0 if first else -1.0
            if first:
                alive += 1
        for j in range(LANES):
            i = idx[j]
            if Wk[F, j] != 1.0:
                continue
            for c in range(L.NS):
                stats[i, c] = 0.0
            stats[i, L.S_FIRSTVIOL] = -1.0  # (the command filters were started by the chunk)
        for j in range(LANES):
            i = idx[j]
            for r in range(L.NX):
                B[(R_X + r) * LANES + j] = X[i, r]
            for r in range(L.NP):
                B[(R_P + r) * LANES + j] = P[i, r]
            for r in range(NROW):
                for c in range(L.SIG_COLS):
                    B[(R_S + r * L.SIG_COLS + c) * LANES + j] = S[i, r, c]
            B[R_FLAG * LANES + j] = 0.0
        # sine rows that reuse the previous sine row's sin and cos in every lane
        last = -1
        for r in range(NROW):
            if KINDS[r] != L.SK_SINE:
                continue
            same = last >= 0
            for j in range(LANES):
                i = idx[j]
                if S[i, r, COL.b] != S[i, last, COL.b] or S[i, r, COL.c] != S[i, last, COL.c]:
                    same = False
            B[(R_S + NROW * L.SIG_COLS + r) * LANES] = 1.0 if same else 0.0
            last = r
        signals(t0, B)
        nlog = 0
        next_log = 0
        k = 0
        # XS = X once: the rows outside LIVE never change, so only LIVE is copied per step
        for r in range(L.NX):
            for j in range(LANES):
                B[(R_XS + r) * LANES + j] = B[(R_X + r) * LANES + j]
        c = LaneRun(B, idx, rows, offsets, Wk, n, every, nlog_max)
        while True:
            t = t0 + k * dt
            # the stages of ehss.simulation.rk4.step, as the kernel's continuous loop takes them
            end, _k, next_log, nlog = rk4.step(lane_stage, lane_major, lane_update, c, t, dt, 0,
                                                (False, k, next_log, nlog))
            if end:
                break
            release_lanes(B)
            clamp(B)
            k += 1
            if screen(B) > 0:
                for j in range(LANES):
                    if Wk[F, j] != 1.0 or B[R_FLAG * LANES + j] == 0.0:
                        continue
                    i = idx[j]
                    status = check(lane_view(B, R_X * LANES + j, L.NX), t0 + k * dt,
                                    lane_view(B, R_SV * LANES + j, L.NSV),
                                    lane_view(B, R_P * LANES + j, L.NP), SW, stats[i], NXA)
                    if status != L.ST_OK:
                        finish(i, j, B, X, stats, status, k, nlog)
                        Wk[F, j] = 0.0
                        alive -= 1
                if alive == 0:
                    return
        for j in range(LANES):
            if Wk[F, j] == 1.0:
                finish(idx[j], j, B, X, stats, L.ST_OK, k, nlog)

    return run

