"""I/O backends of the real-time target, and a fault-injecting link for tests.

A backend gives the loop, per tick, the raw readings of the three transmitters and takes the
command. The loop calls :meth:`send` (the command of tick k, or 0 V when not in RUN) and
:meth:`poll` (wait until a deadline for the readings of tick k); the readings land in
preallocated arrays: :attr:`codes` (A/D codes, float64[3]), :attr:`status` (loop status
from the conditioner, int64[3]), :attr:`truth` (x1, x2, x3 of a simulated bench, or the ideal
readings when :attr:`ideal`), :attr:`flags`.

* :class:`UdpBackend`: the simulated bench of ``ehss bench serve`` over UDP.
* :class:`MockBackend`: a :class:`~ehss.realtime.bench.BenchCore` in the same process, reached
  through the same datagrams (encoded, optionally mangled by a :class:`LinkFaults`, decoded):
  deterministic, for tests and rehearsals.
* the Comedi backend for the paper's boards lives in :mod:`ehss.realtime.comedi`.

:class:`UdpFaultProxy` puts the same :class:`LinkFaults` between a target and a bench process.

Link errors (a datagram that does not decode, or a reply for another tick: a duplicate, a
stale or reordered one) are counted in :attr:`errors` with the last kind in
:attr:`last_error`; the safety layer turns them into faults.
"""

from __future__ import annotations

import collections
import socket
import time

import numpy as np

from ehss.realtime import protocol as pr

GOT, MISSED = 1, 0


class DatagramBackend:
    """What the UDP and the mock backend share: encoding, decoding, sequence checks."""

    simulated = True

    def __init__(self):
        self.tx = bytearray(pr.MAX_DATAGRAM)
        self.rx = bytearray(pr.MAX_DATAGRAM)
        self._rx_u8 = np.frombuffer(self.rx, dtype=np.uint8)  # the same bytes
        self._tx_u8 = np.frombuffer(self.tx, dtype=np.uint8)
        self._f2 = np.zeros(2)
        self._meta = np.zeros(4, dtype=np.int64)
        self.codes = np.zeros(3)
        self.status = np.zeros(3, dtype=np.int64)
        self.truth = np.zeros(3)
        self._truth_u8 = self.truth.view(np.uint8)
        self.flags = 0
        self.errors = 0
        self.last_error = ""
        self.rtt_ns = 0
        self.sent = 0

    # subclasses: _transmit(n) sends tx[:n]; _receive(timeout_s) -> n or None
    def send(self, seq: int, flags: int, u_code: int, u: float, q: float) -> None:
        n = pr.request_into(self._tx_u8, seq, flags, time.monotonic_ns(), u_code, u, q,
                            self._f2)
        self.sent += 1
        self._transmit(n)

    def poll(self, seq: int, deadline_ns: int) -> int:
        """Wait until ``deadline_ns`` (monotonic) for the reply of tick ``seq``."""
        while True:
            left = (deadline_ns - time.monotonic_ns()) * 1e-9
            n = self._receive(left if left > 0.0 else 0.0)
            if n is None:
                return MISSED
            # decoded in place (protocol.reply_into): the fields land in codes, status,
            # truth only for a valid reply of tick seq
            err = pr.reply_into(self._rx_u8, n, seq, self._meta, self.codes, self.status,
                                self._truth_u8)
            if err:
                self.errors += 1
                self.last_error = pr.ERROR_NAMES[err]
                continue
            self.flags = int(self._meta[1])
            self.rtt_ns = time.monotonic_ns() - int(self._meta[2])
            return GOT

    def warm_up(self) -> None:
        """Encode and decode one datagram each way on scratch buffers: numba loads the
        compiled codec on its first call, which must not be a tick's (before, the first
        tick's poll paid it: about 2.5 s on a loaded 2-core machine, a missed reply)."""
        tx = np.zeros(pr.MAX_DATAGRAM, dtype=np.uint8)
        pr.request_into(tx, 0, 0, 0, 0, 0.0, 0.0, np.zeros(2))
        buf = bytearray(pr.MAX_DATAGRAM)
        n = pr.encode_reply(buf, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0.0, 0.0, 0.0)
        pr.reply_into(np.frombuffer(buf, dtype=np.uint8), n, 0, np.zeros(4, dtype=np.int64),
                      np.zeros(3), np.zeros(3, dtype=np.int64), np.zeros(3).view(np.uint8))

    def close(self) -> None:
        pass


class UdpBackend(DatagramBackend):
    """The bench at ``host:port`` over UDP (``ehss bench serve``)."""

    def __init__(self, host: str = "127.0.0.1", port: int = 47010):
        super().__init__()
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.connect((host, port))
        self.sock.setblocking(False)
        self._txv = memoryview(self.tx)

    def _transmit(self, n: int) -> None:
        try:
            self.sock.send(self._txv[:n])
        except OSError:  # e.g. ECONNREFUSED from a previous datagram: the bench is gone
            pass

    def _receive(self, timeout: float):
        # a reply is usually queued already (paced: it came during the previous period): one
        # non-blocking recv; only when none is there, wait for one up to the timeout
        try:
            return self.sock.recv_into(self.rx)
        except BlockingIOError:
            pass
        except OSError:  # ECONNREFUSED: nothing listens on the bench port
            return None
        if not timeout > 0.0:
            return None
        self.sock.settimeout(timeout)
        try:
            return self.sock.recv_into(self.rx)
        except (BlockingIOError, TimeoutError, OSError):
            return None
        finally:
            self.sock.setblocking(False)

    def drain(self) -> None:
        """Drop whatever is queued (before a new run)."""
        while self._receive(0.0) is not None:
            pass

    def close(self) -> None:
        self.sock.close()


class LinkFaults:
    """Deterministic datagram mangling by tick: rules ``(direction, kind, first, last)`` with
    direction ``'request'`` or ``'reply'`` and kind ``'drop'``, ``'duplicate'``, ``'delay'``
    (held back one datagram), ``'reorder'`` (swapped with the next) or ``'corrupt'`` (one byte
    flipped), applied to datagrams whose tick is in ``[first, last]``."""

    def __init__(self, rules=()):
        self.rules = tuple(rules)
        self._held = {"request": collections.deque(), "reply": collections.deque()}

    def apply(self, direction: str, data: bytes, tick: int) -> list[bytes]:
        out = []
        held = self._held[direction]
        kind = None
        for d, k, a, b in self.rules:
            if d == direction and a <= tick <= b:
                kind = k
                break
        if kind == "drop":
            pass
        elif kind == "duplicate":
            out += [data, data]
        elif kind == "corrupt":
            buf = bytearray(data)
            buf[len(buf) // 2] ^= 0x5A
            out.append(bytes(buf))
        elif kind in ("delay", "reorder"):
            held.append(data)
            if kind == "reorder" and len(held) > 1:
                out += [held.pop(), held.popleft()]
            return out
        else:
            out.append(data)
        while held and kind != "delay":
            out.append(held.popleft())
        return out


class UdpFaultProxy:
    """A UDP proxy between a target and a bench that mangles the datagrams with a
    :class:`LinkFaults` (by tick, so deterministic): point the target at :attr:`port`."""

    def __init__(self, bench_port: int, faults: LinkFaults, host: str = "127.0.0.1"):
        self.faults = faults
        self.bench = (host, bench_port)
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind((host, 0))
        self.port = self.front.getsockname()[1]
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.back.connect(self.bench)
        self._client = None
        self._stop = False
        import threading

        self._threads = [threading.Thread(target=self._up, daemon=True),
                         threading.Thread(target=self._down, daemon=True)]

    def start(self) -> UdpFaultProxy:
        for th in self._threads:
            th.start()
        return self

    def _up(self) -> None:
        self.front.settimeout(0.1)
        while not self._stop:
            try:
                data, addr = self.front.recvfrom(pr.MAX_DATAGRAM)
            except (TimeoutError, OSError):
                continue
            self._client = addr
            for d in self.faults.apply("request", data, int.from_bytes(data[8:12], "little")):
                try:
                    self.back.send(d)
                except OSError:
                    pass

    def _down(self) -> None:
        self.back.settimeout(0.1)
        while not self._stop:
            try:
                data = self.back.recv(pr.MAX_DATAGRAM)
            except (TimeoutError, OSError):
                continue
            for d in self.faults.apply("reply", data, int.from_bytes(data[8:12], "little")):
                if self._client is not None:
                    self.front.sendto(d, self._client)

    def close(self) -> None:
        self._stop = True
        for th in self._threads:
            th.join(1.0)
        self.front.close()
        self.back.close()


class MockBackend(DatagramBackend):
    """A bench core in this process behind the datagram codec (see the module docstring);
    ``faults`` mangles the datagrams, ``on_request(seq, flags, u_code, u, q)`` sees every
    command written (tests check that FAULT writes 0 V)."""

    def __init__(self, core, faults: LinkFaults | None = None, on_request=None):
        super().__init__()
        self.core = core
        self.faults = faults
        self.on_request = on_request
        self._inbox = collections.deque()

    def send(self, seq, flags, u_code, u, q):
        if self.on_request is not None:
            self.on_request(seq, flags, u_code, u, q)
        super().send(seq, flags, u_code, u, q)

    def _transmit(self, n: int) -> None:
        data = bytes(self.tx[:n])
        seq = int.from_bytes(data[8:12], "little")
        reqs = self.faults.apply("request", data, seq) if self.faults else (data,)
        for d in reqs:
            size = self.core.handle(d, len(d), time.monotonic_ns())
            if size:
                rep = bytes(self.core.tx[:size])
                tick = int.from_bytes(rep[8:12], "little")
                for r in (self.faults.apply("reply", rep, tick) if self.faults else (rep,)):
                    self._inbox.append(r)

    def _receive(self, timeout: float):
        if not self._inbox:
            return None
        d = self._inbox.popleft()
        n = len(d)
        if n > len(self.rx):
            return len(self.rx) + 1  # too long: decodes as E_SIZE
        self.rx[:n] = d
        return n


__all__ = ["GOT", "MISSED", "DatagramBackend", "LinkFaults", "MockBackend", "UdpBackend",
           "UdpFaultProxy"]
