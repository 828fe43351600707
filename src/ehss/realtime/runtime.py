"""The real-time target: the scenario's compiled sampled controller in a safe 1 kHz loop.

:class:`Target` runs the very :func:`ehss.simulation.kernel.control_sample` the simulator
calls in sampled mode (the scenario's family: built-in or plug-in laws,
:func:`ehss.simulation.family.kernels_for`) against an I/O backend
(:mod:`ehss.realtime.links`), under the safety layer of :mod:`ehss.realtime.safety`, and logs
every tick into a preallocated ring buffer that a writer thread drains to disk in chunks.

One tick k (deadline t_k = start + k T_s)
-----------------------------------------
1. wait for the absolute deadline on ``time.monotonic_ns``: sleep until ``spin`` seconds
   before it, then spin;
2. apply what the host link queued (state requests, a parameter change): tick boundaries are
   the only place the law's parameters change;
3. take the readings of tick k (the reply to the command of tick k-1), waiting at most
   ``reply_wait`` past the deadline (paced) or ``reply_timeout`` (unpaced); count link errors
   (a read that raises is FAULT ``io_error``); check the host's heartbeat;
4. one compiled call (:func:`ehss.realtime.tick.rt_tick`): in RUN the checks (transmitter
   currents and status, codes in range, finite readings, the stroke), the law, the command's
   checks (finite, |z1| against k_b); the command to write (clamped and slew-limited; 0 V in
   any state but RUN, so a fault found in this tick writes 0 V in this tick; on a missed
   reply the previous command is held) and its D/A code; the log row (the simulator's
   columns, with the plant's true state when the bench is simulated, and the timing); it
   returns the check that tripped, recorded by the safety layer's method of that check;
   a law that raises (a plug-in's ``raise``) is FAULT ``law_error``, its tick written at 0 V
   by the same compiled :func:`~ehss.realtime.tick.tick_post`;
5. write the command (then record a fault the compiled call found); a write that raises is
   FAULT ``io_error`` and is followed at once by a safe 0 V write;
6. the leaky counters; the row's state, cause and timing, and the row is committed to the
   ring.

So every check of a tick precedes its write, and the tick that detects a fault, whatever its
cause, writes 0 V (:mod:`ehss.realtime.safety`; ``tests/test_rt_fault_matrix.py`` drives
each cause). Ctrl-C (or SIGTERM under the CLI) stops the loop between two instructions of the
tick: 0 V is written, the log flushed, the summary written, and
:class:`~ehss.errors.RunInterrupted` carries the result of the ticks run.

``compute_time`` is the tick's own work: from the end of the wait for the deadline (step 1)
to the last clock read of step 6, everything the Python loop does in a tick included (the host
requests, the backend's poll and send, the compiled call, the bookkeeping); outside it are
only the four last stores into the row, the ring's commit and the loop's increment.
``io_time`` is the part of it spent in the backend's ``poll`` (with any wait for a reply
that is late) and ``send``.

Missed-tick policy: deadlines are absolute (start + k T_s, never accumulated from sleeps). A
tick that starts late but within one period runs at once (no sleep), so the loop catches up on
the schedule. A tick that starts one period or more after its deadline is an **overrun**: it
runs at once, the missed periods are counted (``periods_skipped``) and the schedule is
re-anchored by whole periods (the next deadline is the first one still ahead), so one stall of
the machine is one overrun, not a burst of late ticks. No control instant is dropped: tick k is
still the law's k-th sample (a lock-step bench and the law's discrete states count every
sample), only wall-clock periods are skipped. Overruns are counted in the statistics and in
the safety layer's leaky counter, which trips FAULT (after the start-up grace) when they
persist.

During RUN the garbage collector is frozen (``gc.freeze`` then ``gc.disable``) and every buffer
the loop writes is allocated beforehand; SCHED_FIFO and a CPU affinity are requested when asked
for (``rt.priority``, ``rt.cpu``) and their refusal is reported, not fatal.
"""

from __future__ import annotations

import dataclasses
import gc
import json
import math
import os
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ehss._version import __version__
from ehss.core import layout as L
from ehss.errors import ConfigError, EhssError, ParameterError, RunInterrupted
from ehss.outputs import atomic_file, write_text_atomic
from ehss.plant.signal_chain import (
    ACTUATOR_DAC_BITS,
    ACTUATOR_DAC_VMAX,
    ACTUATOR_DAC_VMIN,
    SENSOR_ADC_BITS,
    dac_code,
)
from ehss.realtime import SampledController
from ehss.realtime import protocol as pr
from ehss.realtime.links import GOT
from ehss.realtime.safety import (
    C_BAD_READING,
    CAUSES,
    FAULT,
    RUN,
    STATE_NAMES,
    STOPPED,
    Safety,
    SafetyLimits,
    default_limits,
)
from ehss.realtime.tick import (
    E_CAUSE,
    E_COMPUTE,
    E_IO,
    E_STATE,
    E_TICK,
    E_UCMD,
    EXTRA_COLUMNS,
    IN_RUN,
    K_BARRIER_HIT,
    K_BENCH_FLAGS,
    K_CODES,
    K_COMMAND,
    K_NONE,
    K_READING,
    K_TRANSMITTER,
    K_TRUTH,
    NCOLS,
    NIN,
    NT,
    T_CODE,
    T_Q_OUT,
    T_U_OUT,
    T_Y1,
    T_Y3,
    T_Z1,
    TickSetup,
    tick_for,
    tick_inputs,
    tick_post,
    tick_pre,
    tick_setup,
)
from ehss.signals import eval_signals
from ehss.simulation.family import kernels_for
from ehss.simulation.kernel import Loop, LoopVectors, readings_from_codes, write_log
from ehss.simulation.result import Result
from ehss.simulation.scenario import Scenario
from ehss.simulation.simulator import log_to_signals


@dataclass(frozen=True)
class RtSettings:
    """The ``[rt]`` table of a scenario file (all optional; the module docstring describes the
    tick these settings pace).

    Parameters
    ----------
    backend : {'mock', 'udp', 'comedi'}
        The I/O: the simulated bench in this process, a bench over UDP
        (``ehss bench serve``), or the PCI-1716/ACL-6126 boards through comedi.
    host : str
        The UDP bench's address.
    port : int
        The UDP bench's port (0: any free port).
    paced : bool
        Wait for each tick's deadline (real time); false runs the ticks back to back.
    spin : float
        How long before each deadline the loop stops sleeping and spins [s].
    reply_wait : float or None
        Paced: how long past the deadline to wait for the tick's readings [s] (``None``:
        half a control period T_s).
    reply_timeout : float
        Unpaced: how long to wait for the readings [s].
    ring_rows : int
        Rows of the log's ring buffer (at least two chunks).
    chunk_rows : int
        Rows the writer thread moves to disk at a time.
    priority : int or None
        SCHED_FIFO priority to request (``None``: do not ask); a refusal is reported.
    cpu : int or None
        CPU to pin the loop to (``None``: do not pin).
    comedi : dict or None
        The ``[rt.comedi]`` table of the comedi backend (:mod:`ehss.realtime.comedi`).
    limits : SafetyLimits
        The safety thresholds, given as fields of the same ``[rt]`` table.
    """

    backend: str = "mock"
    host: str = "127.0.0.1"
    port: int = 47010
    paced: bool = True
    spin: float = 2e-4
    reply_wait: float | None = None
    reply_timeout: float = 0.5
    ring_rows: int = 16384
    chunk_rows: int = 500
    priority: int | None = None
    cpu: int | None = None
    comedi: dict | None = None  # the [rt.comedi] table (ehss.realtime.comedi)
    limits: SafetyLimits = field(default_factory=SafetyLimits)

    FIELDS = ("backend", "host", "port", "paced", "spin", "reply_wait", "reply_timeout",
              "ring_rows", "chunk_rows", "priority", "cpu", "comedi")

    @classmethod
    def from_table(cls, table: dict | None, scenario: Scenario, **override) -> RtSettings:
        """Settings from an ``[rt]`` table: the fields above and those of
        :class:`~ehss.realtime.safety.SafetyLimits`; the limits default to the scenario's
        (stroke from ``plant.limits``, k_b and the barrier policy from the controller, the
        output range from the D/A)."""
        table = dict(table or {})
        table.update({k: v for k, v in override.items() if v is not None})
        limit_fields = {f.name for f in dataclasses.fields(SafetyLimits)} - {"extra"}
        unknown = set(table) - set(cls.FIELDS) - limit_fields
        if unknown:
            name = sorted(unknown)[0]
            raise ConfigError(f"scenario.rt.{name}: unknown field; valid fields: "
                              f"{', '.join(sorted(set(cls.FIELDS) | limit_fields))}",
                              path=f"rt.{name}")
        lim = default_limits(scenario)
        lim.update({k: table.pop(k) for k in list(table) if k in limit_fields})
        try:
            limits = SafetyLimits(**lim)
        except TypeError as exc:
            raise ConfigError(f"scenario.rt: {exc}", path="rt") from None
        s = cls(**table, limits=limits)
        if s.backend not in ("mock", "udp", "comedi"):
            raise ConfigError(f"scenario.rt.backend must be mock, udp or comedi, got "
                              f"{s.backend!r}", path="rt.backend")
        for name in ("ring_rows", "chunk_rows", "port"):
            v = getattr(s, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0 or (name != "port"
                                                                          and v < 1):
                raise ConfigError(f"scenario.rt.{name} must be a positive integer, got {v!r}",
                                  path=f"rt.{name}")
        if s.chunk_rows * 2 > s.ring_rows:
            raise ConfigError("scenario.rt.ring_rows must hold at least two chunks "
                              f"(chunk_rows = {s.chunk_rows})", path="rt.ring_rows")
        for name in ("spin", "reply_timeout"):
            v = getattr(s, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ConfigError(f"scenario.rt.{name} must be >= 0 s, got {v!r}",
                                  path=f"rt.{name}")
        return s


# ----------------------------------------------------------------------------- logging
class RingLog:
    """A preallocated ring of log rows, drained by a writer thread into ``folder/log`` as
    chunk files ``chunk_NNNNNN.npy`` (each written to a temporary name, fsync'd, renamed), so
    a crash or a kill loses at most the rows not yet in a chunk. Rows the writer could not
    take in time (the ring full) are counted in :attr:`dropped`, never waited for. The loop wakes
    the writer once a chunk is due (not a polling timer, so it takes the GIL only then)."""

    #: at most this many bytes of drained rows are also kept in memory (see :meth:`all_rows`)
    KEEP_BYTES = 64 * 2**20

    def __init__(self, rows: int, cols: int, folder: Path | None, chunk_rows: int):
        self.buf = np.zeros((rows, cols))
        self.rows = rows
        self.count = 0  # rows written by the loop
        self.flushed = 0  # rows on disk
        self.dropped = 0
        self.chunk_rows = chunk_rows
        self.folder = None if folder is None else Path(folder) / "log"
        self.chunks = 0
        self.files: list[Path] = []
        self._stop = threading.Event()
        self._ready = threading.Event()  # set by the loop once per chunk of rows committed
        self._next_signal = chunk_rows
        self._thread = None
        # the drained rows, in memory: all of them without a folder; with one, also while they
        # take at most KEEP_BYTES (the result is then assembled without reading the chunks
        # back, which after Ctrl-C is time the operator waits for)
        self.kept: list[np.ndarray] = []
        self._kept_bytes = 0
        self.error = ""  # what stopped the writer (the rows not written are then dropped)
        if self.folder is not None:
            self.folder.mkdir(parents=True, exist_ok=True)

    def row(self) -> np.ndarray | None:
        """The next row to fill (None when the ring is full: that row is dropped)."""
        if self.count - self.flushed >= self.rows:
            self.dropped += 1
            return None
        return self.buf[self.count % self.rows]

    def commit_row(self) -> None:
        self.count += 1
        if self.count >= self._next_signal:  # a chunk is due: wake the writer (once a chunk,
            self._next_signal += self.chunk_rows  # not a timer: it takes the GIL only then)
            self._ready.set()

    def start(self) -> None:
        self._thread = threading.Thread(target=self._work, name="ehss-rt-log", daemon=True)
        self._thread.start()

    def _work(self) -> None:
        try:
            self._drain()
        except Exception as exc:  # noqa: BLE001 (a full disk: reported, the loop runs on)
            self.error = f"{type(exc).__name__}: {exc}"

    def _drain(self) -> None:
        while not self._stop.is_set():
            self._ready.clear()  # before the check: a chunk committed after it sets it again
            if self.count - self.flushed >= self.chunk_rows:
                self._flush(self.chunk_rows)
            else:
                self._ready.wait(1.0)
        while self.count > self.flushed:
            self._flush(min(self.chunk_rows, self.count - self.flushed))

    def _flush(self, n: int) -> None:
        a = self.flushed % self.rows
        idx = (np.arange(a, a + n)) % self.rows
        rows = self.buf[idx].copy()
        if self.folder is None:
            self.kept.append(rows)
        else:
            if self.kept is not None:
                self._kept_bytes += rows.nbytes
                if self._kept_bytes <= self.KEEP_BYTES:
                    self.kept.append(rows)
                else:  # too long a run: the result is read back from the chunks
                    self.kept = None
            path = self.folder / f"chunk_{self.chunks:06d}.npy"
            # written atomically (temporary name, fsync, rename) and, under an open output
            # run, named in its journal before and recorded (size, SHA-256) after: a killed
            # target's folder lists every chunk, so --overwrite and --resume handle it
            with atomic_file(path) as tmp, open(tmp, "wb") as fh:
                np.save(fh, rows)
            self.files.append(path)
        self.chunks += 1
        self.flushed += n

    def close(self) -> None:
        self._stop.set()
        self._ready.set()
        if self._thread is not None:
            self._thread.join()
        else:
            self._work()

    def all_rows(self) -> np.ndarray:
        """Every row drained (the chunks on disk, or their copies kept in memory)."""
        if self.kept is not None and (self.folder is None or len(self.kept) == self.chunks):
            return np.concatenate(self.kept) if self.kept else np.zeros((0, self.buf.shape[1]))
        return read_chunks(self.folder)


def read_chunks(log_folder: Path) -> np.ndarray:
    files = sorted(Path(log_folder).glob("chunk_*.npy"))
    parts = [np.load(f) for f in files]
    return np.concatenate(parts) if parts else np.zeros((0, NCOLS))


def rows_to_result(rows: np.ndarray, scenario_config: dict, status="ok", message="",
                   stats=None) -> Result:
    """The Result of a target's log rows: the simulator's signals, names and units
    (:func:`ehss.simulation.simulator.log_to_signals`) and the target's columns.

    The plant's own states beyond (5) (:func:`ehss.simulation.logtable.plant_signals`: the
    chamber pressures ``p1``, ``p2``, the cavity volumes, the spool opening) are left out: the
    bench's reply carries only x1, x2, x3 (a real bench not even those), so the target's rows
    hold their initial values there, not the plant's; ``SimulatedBench.plant_signals`` and
    ``ehss.simulate`` have them."""
    from ehss.simulation.logtable import plant_signals

    scenario = Scenario.from_dict(scenario_config)
    sig, units = log_to_signals(rows[:, :L.NL], scenario)
    for name, _unit, _row in plant_signals(scenario.plant):
        sig.pop(name, None)
        units.pop(name, None)
    for i, (name, unit) in enumerate(EXTRA_COLUMNS):
        sig[name] = np.ascontiguousarray(rows[:, L.NL + i])
        units[name] = unit
    return Result.from_signals(sig, config=scenario.to_dict(), seed=scenario.seed,
                               version=__version__, units=units, status=status,
                               message=message, stats=stats or {})


def load_rt_log(folder: str | os.PathLike, *, partial: bool = False) -> Result:
    """The Result of a target's output folder, from its log chunks (also for a run that was
    killed: everything up to the last chunk written), every file read checked first.

    Parameters
    ----------
    folder : str or os.PathLike
        The folder ``ehss rt run --out`` (or a :class:`Target` with a folder) wrote.
    partial : bool
        Read what verifies instead of refusing a folder that does not match its records.

    Returns
    -------
    Result
        Status ``'ok'`` for a run that ended in STOPPED, ``'interrupted'`` otherwise (a fault,
        Ctrl-C, a killed target, or anything ``partial=True`` let through).

    Raises
    ------
    IntegrityError
        (:class:`~ehss.errors.IntegrityError`, an EhssError; one line naming the file) when
        the folder does not match what the writer recorded: a chunk (``log/chunk_NNNNNN.npy``),
        ``rt_meta.json`` or ``rt_summary.json`` whose size or SHA-256 differs from the
        folder's ``manifest.json`` (a finished run) or journal (a killed one), a recorded chunk
        missing, a chunk the records do not list, chunk numbers with a gap, tick numbers that
        are not contiguous from chunk to chunk (a deleted chunk, beyond the rows the summary
        reports dropped), or a chunk that cannot be read as the writer's array (cut short,
        damaged). With ``partial=True`` these warn (:class:`~ehss.errors.IncompleteWarning`)
        instead and the Result holds the rows up to the first chunk that does not verify,
        status ``'interrupted'``, its ``message`` saying what did not match; a folder without
        a readable ``rt_meta.json`` is refused even then. A folder a :class:`Target` wrote
        outside an output transaction (no manifest, no journal) has no checksums to check:
        its chunk and tick numbers are checked all the same.
    """
    import warnings

    from ehss.errors import IncompleteWarning, IntegrityError
    from ehss.outputs import JOURNAL, MANIFEST, sha256_file

    folder = Path(folder)
    problems: list[str] = []
    notes: list[str] = []

    def bad(msg: str, path: Path) -> None:
        if not partial:
            raise IntegrityError(f"{path}: {msg}; load_rt_log(..., partial=True) reads what "
                                 "verifies", path=str(path))
        problems.append(f"{path}: {msg}")

    def read_doc(path: Path) -> dict | None:
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None
        return doc if isinstance(doc, dict) and isinstance(doc.get("files"), dict) else None

    journal = read_doc(folder / JOURNAL) if (folder / JOURNAL).exists() else None
    records = journal if (folder / JOURNAL).exists() else read_doc(folder / MANIFEST)
    which = JOURNAL if (folder / JOURNAL).exists() else MANIFEST
    if records is None and ((folder / JOURNAL).exists() or (folder / MANIFEST).exists()):
        bad(f"damaged {which}: its records cannot be read", folder / which)
    files = {} if records is None else records["files"]

    def verified(path: Path) -> bool:
        """Whether ``path`` matches its record (no records: nothing to check)."""
        if records is None:
            return True
        rel = path.relative_to(folder).as_posix()
        entry = files.get(rel)
        if rel not in files:
            bad(f"not listed in the folder's {which}", path)
        elif not isinstance(entry, dict):
            bad(f"its writer had not finished it ({which} does not record it whole)", path)
        elif path.stat().st_size != entry.get("bytes") or sha256_file(path) != \
                entry.get("sha256"):
            bad(f"changed since it was written (size or SHA-256 differs from {which})", path)
        else:
            return True
        return False

    meta_path = folder / "rt_meta.json"
    try:
        meta = json.loads(meta_path.read_text(encoding="utf-8"))
        scenario_config = meta["scenario"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise EhssError(f"{folder}: not a real-time run folder (rt_meta.json: "
                        f"{type(exc).__name__}: {exc})") from None
    verified(meta_path)
    summ_path = folder / "rt_summary.json"
    summ = {}
    try:
        summ = json.loads(summ_path.read_text(encoding="utf-8"))
        if not isinstance(summ, dict):
            raise ValueError("not a JSON object")
    except FileNotFoundError:
        summ = {"state": "unknown (the run did not finish)"}
    except (OSError, ValueError) as exc:
        bad(f"cannot be read ({type(exc).__name__}: {exc})", summ_path)
        summ = {"state": "unknown (rt_summary.json damaged)"}
    else:
        if not verified(summ_path):
            summ = {"state": "unknown (rt_summary.json did not verify)"}
    # the chunks: those on disk and those the records list, numbered 0, 1, ... without a gap
    log = folder / "log"
    on_disk = {p.name for p in log.glob("chunk_*.npy")} if log.is_dir() else set()
    listed = {rel.split("/", 1)[1] for rel in files if rel.startswith("log/chunk_")}
    names = sorted(on_disk | listed)
    dropped = summ.get("log_rows_dropped", 0)
    allowance = dropped if isinstance(dropped, int) and dropped > 0 else 0
    parts: list[np.ndarray] = []
    next_tick = 0
    for i, name in enumerate(names):
        p = log / name
        if name != f"chunk_{i:06d}.npy":
            bad(f"missing: the log has a gap (chunk {i} of {len(names)})",
                log / f"chunk_{i:06d}.npy")
            break
        if (journal is not None and i == len(names) - 1
                and files.get(f"log/{name}", ()) is None):
            # the chunk the writer was writing (a live run, or a target killed meanwhile):
            # not recorded whole, so not read
            notes.append(f"log/{name} was being written: left out")
            break
        if name not in on_disk:
            bad(f"missing: {which} records it (a deleted chunk is a gap in the log)", p)
            break
        if not verified(p):
            break
        try:
            a = np.load(p, allow_pickle=False)
            if a.ndim != 2 or a.shape[1] != NCOLS or a.shape[0] == 0 or a.dtype != np.float64:
                raise ValueError(f"holds a {a.dtype} array of shape {a.shape}, not rows of "
                                 f"{NCOLS} float64 columns")
        except Exception as exc:  # noqa: BLE001 (a cut or damaged file: one ehss error)
            bad(f"damaged chunk ({type(exc).__name__}: {exc})", p)
            break
        ticks = a[:, L.NL + E_TICK]
        gaps = np.diff(np.concatenate(([next_tick - 1], ticks)))
        if not np.all(gaps >= 1) or not np.all(ticks == np.round(ticks)):
            bad(f"tick numbers out of order (from tick {next_tick - 1:.0f})", p)
            break
        skipped = int((gaps - 1).sum())
        if skipped > allowance:
            bad(f"tick numbers not contiguous: {skipped} tick(s) missing before tick "
                f"{ticks[np.flatnonzero(gaps > 1)[0]]:.0f} (a deleted or foreign chunk)", p)
            break
        allowance -= skipped
        next_tick = int(ticks[-1]) + 1
        parts.append(a)
    rows = np.concatenate(parts) if parts else np.zeros((0, NCOLS))
    # (a run stopped by Ctrl-C or SIGTERM ends in STOPPED too: its summary says so)
    status = "ok" if summ.get("state") == "STOPPED" and not summ.get("interrupted_by") \
        and not problems else "interrupted"
    msg = "" if summ.get("state") == "STOPPED" and not summ.get("interrupted_by") \
        else f"target state {summ.get('state')}: {summ.get('faults')}"
    if summ.get("interrupted_by"):
        msg += f"; interrupted by {summ['interrupted_by']}"
    if notes and status != "ok":
        msg += " (" + "; ".join(notes) + ")"
    if problems:
        warnings.warn(f"{folder}: read partially: " + "; ".join(problems), IncompleteWarning,
                      stacklevel=2)
        msg = (msg + " " if msg else "") + "[not verified: " + "; ".join(problems) + "]"
    return rows_to_result(rows, scenario_config, status=status, message=msg,
                          stats={"target": {k: v for k, v in summ.items() if k != "faults"}})


# ----------------------------------------------------------------------------- scheduling
def request_realtime(priority: int | None, cpu: int | None) -> dict:
    """Ask for SCHED_FIFO at ``priority`` and the affinity ``cpu``; says what was granted."""
    out = {}
    if priority is not None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(priority)))
            out["sched_fifo"] = f"granted at priority {priority}"
        except (OSError, AttributeError) as exc:
            out["sched_fifo"] = f"refused ({exc})"
    if cpu is not None:
        try:
            os.sched_setaffinity(0, {int(cpu)})
            out["affinity"] = f"pinned to CPU {cpu}"
        except (OSError, AttributeError) as exc:
            out["affinity"] = f"refused ({exc})"
    return out


# ----------------------------------------------------------------------------- the target
class Target:
    """The scenario's sampled controller at T_s against ``backend`` (see the module
    docstring). ``folder``: where the log chunks go (None: kept in memory)."""

    def __init__(self, scenario: Scenario, settings: RtSettings, backend, folder=None):
        self.scenario = scenario
        self.settings = settings
        self.backend = backend
        self.controller = SampledController(scenario)
        self.Ts = self.controller.Ts
        self.Ts_ns = int(round(self.Ts * 1e9))
        self.safety = Safety(settings.limits, self.Ts)
        self.folder = None if folder is None else Path(folder)
        c = self.controller
        P, I = c.P, c.I
        self.actuator = int(I[L.I_ACTUATOR]) == 1
        o = L.P_ACT
        self._dac = (float(P[o + ACTUATOR_DAC_VMIN]), float(P[o + ACTUATOR_DAC_VMAX]),
                     float(P[o + ACTUATOR_DAC_BITS]))
        self.delay = int(I[L.I_DELAY])
        self.ideal = int(scenario.pack()[1][L.I_SENSORS]) == 0
        self._top = [int(2 ** P[oo + SENSOR_ADC_BITS]) - 1
                     for oo in (L.P_SENS_X, L.P_SENS_P1, L.P_SENS_P2)]
        self._top_a = np.array(self._top, dtype=float)
        self._pending_params = None
        self._pending_state: list[str] = []
        self._quit = False
        self.ring = None
        self._lock = threading.Lock()
        self.epoch = 0
        self.param_log: list[dict] = []
        #: called once the loop has ended and the log is flushed, before the summary is
        #: written (``ehss rt run`` holds its output run's journal records there:
        #: :meth:`ehss.outputs.OutputRun.hold`)
        self.after_loop = None
        self.realtime = {}
        self.stats = {}

    # -------------------------------------------------------------- host requests
    def request(self, what: str) -> None:
        """Queue a state change ('arm', 'start', 'stop', 'reset') for the next tick."""
        with self._lock:
            self._pending_state.append(what)

    def set_parameters(self, changes: dict) -> dict:
        """Validate a change of the law's gains (controller or observer fields), refuse any that
        would change the structure, and queue it for the next tick boundary; returns the
        fields changed."""
        sc = self.scenario
        ctrl = {k[len("controller."):]: v for k, v in changes.items()
                if k.startswith("controller.")}
        obs = {k[len("observer."):]: v for k, v in changes.items() if k.startswith("observer.")}
        if len(ctrl) + len(obs) != len(changes) or not changes:
            raise ParameterError("set-parameter takes controller.NAME or observer.NAME fields",
                                 field="set-parameter")
        if obs and sc.observer is None:
            raise ParameterError("the scenario has no observer", field="observer")
        for comp, ch, where in ((sc.controller, ctrl, "controller"), (sc.observer, obs,
                                                                      "observer")):
            for name, v in ch.items():
                names = {f.name for f in dataclasses.fields(comp)}
                if name not in names:
                    raise ParameterError(f"{where}.{name}: no such field", field=name)
                old = getattr(comp, name)
                if isinstance(old, bool) or not isinstance(old, int | float) or isinstance(
                        v, bool) or not isinstance(v, int | float):
                    raise ParameterError(f"{where}.{name}: only numeric gains may change while "
                                         "running, not structure", field=name)
        new = sc.replace(
            controller=dataclasses.replace(sc.controller, **ctrl) if ctrl else sc.controller,
            observer=dataclasses.replace(sc.observer, **obs) if obs else sc.observer)
        P2, I2, _, _ = new.pack()
        P1, I1, _, _ = sc.pack()
        if not np.array_equal(I1, I2):
            raise ParameterError("that change alters the law's structure (its switches); "
                                 "it is refused while running", field="set-parameter")
        X0 = SampledController(new)._X0  # the initial states a restart then returns to
        with self._lock:
            self._pending_params = (new, P2, X0, dict(changes))
        return dict(changes)

    def _apply_pending(self, tick: int) -> None:
        with self._lock:
            states, self._pending_state = self._pending_state, []
            params, self._pending_params = self._pending_params, None
        sf = self.safety
        for what in states:
            if what == "quit":
                self._quit = True
                continue
            done = {"arm": sf.arm, "start": sf.start, "stop": sf.stop, "reset": sf.reset}[what]()
            if done and what in ("arm", "reset"):
                # back to ARMED (after a fault, or a stop): the law restarts from its initial
                # values when it next runs, as a restarted xPC Target model does
                self.controller.restart()
        if params is not None:
            new, P2, X0, changes = params
            np.copyto(self.controller.P, P2)
            self.controller._X0 = X0
            self.scenario = new
            self.controller.scenario = new
            if "controller.kb" in changes:
                self.safety.limits = dataclasses.replace(self.safety.limits,
                                                         kb=float(changes["controller.kb"]))
            self.epoch += 1
            self.param_log.append({"tick": tick, "epoch": self.epoch, "changes": changes})

    # -------------------------------------------------------------- the loop
    def _compiled_tick(self):
        """The fused compiled tick of the scenario's family (:func:`ehss.realtime.tick.rt_tick`)
        when the controller's law is that family's compiled ``control_sample``; None when the
        law is a Python callable (a test's wrapper): the tick then runs the same compiled
        halves with the law called between them."""
        fam = kernels_for(self.scenario)
        if self.controller._control_sample is fam.control_sample:
            return tick_for(fam)
        return None

    def _tick_args(self, c, be, rd, Xlog, T) -> tuple:
        """The tick's arrays and constants (a :data:`TickSetup`, as :func:`tick_setup` gives it),
        bound once before RUN (warm-up and loop share them, so the warm-up compiles or loads
        exactly the loop's signature)."""
        lo, hi, bits = self._dac
        return tick_setup(codes=be.codes, status=be.status, truth=be.truth, top=self._top_a,
                          rd=rd, X=c.X, Xlog=Xlog, P=c.P, I=c.I, S=c.S, W=c._W,
                          vec=self.safety.vec, T=T, ideal=bool(self.ideal),
                          truth_known=bool(be.simulated or self.ideal),
                          dac_on=bool(self.actuator), dac_lo=lo, dac_hi=hi, dac_bits=bits,
                          delay=int(self.delay))

    def _warm_up(self, setup: tuple, fused) -> None:
        """Call every compiled function of the tick once on scratch copies: numba loads
        cached code on the first call, which must not be a tick's."""
        c = self.controller
        cp = TickSetup(*(v.copy() if isinstance(v, np.ndarray) else v for v in setup))
        t0 = float(self.scenario.sim.t0)
        inp = tick_inputs(np.zeros(NIN), True, True, 0, t0, 0, t0, True, 0.0, 0.0, 0.0, 0)
        row = np.zeros(NCOLS)
        if fused is not None:
            fused(tuple(cp), inp, row)
        # the halves also with the fused tick: a tick whose law raised writes 0 V through
        # tick_post
        tick_pre(tuple(cp), inp)
        tick_post(0, False, tuple(cp), inp, row)
        # the safety layer's predicates as the fault records call them from Python
        sf = Safety(self.safety.limits, self.Ts)
        sf.state = RUN
        rd = cp.rd
        sf.check_transmitters(0, rd[L.RD_I_X], rd[L.RD_I_P1], rd[L.RD_I_P2], 0, 0, 0)
        sf.check_reading(0, cp.T[T_Y1], cp.T[T_Y3])
        sf.check_command(0, c._mem[L.M_UP], c._mem[L.M_QP], c.X.copy())
        sf.check_barrier(0, cp.T[T_Z1])
        sf.limit(0.0)
        if not self.ideal:
            readings_from_codes(np.array([32768.0, 20000.0, 20000.0]), c.P, cp.rd)
        if self.actuator:
            dac_code(0.0, *self._dac)
        sv = c._sv.copy()
        eval_signals(c.S, self.scenario.sim.t0, sv, c._tmp.copy())
        if fused is None:
            mem = c._mem.copy()
            aux, inj, io = c._aux.copy(), c._inj.copy(), c._io.copy()
            c._control_sample(self.scenario.sim.t0, c.X.copy(), sv, c._dX.copy(),
                              Loop(c.P, c.I.copy(), mem, aux, inj, io))
            row = np.zeros(NCOLS)
            write_log(row, 0.0, c.X.copy(), LoopVectors(sv, mem, aux, inj, io), 0.0, 0.0, c.P,
                      c.I)

    def _record(self, check: int, k: int, setup: tuple, flags: int) -> None:
        """Record the fault the compiled tick found through the Python method of the same
        check (:class:`~ehss.realtime.safety.Safety`: the same compiled predicate), so the
        record (tick, cause, values) has one definition."""
        sf = self.safety
        a = TickSetup(*setup)
        T, rd, st = a.T, a.rd, a.status
        mem = self.controller._mem
        if check == K_CODES:
            sf.trip(k, C_BAD_READING, codes=str(a.codes.tolist()))
        elif check == K_BENCH_FLAGS:
            sf.trip(k, C_BAD_READING, bench_flags=flags)
        elif check == K_TRANSMITTER:
            sf.check_transmitters(k, rd[L.RD_I_X], rd[L.RD_I_P1], rd[L.RD_I_P2],
                                  *(int(st[c]) for c in L.CH))
        elif check == K_READING:
            sf.check_reading(k, T[T_Y1], T[T_Y3])
        elif check == K_COMMAND:
            sf.check_command(k, mem[L.M_UP], mem[L.M_QP], a.X)
        elif check == K_TRUTH:
            sf.trip(k, C_BAD_READING, truth=str(a.truth.tolist()), bench_flags=flags)
        else:  # K_BARRIER (a fault) or K_BARRIER_HIT (recorded)
            sf.check_barrier(k, T[T_Z1])
        if check != K_BARRIER_HIT and sf.state != FAULT:  # pragma: no cover (one predicate)
            sf.trip(k, C_BAD_READING, check=check)

    def run(self, duration: float | None = None, *, ticks: int | None = None,
            stop_on_fault: bool = True, start: bool = True) -> Result:
        """Arm, start and run for ``duration`` seconds (or ``ticks``), then stop (0 V).

        Returns
        -------
        Result
            The log (status ``'interrupted'`` when a fault stopped it; the faults in
            ``stats['faults']``).

        Raises
        ------
        RunInterrupted
            On Ctrl-C (SIGTERM in the CLI): the loop writes 0 V and stops at once, the log is
            flushed and the summary written; ``.result`` holds the ticks run (status
            ``'interrupted'``).
        """
        if ticks is None:
            dur = self.scenario.sim.duration if duration is None else duration
            if not dur > 0:
                raise ParameterError(f"duration must be > 0 s, got {dur!r}", field="duration")
            ticks = int(round(dur / self.Ts)) + 1
        st = self.settings
        sf = self.safety
        c = self.controller
        be = self.backend
        ring = RingLog(st.ring_rows, NCOLS, self.folder, st.chunk_rows)
        self.ring = ring
        self._quit = False
        if self.folder is not None:
            meta = {"scenario": self.scenario.to_dict(), "version": __version__,
                    "Ts": self.Ts, "columns": [n for n, _, _ in self.scenario.log_columns()],
                    "extra_columns": [n for n, _ in EXTRA_COLUMNS],
                    "settings": _settings_doc(st)}
            # through the open output run's journal (ehss.outputs), as every file of the folder
            write_text_atomic(self.folder / "rt_meta.json", json.dumps(meta, indent=1))
        self.realtime = request_realtime(st.priority, st.cpu)
        # ---- everything the loop touches, bound and allocated now
        P, I, X = c.P, c.I, c.X
        sv, dX, lp = c._sv, c._dX, c._loop
        control_sample = c._control_sample
        fused = self._compiled_tick()
        self.fused = fused is not None
        Xlog = X.copy()
        rd = np.zeros(L.NRD)
        T = np.zeros(NT)
        scratch_row = np.zeros(NCOLS)  # written when the ring is full (the row is dropped)
        a = self._tick_args(c, be, rd, Xlog, T)
        inp = np.zeros(NIN)
        dac_on = bool(self.actuator)
        dac_lo, dac_hi, dac_bits = self._dac
        Ts, Ts_ns = self.Ts, self.Ts_ns
        t0 = self.scenario.sim.t0
        paced = st.paced
        spin_ns = int(st.spin * 1e9)
        wait_ns = int((0.5 * Ts if st.reply_wait is None else st.reply_wait) * 1e9) if paced \
            else int(st.reply_timeout * 1e9)
        m_steps = int(I[L.I_M])
        dt = float(P[L.P_DT])
        nan = math.nan
        monotonic_ns = time.monotonic_ns
        sleep = time.sleep
        poll, send = be.poll, be.send
        x = L.NL
        overruns = 0
        skipped = 0
        late_max = 0
        compute = np.zeros(ticks)
        io_time = np.zeros(ticks)
        lateness = np.zeros(ticks)
        rtts = np.zeros(ticks)
        errors_seen = be.errors
        self._warm_up(a, fused)
        if hasattr(be, "warm_up"):  # the backend's own compiled code (a datagram codec)
            be.warm_up()
        if hasattr(be, "drain"):
            be.drain()
        if sf.arm():  # a run starts the law from its initial values (a no-op on a fresh one)
            c.restart()
        if start:
            sf.start()
        # the readings of tick 0: a sample request, carrying the safe command (0 V is the
        # D/A's mid-scale code, not code 0, which is full negative drive)
        safe_code = dac_code(0.0, dac_lo, dac_hi, dac_bits) if dac_on else 0
        be.send(0, pr.Q_RESET | pr.Q_SAFE, safe_code, 0.0, 0.0)
        ring.start()
        old_switch = sys.getswitchinterval()
        sys.setswitchinterval(1e-4)  # the writer thread must not keep the GIL for 5 ms
        gc.collect()
        gc.freeze()
        gc_was = gc.isenabled()
        gc.disable()
        k = 0
        interrupted = None
        start_ns = monotonic_ns()
        try:
            while k < ticks:
                deadline = start_ns + k * Ts_ns
                if paced:
                    now = monotonic_ns()
                    if deadline - now > spin_ns:
                        sleep((deadline - now - spin_ns) * 1e-9)
                    while monotonic_ns() < deadline:
                        pass
                # ---- the tick's work: compute_time runs from here to `end` below
                began = monotonic_ns()
                late = began - deadline
                if paced and late >= Ts_ns:  # a whole period missed: an overrun
                    overruns += 1
                    skipped += late // Ts_ns
                    sf.overrun(k, late * 1e-9)
                    start_ns += (late // Ts_ns) * Ts_ns  # re-anchor: one overrun per stall
                if self._pending_state or self._pending_params is not None:
                    self._apply_pending(k)
                    if self._quit or sf.state == STOPPED:  # the host ended the run
                        break
                t = t0 + k * Ts
                try:
                    got = poll(k, began + wait_ns) == GOT
                    read_exc = None
                except Exception as exc:  # noqa: BLE001 (a driver's error: FAULT, 0 V)
                    got, read_exc = False, exc
                polled = monotonic_ns()
                while be.errors > errors_seen:
                    errors_seen += 1
                    sf.link_error(k, be.last_error)
                if read_exc is not None:
                    sf.io_error(k, "read", read_exc)
                elif got:
                    sf.reply_ok()
                else:
                    sf.reply_missed(k)
                sf.check_heartbeat(k, polled)  # before the command: 0 V in this tick
                run = sf.state == RUN
                row = ring.row()
                log_it = row is not None
                if not log_it:
                    row = scratch_row
                late_s = late * 1e-9 if paced else 0.0
                rtt_s = be.rtt_ns * 1e-9 if got else nan
                missed = 0.0 if got else 1.0
                tlog = t0 + (k * m_steps) * dt
                flags = be.flags
                tick_inputs(inp, run, got, flags, t, k, tlog, log_it, missed, late_s, rtt_s,
                            self.epoch)
                law_exc = None
                try:
                    if fused is not None:
                        check = fused(a, inp, row)
                    else:
                        check, go = tick_pre(a, inp)
                        if go:
                            control_sample(t, X, sv, dX, lp)
                        check = tick_post(check, go == 1, a, inp, row)
                except Exception as exc:  # noqa: BLE001 (the law raised: FAULT, 0 V)
                    law_exc = exc
                    inp[IN_RUN] = 0.0  # the command of a state other than RUN: 0 V
                    check = tick_post(K_NONE, False, a, inp, row)
                if (check and check != K_BARRIER_HIT) or law_exc is not None:
                    run = False  # a fault found in this tick: its command is already 0 V
                sending = monotonic_ns()
                try:
                    send(k, pr.Q_ADVANCE if run else pr.Q_ADVANCE | pr.Q_SAFE, int(T[T_CODE]),
                         T[T_U_OUT], T[T_Q_OUT])
                    write_exc = None
                except Exception as exc:  # noqa: BLE001 (FAULT, and 0 V at once)
                    write_exc = exc
                now = monotonic_ns()
                if law_exc is not None:
                    sf.law_error(k, law_exc)
                if check:  # recorded once the safe command is out
                    self._record(check, k, a, flags)
                if write_exc is not None:
                    sf.io_error(k, "write", write_exc)
                    row[x + E_UCMD] = self._safe_write(k, safe_code)
                sf.decay()
                lateness[k] = late_s
                rtts[k] = rtt_s
                if late > late_max:
                    late_max = late
                end = monotonic_ns()
                compute[k] = ct = (end - began) * 1e-9
                io_time[k] = iot = ((polled - began) + (now - sending)) * 1e-9
                if log_it:
                    row[x + E_STATE] = sf.state
                    row[x + E_CAUSE] = sf.cause
                    row[x + E_COMPUTE] = ct
                    row[x + E_IO] = iot
                    ring.commit_row()
                k += 1
                if stop_on_fault and sf.state == FAULT:
                    break
        except KeyboardInterrupt as exc:  # Ctrl-C (SIGTERM in the CLI): stop, keep the log
            interrupted = exc
        finally:
            if gc_was:
                gc.enable()
            gc.unfreeze()
            sys.setswitchinterval(old_switch)
            if sf.state != FAULT:
                sf.stop()
            # the safe command once more (a real D/A holds its last value after the loop)
            self._safe_write(k, safe_code, pr.Q_SAFE)
            ring.close()
            if self.after_loop is not None:
                self.after_loop()
        n = k + 1 if ring.count + ring.dropped > k else k  # (an interrupt after the commit)
        self.stats = _timing_stats(compute[:n], lateness[:n], rtts[:n], paced, io_time[:n])
        self.stats.update({"ticks": n, "overruns": overruns, "periods_skipped": skipped,
                           "log_rows_dropped": ring.dropped, "log_chunks": ring.chunks,
                           "log_error": ring.error,
                           "realtime": self.realtime, "param_changes": self.param_log})
        signum = 0 if interrupted is None else getattr(interrupted, "signal_number", 2)
        summary = {**sf.summary(), **self.stats}
        if signum:
            summary["interrupted_by"] = "SIGTERM" if signum == 15 else "SIGINT"
        if self.folder is not None:
            write_text_atomic(self.folder / "rt_summary.json",
                              json.dumps(summary, indent=1, default=str))
        rows = ring.all_rows()
        status = "ok" if sf.state == STOPPED and not signum else "interrupted"
        said = [f"FAULT {f['cause']} at tick {f['tick']}" for f in sf.faults]
        if signum:
            said.append(f"interrupted by {summary['interrupted_by']} at tick {n}")
        res = rows_to_result(rows, self.scenario.to_dict(), status=status,
                             message="; ".join(said) if status != "ok" else "",
                             stats={"target": {k: v for k, v in summary.items()
                                               if k != "faults"}, "faults": sf.faults})
        if signum:
            raise RunInterrupted(res.message, time=n * self.Ts, result=res,
                                 signal_number=signum)
        return res

    def _safe_write(self, k: int, safe_code: int, flags: int = pr.Q_ADVANCE | pr.Q_SAFE):
        """Write 0 V (the D/A's mid-scale ``safe_code``) for tick ``k`` outside the tick's own
        write: after a write that raised, and once more when the loop ends. Returns the
        command written, 0.0, or NaN when this write raised too (nothing more can be done
        from here; the fault is recorded)."""
        self.safety.limit(0.0)  # not in RUN: the limiter's slew memory restarts at 0 V
        try:
            self.backend.send(k, flags, safe_code, 0.0, 0.0)
        except Exception:  # noqa: BLE001
            return math.nan
        return 0.0


def measure_round_trip(backend, n: int = 1000, timeout: float = 0.1) -> np.ndarray:
    """Round trips [s] of ``n`` sample requests (no advance) to a datagram bench, each sent
    when the previous reply arrived: the link and the bench's service time, without the
    loop's wait for its deadline (which the ``round_trip`` column includes when paced). NaN
    for a request that got no reply within ``timeout``."""
    from ehss.realtime.links import DatagramBackend

    if not isinstance(backend, DatagramBackend):
        raise EhssError("the round trip is measured against a datagram bench (udp, mock)")
    out = np.full(n, np.nan)
    backend.send(0, pr.Q_RESET, 0, 0.0, 0.0)
    backend.poll(0, time.monotonic_ns() + int(timeout * 1e9))
    for i in range(n):
        t = time.monotonic_ns()
        backend.send(0, 0, 0, 0.0, 0.0)
        if backend.poll(0, t + int(timeout * 1e9)) == GOT:
            out[i] = (time.monotonic_ns() - t) * 1e-9
    return out


def _timing_stats(compute, lateness, rtt, paced, io_time=None) -> dict:
    def pct(a, q):
        a = a[np.isfinite(a)]
        return float(np.percentile(a, q)) if a.size else None

    out = {"compute_p50_s": pct(compute, 50), "compute_p99_s": pct(compute, 99),
           "compute_max_s": float(compute.max()) if compute.size else None,
           "round_trip_p50_s": pct(rtt, 50), "round_trip_p99_s": pct(rtt, 99),
           "paced": paced}
    if io_time is not None:  # the backend's poll and send within compute_time
        out.update({"io_p50_s": pct(io_time, 50), "io_p99_s": pct(io_time, 99),
                    "work_p50_s": pct(compute - io_time, 50),
                    "work_p99_s": pct(compute - io_time, 99)})
    if paced:
        out.update({"lateness_p50_s": pct(lateness, 50), "lateness_p99_s": pct(lateness, 99),
                    "lateness_p999_s": pct(lateness, 99.9),
                    "lateness_max_s": float(lateness.max()) if lateness.size else None})
    return out


def _settings_doc(st: RtSettings) -> dict:
    d = {k: getattr(st, k) for k in RtSettings.FIELDS}
    d["limits"] = {f.name: getattr(st.limits, f.name) for f in dataclasses.fields(SafetyLimits)
                   if f.name != "extra"}
    return json.loads(json.dumps(d, default=str))


__all__ = ["EXTRA_COLUMNS", "CAUSES", "STATE_NAMES", "RingLog", "RtSettings", "Target",
           "load_rt_log", "measure_round_trip", "request_realtime", "rows_to_result"]
