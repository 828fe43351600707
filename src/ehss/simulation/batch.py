"""Many scenarios at once: vectorised across scenarios, in parallel over threads, results or
metrics streamed chunk by chunk.

:func:`simulate_batch` packs a chunk of scenarios into stacked arrays and runs them two ways,
both made of the very laws :func:`~ehss.simulation.simulate` runs:

* scenarios of one structure (the same controller, observer, modes, plant model, signal terms,
  dt, duration and log rate; any parameter values) go :data:`~ehss.simulation.lanes.LANES` at
  a time through the lane kernel of :mod:`ehss.simulation.lanes`, which evaluates the single-run
  kernel's ``closed_loop_rhs`` on all of them in SIMD registers, the groups on a pool of
  threads;
* the rest (sampled-data runs, structures with few scenarios) run once per scenario through
  the single-run loop of :func:`~ehss.simulation.kernel.simulate_into` itself (the compiled
  function :func:`ehss.simulate` calls, which releases the GIL) on a pool of threads. A
  compiled ``prange`` driver around that loop would compute the same and cost a compilation
  of its own per family and mode (about 2.5 s each, cold) for nothing: a scenario runs for
  milliseconds at least, a call from Python costs microseconds.

Each scenario's log becomes a :class:`~ehss.simulation.result.Result` (or only its metrics,
:func:`ehss.compute_metrics`). There is no second copy of any law: a batch result equals the
single-run result of the same scenario bit for bit, whatever the path, the group it shares,
the number of threads or the chunking (``tests/test_batch.py``, ``tests/test_lanes.py``).

Scenarios may differ in anything: parameters, uncertainties, gains, controllers, observers,
references (signal tables of different lengths are padded with ``SK_NONE`` rows, which the kernel
skips), durations, steps and log rates (each scenario gets a log of its own length).

Memory stays bounded by a chunk: the logs of one chunk live in one buffer (``chunk_size``
scenarios, by default as many as fit in :data:`CHUNK_BYTES`), and with ``out`` every chunk is
written to disk and dropped before the next one runs.

The chunks streamed to ``out`` (their files, the manifest) and the loaders that read them back
are :mod:`ehss.simulation.batch_store`.

Load balancing: lane groups and the single-run scenarios of a chunk go to the thread pool
longest first (by their step count), each thread taking the next as it finishes one, so
scenarios of different lengths keep both cores busy.
"""

from __future__ import annotations

import math
import os
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numba
import numpy as np

import ehss.simulation.lanes as _lanes
from ehss.controllers.base import COMMON_I, DERIV
from ehss.core import layout as L
from ehss.core.notice import compiling, will_compile
from ehss.errors import ParameterError
from ehss.metrics import compute_metrics
from ehss.simulation.batch_store import (
    COMPUTED_METRICS,
    INT_COLUMNS,
    BatchResults,
    chunk_file_entry,
    concat_tables,
    metrics_frame,
    metrics_table,
    read_metrics_chunk,
    resumable_chunks,
    scenarios_digest,
    write_manifest,
    write_metrics_chunk,
    write_results_chunk,
)
from ehss.simulation.family import by_tag, kernels_for, loops_for
from ehss.simulation.kernel import NW, WCOLS, workspace
from ehss.simulation.result import Result
from ehss.simulation.scenario import Scenario
from ehss.simulation.simulator import (
    STATUS_NAMES,
    build_result,
    check_initial_constraint,
    compiled_loop,
    failure_message,
)

__all__ = [
    "CHUNK_BYTES",
    "CHUNK_STEPS",
    "LANES_MIN_STEPS",
    "Chunk",
    "chunk_bounds",
    "log_rows",
    "simulate_batch",
]

#: Default memory budget of one chunk's log buffer [bytes] (sets the default ``chunk_size``).
CHUNK_BYTES = 64 * 2**20

#: Default work budget of one chunk [integration steps, all its scenarios together]: about
#: 4-10 s on two cores (``benchmarks/README.md``), so that a kill of a streamed batch loses at
#: most that much (``resume=True`` continues after the last whole chunk).
CHUNK_STEPS = 200_000_000

#: With ``lanes=None`` (auto), a structure runs in lane groups when the chunk holds at least
#: ``lanes.LANES`` of its scenarios and the chunk or the whole batch this many integration
#: steps of it in all. Smaller batches
#: are not worth the first compilation of a group kernel (once per structure and machine: it
#: is cached on disk); larger ones save three quarters of every run (``benchmarks/README.md``
#: has both figures).
LANES_MIN_STEPS = 20_000_000

_ROW_BYTES = L.NL * 8

def _padded_zeros(shape: tuple[int, ...], dtype=np.float64) -> np.ndarray:
    """Zeros whose base address and rows (the last axis) start on a 64-byte cache line.

    Each thread writes its scenario's state row X[i] at every step; rows sharing a cache line
    with another thread's row would be invalidated back and forth (false sharing, measured:
    1.5x instead of 2x on two threads with unpadded 20-entry rows). The returned array has the
    last axis padded to a whole number of cache lines; the kernel only uses its first entries.
    """
    item = np.dtype(dtype).itemsize
    per_line = 64 // item
    width = -(-shape[-1] // per_line) * per_line
    full = (*shape[:-1], width)
    count = int(np.prod(full))
    buf = np.zeros(count + per_line, dtype=dtype)
    off = (-buf.ctypes.data % 64) // item
    return buf[off : off + count].reshape(full)


# ----------------------------------------------------------------------------- validation
def _check_window(window) -> tuple[float, float] | None:
    if window is None:
        return None
    try:
        t0, t1 = (float(w) for w in window)
    except (TypeError, ValueError):
        raise ParameterError(
            f"window must be a pair (t0, t1) of times [s], got {window!r}", field="window",
            value=window,
        ) from None
    if not (math.isfinite(t0) and math.isfinite(t1)) or t0 > t1:
        raise ParameterError(
            f"window must be finite with t0 <= t1, got ({t0!r}, {t1!r})", field="window",
            value=window,
        )
    return t0, t1


def _check_scenarios(scenarios, window) -> list[Scenario]:
    if isinstance(scenarios, Scenario):
        raise ParameterError(
            "simulate_batch() expects a sequence of Scenarios; for one scenario use "
            "ehss.simulate(scenario) or pass [scenario]", field="scenarios",
        )
    try:
        items = list(scenarios)
    except TypeError:
        raise ParameterError(
            f"simulate_batch() expects a sequence of Scenarios, got {type(scenarios).__name__}",
            field="scenarios",
        ) from None
    for k, sc in enumerate(items):
        if not isinstance(sc, Scenario):
            raise ParameterError(
                f"scenarios[{k}] is a {type(sc).__name__}, not a Scenario", field=f"scenarios[{k}]",
                value=sc,
            )
        if window is not None:
            start, end = sc.sim.t0, sc.sim.t0 + sc.sim.duration
            if window[1] < start or window[0] > end:
                raise ParameterError(
                    f"window {window} does not overlap scenarios[{k}] (t = [{start!r}, {end!r}] "
                    "s); choose a window inside every scenario's run", field="window",
                    value=window,
                )
        if sc.controller.barrier and sc.initial.x1 is not None:
            try:
                check_initial_constraint(sc, sc.initial_state())
            except ParameterError as exc:
                raise ParameterError(
                    f"scenarios[{k}]: {exc}", field=f"scenarios[{k}].{exc.field}", value=exc.value
                ) from None
    return items


def _check_threads(threads) -> int | None:
    if threads is None:
        return None
    top = numba.config.NUMBA_NUM_THREADS
    if isinstance(threads, bool) or not isinstance(threads, int | np.integer) or not (
        1 <= threads <= top
    ):
        raise ParameterError(
            f"threads must be an integer from 1 to {top} (numba's NUMBA_NUM_THREADS), got "
            f"{threads!r}", field="threads", value=threads,
        )
    return int(threads)


def _coarse_key(sc: Scenario) -> tuple:
    """What every scenario of a lane group shares, read without packing: the compiled family,
    start, step, step count and log interval (a lane group's structure refines it)."""
    return (kernels_for(sc).tag, sc.sim.t0, sc.sim.dt, sc.sim.steps, sc.sim.log_every)


def log_rows(sc: Scenario) -> int:
    """Rows of the kernel log of ``sc`` (as :func:`ehss.simulate` allocates them)."""
    return sc.sim.steps // sc.sim.log_every + 2


# ----------------------------------------------------------------------------- one chunk
class Chunk:
    """The stacked kernel arrays of some scenarios and the outputs of their runs."""

    def __init__(self, scenarios: Sequence[Scenario], first: int):
        n = len(scenarios)
        self.scenarios = scenarios
        self.first = first
        packed = [sc.pack() for sc in scenarios]
        nrows = max((p[2].shape[0] for p in packed), default=0)
        self.P = np.zeros((n, L.NP))
        self.I = np.zeros((n, L.NI), dtype=np.int64)
        self.S = np.zeros((n, nrows, L.SIG_COLS))  # zero rows are SK_NONE: skipped
        self.X = _padded_zeros((n, L.NX))  # rows of whole cache lines: no false sharing
        self.t0 = np.zeros(n)
        for k, ((P, I, S, X0), sc) in enumerate(zip(packed, scenarios, strict=True)):
            self.P[k] = P
            self.I[k] = I
            self.S[k, : S.shape[0]] = S
            self.X[k, : L.NX] = X0
            self.t0[k] = sc.sim.t0
        sizes = np.array([log_rows(sc) for sc in scenarios], dtype=np.int64)
        self.offsets = np.zeros(n + 1, dtype=np.int64)
        self.offsets[1:] = np.cumsum(sizes)
        self.rows = np.zeros((int(self.offsets[-1]), L.NL))
        self.stats = _padded_zeros((n, L.NS))
        self.walls = np.zeros(n)  #: each scenario's kernel time [s] (a lane group's share)
        self.cost = self.I[:, L.I_NSTEPS].astype(np.float64)
        # method 'radau': the stiff integrator, one scenario per thread (see run())
        self.solvers: dict[int, Any] = {}
        for k, sc in enumerate(scenarios):
            if sc.sim.method == "radau":
                from ehss.simulation.radau import RadauRun

                self.solvers[k] = RadauRun(kernels_for(sc), sc)
        W = workspace()
        for k, sc in enumerate(scenarios):  # the command filters' start, as simulate() does
            if k in self.solvers:
                continue  # RadauRun.simulate_into starts them itself
            if self.I[k, COMMON_I.at.derivative] == DERIV.filter:
                kernels_for(sc).init_command_filters(float(self.t0[k]), self.X[k], self.S[k],
                                                     self.P[k], self.I[k], W)

    def lane_groups(self, mode: bool | None, batch_steps: dict | None = None
                    ) -> tuple[list[tuple[tuple, np.ndarray]], np.ndarray]:
        """Split the chunk into groups of :data:`~ehss.simulation.lanes.LANES` scenarios of one
        structure, start time, dt, step count and log interval (the last group of a structure
        filled up by repeating its last scenario) and the scenarios left to the single-run
        kernel. ``mode``: False, no groups; True, every eligible scenario; None (auto), the
        structures with at least LANES scenarios in the chunk and LANES_MIN_STEPS steps in the
        chunk, or in the whole batch (``batch_steps``: steps by :func:`_coarse_key`; the group
        kernel compiles once, so its worth is the batch's, not one chunk's)."""
        n = len(self.scenarios)
        if mode is False:
            return [], np.array([k for k in range(n) if k not in self.solvers], dtype=np.int64)
        buckets: dict[tuple, list[int]] = {}
        for k in range(n):
            if not _lanes.eligible(self.I[k]) or k in self.solvers:
                continue
            sc = self.scenarios[k]
            sk = _lanes.structure_key(self.I[k], self.S[k], _lanes.live_rows(sc),
                                      kernels_for(sc).tag)
            key = (sk, float(self.t0[k]),
                   float(self.P[k, L.P_DT]), int(self.I[k, L.I_NSTEPS]),
                   int(self.I[k, L.I_LOG_EVERY]))
            buckets.setdefault(key, []).append(k)
        groups = []
        grouped = np.zeros(n, dtype=bool)
        for key, ks in buckets.items():
            steps = len(ks) * key[3]
            if batch_steps is not None:
                steps = max(steps, batch_steps.get(_coarse_key(self.scenarios[ks[0]]), 0))
            if mode is None and (len(ks) < _lanes.LANES or steps < LANES_MIN_STEPS):
                continue
            for a in range(0, len(ks), _lanes.LANES):
                part = ks[a : a + _lanes.LANES]
                part = part + [part[-1]] * (_lanes.LANES - len(part))
                groups.append((key[0], np.array(part, dtype=np.int64)))
            grouped[ks] = True
        grouped[list(self.solvers)] = True  # not groups, not single RK4 runs either
        return groups, np.flatnonzero(~grouped).astype(np.int64)

    def run(self, mode: bool | None = None,
            finished: Callable[[list[int]], None] | None = None,
            batch_steps: dict | None = None) -> None:
        """Run every scenario: the lane groups (:mod:`ehss.simulation.lanes`) on a pool of
        ``numba.get_num_threads()`` threads, then the rest through the loop of
        :func:`simulate_into` on the same number of threads. Either way each scenario's outputs
        are the single-run kernel's.

        ``finished(ks)`` is called in this thread with the scenarios of each group or single
        run as it completes, so their Python post-processing (metrics,
        Results) overlaps the groups still running instead of leaving a core idle after."""
        workers = numba.get_num_threads()
        groups, rest = self.lane_groups(mode, batch_steps)
        if groups:
            kernels = {key: _lanes.lane_kernel(key) for key, _ in groups}

            def args(key, idx):
                chunk = _lanes.LaneChunk(self.X, self.S, self.P, self.I, self.rows,
                                         self.offsets, self.stats)
                return (self.t0[idx[0]], chunk, idx, _lanes.buffer(len(key[1])),
                        _lanes.workspace())

            one = dict(groups)  # a group of each structure: its arguments type the kernel
            for key, idx in one.items():  # compile (or load) before the threads start
                what = f"the lane-group kernel ({_lanes.LANES} scenarios in SIMD lanes)"
                seconds = 20 + max(0, len(key[1]) - 3)  # benchmarks/README.md
                if key[4] != "builtin":
                    what += f" of the plug-in laws (family {key[4]})"
                    seconds += 12
                with compiling(kernels[key], what, seconds):  # the one-time notice
                    kernels[key].compile(tuple(numba.typeof(a) for a in args(key, idx)))

            def work(g: int) -> None:
                key, idx = groups[g]
                t0 = time.perf_counter()
                try:
                    kernels[key](*args(key, idx))
                except Exception as exc:  # a raise inside a (plug-in's) compiled law
                    for k in np.unique(idx).tolist():
                        self._law_raised(k, exc)
                ks = np.unique(idx)
                self.walls[ks] = (time.perf_counter() - t0) / len(ks)

            order = sorted(range(len(groups)), key=lambda g: -self.cost[groups[g][1][0]])
            with ThreadPoolExecutor(max_workers=workers) as pool:
                futures = {pool.submit(work, g): g for g in order}
                for fut in as_completed(futures):
                    fut.result()
                    if finished is not None:
                        finished(sorted(set(groups[futures[fut]][1].tolist())))
        if self.solvers:
            self._run_stiff(workers, finished)
        by_loop: dict[tuple[str, bool], list[int]] = {}
        for k in rest.tolist():
            key = (kernels_for(self.scenarios[k]).tag, bool(self.I[k, L.I_SAMPLED] == 1))
            by_loop.setdefault(key, []).append(k)
        for (tag, sampled), ks in by_loop.items():
            loop = by_tag(tag).fns["simulate_sampled" if sampled else "simulate_continuous"]
            self._run_single(loop, ks, workers, finished)

    def _run_single(self, loop, ks: list[int], workers: int, finished) -> None:
        """Scenarios ``ks`` through ``loop`` (one mode's single-run loop of their compiled
        family, the function :func:`~ehss.simulation.kernel.simulate_into` calls) on a pool of
        ``workers`` threads, longest first, each thread with a workspace of its own (whole
        cache lines, :func:`_padded_zeros`; the loop clears it at the start of a run)."""
        local = threading.local()

        def args(k: int, W) -> tuple:
            a, b = self.offsets[k], self.offsets[k + 1]
            return (self.t0[k], self.X[k], self.S[k], self.P[k], self.I[k], self.rows[a:b],
                    self.stats[k], W)

        sc = self.scenarios[ks[0]]
        _fn, what, seconds = compiled_loop(kernels_for(sc), sc)
        if will_compile(loop):  # compile (or load) before the threads start, announced once
            with compiling(loop, what, seconds):
                loop.compile(tuple(numba.typeof(a) for a in args(ks[0], _padded_zeros(
                    (NW, WCOLS)))))

        def work(k: int) -> int:
            W = getattr(local, "W", None)
            if W is None:
                W = local.W = _padded_zeros((NW, WCOLS))
            t0 = time.perf_counter()
            try:
                loop(*args(k, W))
            except Exception as exc:  # a raise inside a (plug-in's) compiled law
                self._law_raised(k, exc)
            self.walls[k] = time.perf_counter() - t0
            return k

        order = sorted(ks, key=lambda k: -self.cost[k])
        with ThreadPoolExecutor(max_workers=max(1, min(workers, len(order)))) as pool:
            for fut in as_completed([pool.submit(work, k) for k in order]):
                k = fut.result()
                if finished is not None:
                    finished([k])

    def _run_stiff(self, workers: int, finished) -> None:
        """The scenarios of method 'radau', one per thread of a pool of ``workers`` (the
        stiff integrator adapts its step to each scenario, so they cannot share SIMD lanes;
        the compiled loop releases the GIL), longest first; each through the same
        :meth:`~ehss.simulation.radau.RadauRun.simulate_into` as :func:`ehss.simulate`."""
        def work(k: int) -> int:
            a, b = self.offsets[k], self.offsets[k + 1]
            t0 = time.perf_counter()
            self.solvers[k].simulate_into(self.t0[k], self.X[k], self.S[k], self.P[k],
                                          self.I[k], self.rows[a:b], self.stats[k],
                                          workspace())
            self.walls[k] = time.perf_counter() - t0
            return k

        order = sorted(self.solvers, key=lambda k: -self.cost[k])
        sc = self.scenarios[order[0]]
        fn, what, seconds = compiled_loop(kernels_for(sc), sc)
        if will_compile(fn):  # the first run compiles it, announced once, before the others
            with compiling(fn, what, seconds):
                work(order[0])
            if finished is not None:
                finished([order[0]])
            order = order[1:]
        with ThreadPoolExecutor(max_workers=workers) as pool:
            for fut in as_completed([pool.submit(work, k) for k in order]):
                k = fut.result()
                if finished is not None:
                    finished([k])

    def log(self, k: int, window=None) -> np.ndarray:
        """Rows logged by scenario k (a view into the chunk buffer), those with t in
        ``window`` if one is given (a copy)."""
        a = self.offsets[k]
        log = self.rows[a : a + int(self.stats[k, L.S_NLOG])]
        if window is None:
            return log
        t = log[:, L.L_T]
        return log[(t >= window[0]) & (t <= window[1])]

    def _law_raised(self, k: int, exc: BaseException) -> None:
        """Scenario ``k``'s compiled loop raised (a plug-in's law): it stops like a
        divergence, with the rows it logged (:func:`ehss.simulation.simulator.mark_law_raised`)
        and the exception in its message; the other scenarios run on."""
        from ehss.simulation.simulator import law_raised_message, mark_law_raised

        sc = self.scenarios[k]
        log = self.rows[self.offsets[k] : self.offsets[k + 1]]
        mark_law_raised(sc, log, self.stats[k])
        n = int(self.stats[k, L.S_NLOG])
        t_fail = float(log[n - 1, L.L_T]) if n else sc.sim.t0
        if not hasattr(self, "raised"):
            self.raised = {}
        self.raised[k] = law_raised_message(sc, exc, t_fail)

    def result(self, k: int) -> Result:
        sc = self.scenarios[k]
        stats = self.stats[k]
        res = build_result(sc, self.rows[self.offsets[k] : self.offsets[k + 1]], stats,
                           solver=self.solvers.get(k))
        status = int(stats[L.S_STATUS])
        if status != L.ST_OK:
            solver = self.solvers.get(k)
            t_fail = None
            if solver is not None:
                from ehss.simulation.radau import RS

                t_fail = float(solver.rstats[RS.t_stop])
            res.message = failure_message(sc, self.X[k], stats, t_fail)
            raised = getattr(self, "raised", {})
            if k in raised:
                res.message = raised[k]
        return res

    def metrics_row(self, k: int, window) -> dict[str, Any]:
        sc = self.scenarios[k]
        stats = self.stats[k]
        status = int(stats[L.S_STATUS])
        row: dict[str, Any] = {
            "index": self.first + k,
            "name": sc.name,
            "seed": sc.seed,
            "status": STATUS_NAMES[status],
            "steps": int(stats[L.S_STEP]),
            "max_abs_z1": float(stats[L.S_MAXZ1]),
            "kb_violation_steps": int(stats[L.S_NVIOL]),
            "kb_first_violation_step_time": (
                math.nan if stats[L.S_FIRSTVIOL] < 0 else float(stats[L.S_FIRSTVIOL])
            ),
        }
        log = self.log(k)  # the three signals the metrics need, as a Result holds them
        t, y, yd = (np.ascontiguousarray(log[:, c]) for c in (L.L_T, L.L_X1, L.L_YD))
        try:
            m = compute_metrics(t, y, yd, kb=sc.controller.kb, window=window)
        except ValueError:  # fewer than 3 samples to score (a run that stopped early, a short
            m = {}  # run or a narrow window): NaN rather than stopping the whole batch
        for key in COMPUTED_METRICS:
            v = m.get(key)
            row[key] = (-1 if key in INT_COLUMNS else math.nan) if v is None else v
        return row


def chunk_bounds(n_rows: list[int], chunk_size: int | None, workers: int,
            n_steps: list[int] | None = None) -> list[tuple[int, int]]:
    """Split scenarios into consecutive chunks of at most ``chunk_size`` scenarios (default:
    as many as fit in CHUNK_BYTES of log rows and CHUNK_STEPS of work, at least
    ``workers``; see :func:`_balanced`)."""
    n = len(n_rows)
    if chunk_size is not None:
        return [(a, min(n, a + chunk_size)) for a in range(0, n, chunk_size)]
    budget = CHUNK_BYTES // _ROW_BYTES
    n_steps = n_steps or [0] * n

    def fits(a: int, b: int) -> bool:
        return b - a <= workers or (sum(n_rows[a:b]) <= budget
                                    and sum(n_steps[a:b]) <= CHUNK_STEPS)

    bounds = []
    a = 0
    while a < n:  # greedy: each chunk as full as the budgets allow
        b = a
        rows = steps = 0
        while b < n and (b - a < workers or (rows + n_rows[b] <= budget
                                             and steps + n_steps[b] <= CHUNK_STEPS)):
            rows += n_rows[b]
            steps += n_steps[b]
            b += 1
        bounds.append((a, b))
        a = b
    return _balanced(bounds, n, fits)


def _balanced(greedy: list[tuple[int, int]], n: int, fits) -> list[tuple[int, int]]:
    """The greedy chunking's number of chunks (or one more) with equal scenario counts,
    each a whole number of SIMD lane groups where the budgets allow. Greedy filling leaves a
    small last chunk (256 scenarios in chunks of 226 and 30): its scenarios short of a lane
    group run through the single-run kernel at a quarter of the throughput, and the threads
    drain twice. Falls back to the greedy split when no balanced one fits the budgets."""
    if len(greedy) < 2:
        return greedy
    lanes = _lanes.LANES
    for m in (len(greedy), len(greedy) + 1):
        size = -(-n // m)
        for s in (-(-size // lanes) * lanes, size):
            bounds = [(a, min(n, a + s)) for a in range(0, n, s)]
            if len(bounds) <= m and all(fits(a, b) for a, b in bounds):
                return bounds
    return greedy


# ----------------------------------------------------------------------------- public API
def simulate_batch(
    scenarios: Iterable[Scenario],
    *,
    metrics_only: bool = False,
    window: tuple[float, float] | None = None,
    out: str | os.PathLike | None = None,
    chunk_size: int | None = None,
    threads: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    lanes: bool | None = None,
    as_frame: bool = False,
    resume: bool = False,
):
    """Simulate many scenarios: vectorised across scenarios of one structure and in parallel
    over threads, with the single-run kernel's laws and results.

    Parameters
    ----------
    scenarios : iterable of Scenario
        The runs; they may differ in anything (plant, uncertainties, gains, controller,
        observer, reference, seed, duration, dt, log rate).
    metrics_only : bool
        False: one :class:`Result` per scenario. True: only a metrics table (see Returns);
        the logs are dropped chunk by chunk, so memory does not grow with the number of
        scenarios.
    window : (t0, t1) or None
        Time window [s]. With ``metrics_only`` the metrics are computed on the samples with
        ``t0 <= t <= t1`` (as ``result.metrics(window=...)``); otherwise each Result is cut to
        it (as ``result.window(t0, t1)``). It must overlap every scenario's run.
    out : path or None
        Directory to stream the output to, one file per chunk (layout in the module
        docstring). With results, the return value then loads them lazily from disk, so memory
        stays bounded by one chunk. The manifest is rewritten atomically after every chunk,
        so a killed batch loses at most the chunk in flight; a folder that holds a batch is
        refused unless ``resume``. Ctrl-C takes effect when the chunk in flight returns (the
        compiled kernels hold the main thread until then): the folder then holds the chunks
        before it, and ``resume=True`` continues.
    chunk_size : int or None
        Scenarios per chunk; default: as many as fit in :data:`CHUNK_BYTES` of log and
        :data:`CHUNK_STEPS` of work (at least one per thread). Results do not depend on it.
    threads : int or None
        Threads for the run (numba's ``set_num_threads`` for the duration of the call);
        default: numba's current setting. Results do not depend on it.
    progress : callable or None
        Called as ``progress(done, total)`` after every chunk.
    lanes : bool or None
        Whether continuous-study scenarios of one structure (controller, observer, modes,
        plant model, signal terms, dt, duration and log rate; any parameter values) run
        :data:`~ehss.simulation.lanes.LANES` at a time in SIMD registers
        (:mod:`ehss.simulation.lanes`, about 4x the throughput). None (default): when a
        structure has at least LANES scenarios in a chunk and :data:`LANES_MIN_STEPS` steps in
        the batch (its group kernel compiles once per structure and machine). True: always. False:
        never (every scenario through the single-run kernel, one per thread). Sampled-data
        scenarios always take the single-run kernel, and scenarios of ``sim.method='radau'``
        the stiff integrator, one scenario per thread. Results do not depend on it.
    as_frame : bool
        With ``metrics_only``: return the metrics table as a pandas DataFrame
        (:func:`~ehss.simulation.batch_store.metrics_frame`) instead of a dict of arrays.
        Needs pandas; without ``metrics_only`` it is an error
        (:func:`~ehss.simulation.batch_store.results_frame` tabulates Results).

    Returns
    -------
    list of Result
        ``metrics_only=False`` and ``out=None``: ``results[k]`` is the run of
        ``scenarios[k]``; its signals equal those of ``ehss.simulate(scenarios[k],
        raise_on_failure=False)`` exactly (the stats lack only the wall time).
    ~ehss.simulation.batch_store.BatchResults
        ``metrics_only=False`` with ``out``: a read-only sequence of the same Results, each
        loaded from its chunk file on access
        (:func:`~ehss.simulation.batch_store.load_batch` reopens it later).
    dict of str to numpy.ndarray
        ``metrics_only=True``: the metrics table, one entry per column of
        :data:`~ehss.simulation.batch_store.METRIC_COLUMNS`, row k for ``scenarios[k]``
        (``pandas.DataFrame(table)`` turns it into a data frame). With ``out`` it is also
        written as parquet per chunk (:func:`~ehss.simulation.batch_store.load_metrics` reads
        it back).
    resume : bool
        With ``out``: continue the batch an earlier call (killed, interrupted, or complete)
        streamed there. The same scenarios, ``metrics_only`` and ``window`` are required
        (checked against the manifest); the chunks it finished (each file checked against
        its size and SHA-256) are kept and the rest run, with the chunking the manifest
        records, so the outcome equals an uninterrupted run row for row.

    Runs that stop early (divergence, or |z_1| >= k_b for a barrier law in 'raise' mode) do not
    raise: their Result (or metrics row) has ``status`` 'diverged' or 'constraint_violated'.

    Raises
    ------
    ParameterError
        Before anything runs: an item is not a Scenario, a barrier law would start at
        |z_1(0)| >= k_b, or ``window``, ``chunk_size``, ``threads``, ``lanes`` are invalid.
    """
    if lanes is not None and not isinstance(lanes, bool):
        raise ParameterError(f"lanes must be True, False or None (auto), got {lanes!r}",
                             field="lanes", value=lanes)
    if as_frame and not metrics_only:
        raise ParameterError(
            "as_frame=True applies to metrics_only=True; a table of Results is "
            "results_frame(results) (BatchResults.to_pandas() for a streamed batch)",
            field="as_frame", value=as_frame,
        )
    win = _check_window(window)
    items = _check_scenarios(scenarios, win)
    with loops_for(items):  # several built-in pairs: the shared loop, compiled once
        return _simulate_items(items, win, metrics_only=metrics_only, out=out,
                               chunk_size=chunk_size, threads=threads, progress=progress,
                               lanes=lanes, as_frame=as_frame, resume=resume)


def _simulate_items(items, win, *, metrics_only, out, chunk_size, threads, progress, lanes,
                    as_frame, resume):
    """:func:`simulate_batch` of the checked ``items`` and window ``win``."""
    nthreads = _check_threads(threads)
    if chunk_size is not None and (
        isinstance(chunk_size, bool) or not isinstance(chunk_size, int | np.integer)
        or chunk_size < 1
    ):
        raise ParameterError(f"chunk_size must be a positive integer, got {chunk_size!r}",
                             field="chunk_size", value=chunk_size)
    if resume and out is None:
        raise ParameterError("resume=True needs out (the folder of the batch to continue)",
                             field="resume", value=resume)
    outdir = None
    kind = "metrics" if metrics_only else "results"
    digest = scenarios_digest(items) if out is not None else ""
    kept: list[dict] = []
    planned = None
    if out is not None:
        outdir = Path(out)
        outdir.mkdir(parents=True, exist_ok=True)
        holds = (outdir / "manifest.json").exists() or any(
            outdir.glob("*-[0-9][0-9][0-9][0-9][0-9].*"))
        if holds and not resume:
            raise ParameterError(
                f"{str(outdir)!r} already holds a batch; choose an empty directory, or "
                "resume=True to continue it", field="out", value=str(outdir),
            )
        if holds:
            planned, kept = resumable_chunks(outdir, kind, len(items), win, digest)

    previous = numba.get_num_threads()
    if nthreads is not None:
        numba.set_num_threads(nthreads)
    try:
        workers = numba.get_num_threads()
        bounds = planned or chunk_bounds([log_rows(sc) for sc in items], chunk_size, workers,
                                    [sc.sim.steps for sc in items])
        batch_steps: dict[tuple, int] | None = None
        if lanes is None and len(bounds) > 1:
            batch_steps = {}
            for sc in items:
                k = _coarse_key(sc)
                batch_steps[k] = batch_steps.get(k, 0) + sc.sim.steps
        results: list[Result] = []
        tables: list[dict[str, np.ndarray]] = []
        files: list[dict] = list(kept)

        def manifest(complete: bool) -> None:
            write_manifest(outdir, kind=kind, n=len(items), complete=complete, digest=digest,
                           bounds=bounds, files=files, window=win)

        if outdir is not None and not kept:
            manifest(False)
        for c, (a, b) in enumerate(bounds):
            if c < len(kept):  # finished before: read back what the return value needs
                if metrics_only:
                    tables.append(read_metrics_chunk(outdir / kept[c]["name"]))
                if progress is not None:
                    progress(b, len(items))
                continue
            chunk = Chunk(items[a:b], a)
            done: list[Any] = [None] * (b - a)

            def finished(ks, chunk=chunk, done=done):
                for k in ks:
                    done[k] = chunk.metrics_row(k, win) if metrics_only else chunk.result(k)

            chunk.run(lanes, finished, batch_steps)
            if metrics_only:
                table = metrics_table(done)
                tables.append(table)
                if outdir is not None:
                    name = f"metrics-{c:05d}.parquet"
                    write_metrics_chunk(outdir / name, table)
                    files.append(chunk_file_entry(outdir / name))
                    manifest(False)
            else:
                res = done
                if win is not None:
                    res = [r.window(*win) for r in res]
                if outdir is not None:
                    name = f"results-{c:05d}.npz"
                    write_results_chunk(outdir / name, a, [chunk.log(k, win) for k in range(b - a)],
                                   res)
                    files.append(chunk_file_entry(outdir / name))
                    manifest(False)
                else:
                    results.extend(res)
            del chunk
            if progress is not None:
                progress(b, len(items))
    finally:
        if nthreads is not None:
            numba.set_num_threads(previous)

    if outdir is not None:
        manifest(True)
    if metrics_only:
        return metrics_frame(concat_tables(tables)) if as_frame else concat_tables(tables)
    if outdir is not None:
        return BatchResults(outdir)
    return results
