"""The simulated bench behind the datagrams (``ehss bench serve``).

:class:`BenchCore` is a scenario's plant (any model: load-pressure or two-chamber, spool,
friction, end stops) with its sensor chain and D/A, answering one request datagram
(:mod:`ehss.realtime.protocol`) with one reply. Between two ticks it integrates the plant with
the simulator's own plant step (:func:`ehss.simulation.kernel.bench_advance`: m = T_s/dt calls
of :func:`~ehss.simulation.kernel.advance_plant`, the command switching after the computation
delay as in sampled mode), and it reads the transmitters as raw A/D codes and loop statuses
with the simulator's own sensor model (:func:`~ehss.simulation.kernel.transmit_sensors`, the
same noise samples), so a target running the scenario's controller against it reproduces
``ehss.simulate`` sample for sample.

Lock-step rules: a request ``seq = k`` with ``Q_ADVANCE`` carries the command of tick k; the
bench, at tick k, applies it, advances one period and replies with the readings of tick k+1.
A request for a later tick (its predecessors were lost) first advances the missing periods
under the held command (a valve holds its last command) and flags the reply ``R_RESYNC``; a
request for an earlier tick (a duplicate, a reordered datagram) is ignored. A request without
``Q_ADVANCE`` is answered with the current readings.

:class:`BenchServer` serves a core over UDP (loopback by default). Faults can be injected for
tests and commissioning rehearsals (:class:`Injection`): a transmitter wire break, a NaN
reading (an ideal-sensor bench), a stall (no more replies).
"""

from __future__ import annotations

import math
import socket
import threading
import time
from dataclasses import dataclass

import numpy as np

from ehss.core import layout as L
from ehss.plant.signal_chain import (
    ACTUATOR_DAC_BITS,
    ACTUATOR_DAC_VMAX,
    ACTUATOR_DAC_VMIN,
    dac_voltage,
)
from ehss.realtime import protocol as pr
from ehss.signals import eval_signals
from ehss.simulation.kernel import (
    NWIRE,
    WIRE,
    WS,
    BenchSpan,
    bench_advance,
    transmit_sensors,
    workspace,
)
from ehss.simulation.scenario import Scenario

DEFAULT_PORT = 47010


#: the faults a bench can inject (:class:`Injection`), and those that name a channel
INJECTION_KINDS = ("wire_break", "over_range", "nan", "stall")
CHANNEL_KINDS = ("wire_break", "over_range")
#: the transmitters by channel number, as ``--inject KIND@TICK:CHANNEL`` names them
INJECTION_CHANNELS = ("displacement", "pressure_1", "pressure_2")


@dataclass(frozen=True)
class Injection:
    """A fault the bench injects from tick ``tick`` on: ``'wire_break'`` (the loop current of
    ``channel`` 0/1/2 drops to 0 mA, its conditioner flags a wire break), ``'over_range'``
    (the conditioner flags ``channel`` over-range, > 21 mA), ``'nan'`` (the float fields of
    the reply become NaN: an ideal-sensor bench's readings, a simulated bench's plant state),
    ``'stall'`` (the bench stops answering).

    Parameters
    ----------
    kind : str
        One of :data:`INJECTION_KINDS`.
    tick : int
        The first tick of the fault (>= 0).
    channel : int
        The transmitter, 0 displacement, 1 pressure_1 (p1), 2 pressure_2 (p2); only
        ``wire_break`` and ``over_range`` name one.

    Raises
    ------
    ParameterError
        For any other kind, a negative or non-integer tick, a channel outside 0-2.
    """

    kind: str
    tick: int
    channel: int = 0

    def __post_init__(self):
        from ehss.errors import ParameterError

        if self.kind not in INJECTION_KINDS:
            raise ParameterError(f"inject: the kind must be one of {', '.join(INJECTION_KINDS)}"
                                 f", got {self.kind!r}", field="inject", value=self.kind)
        if isinstance(self.tick, bool) or not isinstance(self.tick, int) or self.tick < 0:
            raise ParameterError(f"inject: the tick must be an integer >= 0, got "
                                 f"{self.tick!r}", field="inject", value=self.tick)
        if isinstance(self.channel, bool) or self.channel not in range(len(INJECTION_CHANNELS)):
            raise ParameterError(f"inject: the channel must be {_CHANNELS_SAID}, got "
                                 f"{self.channel!r}", field="inject", value=self.channel)

    @classmethod
    def parse(cls, text: str) -> Injection:
        """``KIND@TICK`` or, for a transmitter fault, ``KIND@TICK:CHANNEL``, e.g.
        ``wire_break@200:0`` (the channel by number 0-2 or by name, ``pressure_1``).

        Raises
        ------
        ParameterError
            For a spec that is not one of these forms (an unknown kind, a tick that is not
            an integer >= 0, a channel outside 0-2, a channel on ``nan`` or ``stall``): the
            message quotes the spec and says the form.
        """
        from ehss.errors import ParameterError

        form = (f"--inject {text!r}: the form is KIND@TICK[:CHANNEL], KIND one of "
                f"{', '.join(INJECTION_KINDS)}, TICK an integer >= 0, CHANNEL "
                f"{_CHANNELS_SAID} (only for {' and '.join(CHANNEL_KINDS)})")
        kind, at, rest = str(text).partition("@")
        tick, colon, ch = rest.partition(":")
        if not at or kind not in INJECTION_KINDS:
            raise ParameterError(f"{form}; unknown kind {kind!r}" if at else form,
                                 field="inject", value=text)
        if not (tick.isascii() and tick.isdigit()):
            raise ParameterError(f"{form}; bad tick {tick!r}", field="inject", value=text)
        channel = 0
        if colon:
            if kind not in CHANNEL_KINDS:
                raise ParameterError(f"{form}; {kind} takes no channel", field="inject",
                                     value=text)
            if ch in INJECTION_CHANNELS:
                channel = INJECTION_CHANNELS.index(ch)
            elif ch.isascii() and ch.isdigit() and int(ch) < len(INJECTION_CHANNELS):
                channel = int(ch)
            else:
                raise ParameterError(f"{form}; bad channel {ch!r}", field="inject",
                                     value=text)
        return cls(kind, int(tick), channel)


_CHANNELS_SAID = ", ".join(f"{i} ({n})" for i, n in enumerate(INJECTION_CHANNELS))


class BenchCore:
    """A scenario's plant as a datagram-answering bench (see the module docstring)."""

    def __init__(self, scenario: Scenario, injections: tuple[Injection, ...] = ()):
        if scenario.sim.mode != "sampled":
            from ehss.errors import ParameterError

            raise ParameterError("a bench runs the sampled scenario: use sim.mode='sampled' "
                                 "with sim.Ts", field="sim.mode", value=scenario.sim.mode)
        self.scenario = scenario
        P, I, S, X = scenario.pack()
        self.P, self.I, self.S, self._X0 = P, I, S, X.copy()
        self.m = int(I[L.I_M])
        self.delay = int(I[L.I_DELAY])
        self.t0 = float(scenario.sim.t0)
        self.sensors = int(I[L.I_SENSORS]) == 1
        self.actuator = int(I[L.I_ACTUATOR]) == 1
        o = L.P_ACT
        self._dac = (float(P[o + ACTUATOR_DAC_VMIN]), float(P[o + ACTUATOR_DAC_VMAX]),
                     float(P[o + ACTUATOR_DAC_BITS]))
        self.injections = tuple(injections)
        self.W = workspace()
        self.raw = np.zeros(L.NCH * NWIRE)
        self.tx = bytearray(pr.MAX_DATAGRAM)
        self.ignored = 0
        self.resyncs = 0
        self.reset()
        self._warm_up()

    def _warm_up(self) -> None:
        """First calls of the compiled plant step and sensor model on scratch copies (numba
        loads cached code on the first call, which must not be a tick's)."""
        X = self.X.copy()
        W = self.W.copy()
        bench_advance(self.S, X, self.P, self.I, W,
                      tuple(BenchSpan(self.t0, 0, self.m, self.delay, 0.0, 0.0, 0.0, 0.0)))
        if self.sensors:
            transmit_sensors(X, self.P, self.I, 0, self.raw.copy())
        if self.actuator:
            dac_voltage(0, *self._dac)

    def reset(self) -> None:
        self.X = self._X0.copy()
        self.tick = 0
        self.Qh = 0.0
        self.uh = 0.0
        self.status = L.ST_OK
        self.W[:] = 0.0
        eval_signals(self.S, self.t0, self.W[WS.sv0], self.W[WS.tmp])

    def _advance(self, q: float, u: float) -> None:
        span = BenchSpan(self.t0, self.tick * self.m, self.m, self.delay, float(self.Qh),
                         float(self.uh), float(q), float(u))
        st = bench_advance(self.S, self.X, self.P, self.I, self.W, tuple(span))
        if st != L.ST_OK:
            self.status = st
        self.Qh, self.uh = q, u
        self.tick += 1

    def handle(self, data, n: int, now_ns: int) -> int:
        """Answer the request in ``data[:n]``; returns the reply's size in :attr:`tx`, or 0
        (no reply: a bad, stale or duplicate request, or a stalled bench)."""
        err, f = pr.decode_request(data, n)
        if err:
            self.ignored += 1
            return 0
        seq, flags, host_ns, code, u, q = f
        if flags & pr.Q_RESET:
            self.reset()
        resync = False
        if flags & pr.Q_ADVANCE:
            if seq < self.tick:
                self.ignored += 1
                return 0
            while seq > self.tick:  # requests lost: the valve held its last command
                self._advance(self.Qh, self.uh)
                resync = True
                self.resyncs += 1
            if self.actuator:
                u = float(dac_voltage(code, *self._dac))
            self._advance(q, u)
        return self.reply(host_ns, now_ns, resync)

    def reply(self, echo_ns: int, now_ns: int, resync: bool = False) -> int:
        X = self.X
        x1, x2, x3 = float(X[L.X_X1]), float(X[L.X_X2]), float(X[L.X_X3])
        flags = pr.R_SIMULATED | (pr.R_RESYNC if resync else 0)
        if self.status == L.ST_LIMIT:
            flags |= pr.R_PLANT_LIMIT
        elif self.status == L.ST_NONFINITE:
            flags |= pr.R_PLANT_NONFINITE
        r = self.raw
        if self.sensors:
            transmit_sensors(X, self.P, self.I, self.tick, r)
            c = [int(r[NWIRE * ch + WIRE.code]) for ch in L.CH]
            s = [int(r[NWIRE * ch + WIRE.status]) for ch in L.CH]
        else:
            flags |= pr.R_IDEAL
            c = [0, 0, 0]
            s = [0, 0, 0]
        for inj in self.injections:
            if self.tick >= inj.tick:
                if inj.kind == "stall":
                    return 0
                if inj.kind == "wire_break":
                    c[inj.channel] = 0
                    s[inj.channel] = 1
                elif inj.kind == "over_range":
                    s[inj.channel] = 2
                elif inj.kind == "nan":
                    x1 = x3 = math.nan
        return pr.encode_reply(self.tx, self.tick, flags, echo_ns, now_ns, c[0], c[1], c[2],
                               s[0], s[1], s[2], x1, x2, x3)


class BenchServer:
    """Serve a :class:`BenchCore` over UDP on ``host:port`` (``port=0``: any free port, see
    :attr:`port`) until :meth:`stop` or ``idle_timeout`` seconds without a request.

    ``spin=True`` polls the socket without blocking instead of sleeping in ``recv``: the bench
    then keeps a core busy, as a hardware-in-the-loop simulator on a core of its own does, and
    the target's ``send`` no longer has to wake a sleeping process (on the 2-core VM that wake-up
    was most of the send's time and of its tail; ``benchmarks/README.md``)."""

    def __init__(self, core: BenchCore, host: str = "127.0.0.1", port: int = DEFAULT_PORT,
                 idle_timeout: float | None = None, spin: bool = False):
        self.core = core
        self.spin = spin
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, port))
        self.port = self.sock.getsockname()[1]
        self.idle_timeout = idle_timeout
        self._stop = threading.Event()
        self.requests = 0

    def serve(self) -> None:
        rx = bytearray(pr.MAX_DATAGRAM)
        core = self.core
        sock = self.sock
        spin = self.spin
        if spin:
            sock.setblocking(False)
        else:
            sock.settimeout(0.05)
        last = time.monotonic()
        idle = 0
        try:
            while not self._stop.is_set():
                try:
                    n, addr = sock.recvfrom_into(rx)
                except (TimeoutError, BlockingIOError):
                    if spin:  # check the clock and the stop request only now and then
                        idle += 1
                        if idle < 4096:
                            continue
                        idle = 0
                    if self.idle_timeout is not None and time.monotonic() - last > \
                            self.idle_timeout:
                        return
                    continue
                except OSError:
                    continue
                last = time.monotonic()
                self.requests += 1
                size = core.handle(rx, n, time.monotonic_ns())
                if size:
                    try:
                        sock.sendto(memoryview(core.tx)[:size], addr)
                    except OSError:
                        pass
        finally:
            sock.close()

    def stop(self) -> None:
        self._stop.set()

    def start_thread(self) -> threading.Thread:
        th = threading.Thread(target=self.serve, name="ehss-bench", daemon=True)
        th.start()
        return th


__all__ = ["CHANNEL_KINDS", "DEFAULT_PORT", "INJECTION_CHANNELS", "INJECTION_KINDS", "BenchCore",
           "BenchServer", "Injection"]
