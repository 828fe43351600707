"""The bench datagrams: one fixed-format binary datagram per tick each way (UDP).

This module is the one place the wire format is defined; ``ehss rt run`` (the target) and
``ehss bench serve`` (the simulated bench) both use it. All fields are little-endian, packed
(no padding); the last four bytes of each datagram are the CRC-32 (``zlib.crc32``, the
IEEE 802.3 polynomial) of every byte before them.

Request, target -> bench (:data:`REQUEST`, 44 bytes)
----------------------------------------------------

====== ==== ======== ===============================================================
offset size type     field
====== ==== ======== ===============================================================
0      4    4s       magic ``b"EHSq"``
4      2    uint16   protocol version (:data:`VERSION`)
6      2    uint16   flags: ``Q_ADVANCE`` 1 (apply the command, advance one tick, reply
                     with the readings of the next tick), ``Q_RESET`` 2 (restart the
                     simulated plant at t0), ``Q_SAFE`` 4 (the target is not in RUN: the
                     command is the safe 0 V)
8      4    uint32   seq: the tick k this command belongs to (a sample request without
                     ``Q_ADVANCE`` asks for the readings of tick k)
12     8    int64    target time at sending [ns, ``time.monotonic_ns``]
20     4    uint32   D/A code of the command (the 12-bit ACL-6126 convention of
                     :mod:`ehss.plant.signal_chain`; used when the bench has a D/A)
24     8    float64  the command u [V] (used by a bench without a D/A)
32     8    float64  the commanded load flow Q_L [m^3/s] (a flow-input plant)
40     4    uint32   CRC-32 of bytes 0..39
====== ==== ======== ===============================================================

Reply, bench -> target (:data:`REPLY`, 72 bytes)
------------------------------------------------

====== ==== ======== ===============================================================
offset size type     field
====== ==== ======== ===============================================================
0      4    4s       magic ``b"EHSr"``
4      2    uint16   protocol version
6      2    uint16   flags: ``R_SIMULATED`` 1 (the truth fields hold the simulated plant's
                     state), ``R_IDEAL`` 2 (no sensor chain: the readings are the float
                     fields, the codes are 0), ``R_PLANT_LIMIT`` 4, ``R_PLANT_NONFINITE`` 8,
                     ``R_RESYNC`` 16 (the bench held the command over ticks whose requests
                     it never received)
8      4    uint32   seq: the tick whose readings these are
12     8    int64    the request's target time, echoed [ns] (round-trip measurement)
20     8    int64    bench time at sending [ns, the bench's monotonic clock]
28     12   3 uint32 raw A/D codes: displacement, chamber pressure p1, chamber pressure p2
40     3    3 uint8  loop status of each transmitter (NE43, from the conditioner: 0 ok,
                     1 wire break < 3.6 mA, 2 over-range > 21 mA, 3 invalid)
43     1    uint8    reserved (0)
44     24   3 f64    x1 [m], x2 [m/s], x3 = p_L [Pa]: the simulated plant's true state
                     (diagnostics; the law never reads them), or with ``R_IDEAL`` the
                     ideal readings x1 and p_L
68     4    uint32   CRC-32 of bytes 0..67
====== ==== ======== ===============================================================

The raw codes are turned into SI on the target with the bench's own scaling,
code -> V -> mA -> SI (:func:`ehss.simulation.kernel.readings_from_codes`, built on
:mod:`ehss.plant.signal_chain`).

Decoding never raises: :func:`decode_request` and :func:`decode_reply` return an error code
(:data:`E_OK`, ``E_SIZE``, ``E_MAGIC``, ``E_VERSION``, ``E_CRC``, ``E_FIELD``) and, only with
``E_OK``, the fields; a datagram that is not ``E_OK`` is counted as a link error and never
reaches the law. The reply is decoded by one compiled function, :func:`reply_into` (the
target's backend calls it every tick, on its receive buffer; :func:`decode_reply` wraps it),
with its own CRC-32, equal to ``zlib.crc32``.
"""

from __future__ import annotations

import math
import struct
import zlib

import numpy as np

from ehss.core.jit import inline_law, law
from ehss.core.slots import codes

VERSION = 1
MAGIC_REQUEST = b"EHSq"
MAGIC_REPLY = b"EHSr"

Q_ADVANCE, Q_RESET, Q_SAFE = 1, 2, 4
R_SIMULATED, R_IDEAL, R_PLANT_LIMIT, R_PLANT_NONFINITE, R_RESYNC = 1, 2, 4, 8, 16
_Q_KNOWN = Q_ADVANCE | Q_RESET | Q_SAFE
_R_KNOWN = R_SIMULATED | R_IDEAL | R_PLANT_LIMIT | R_PLANT_NONFINITE | R_RESYNC

ERROR_NAMES = ("ok", "size", "magic", "version", "crc", "field", "stale", "future")
E_OK, E_SIZE, E_MAGIC, E_VERSION, E_CRC, E_FIELD, E_STALE, E_FUTURE = codes("error", ERROR_NAMES)

_REQ_BODY = struct.Struct("<4sHHIqIdd")
_REP_BODY = struct.Struct("<4sHHIqq3I3BBddd")
_CRC = struct.Struct("<I")
REQUEST_SIZE = _REQ_BODY.size + 4
REPLY_SIZE = _REP_BODY.size + 4
_REP_CRC_AT = _REP_BODY.size
_REQ_CRC_AT = _REQ_BODY.size
_MAGIC_REPLY_U8 = tuple(MAGIC_REPLY)
_MAGIC_REQUEST_U8 = tuple(MAGIC_REQUEST)
MAX_DATAGRAM = 512  # receive buffers are this large: longer datagrams are E_SIZE
U32 = 0xFFFFFFFF


@inline_law
def _put(u8, o, size, v):
    """Store the little-endian ``size`` low bytes of the integer v at u8[o:o + size]."""
    for j in range(size):
        u8[o + j] = (v >> (8 * j)) & 0xFF


@law
def request_into(u8, seq, flags, host_ns, u_code, u, q, f2):
    """Pack a request into ``u8`` (uint8, at least :data:`REQUEST_SIZE`); ``f2`` is a scratch
    float64[2] whose bytes give the floats' IEEE 754 bytes. Returns its size."""
    f2_u8 = f2.view(np.uint8)
    for j in range(4):
        u8[j] = _MAGIC_REQUEST_U8[j]
    _put(u8, 4, 2, VERSION)
    _put(u8, 6, 2, flags)
    _put(u8, 8, 4, seq & U32)
    _put(u8, 12, 8, host_ns)
    _put(u8, 20, 4, u_code & U32)
    f2[0] = u
    f2[1] = q
    for j in range(16):
        u8[24 + j] = f2_u8[j]
    _put(u8, _REQ_CRC_AT, 4, crc32(u8, _REQ_CRC_AT))
    return REQUEST_SIZE


def encode_request(buf: bytearray, seq: int, flags: int, host_ns: int, u_code: int,
                   u: float, q: float) -> int:
    """Pack a request into ``buf`` (at least :data:`REQUEST_SIZE` bytes); returns its size
    (:func:`request_into`, which the target's backend calls on its own buffers)."""
    f2 = np.zeros(2)
    return request_into(np.frombuffer(buf, dtype=np.uint8), int(seq), int(flags),
                        int(host_ns), int(u_code), float(u), float(q), f2)


def encode_reply(buf: bytearray, seq: int, flags: int, echo_ns: int, bench_ns: int,
                 c0: int, c1: int, c2: int, s0: int, s1: int, s2: int,
                 x1: float, x2: float, x3: float) -> int:
    """Pack a reply into ``buf`` (at least :data:`REPLY_SIZE` bytes); returns its size."""
    _REP_BODY.pack_into(buf, 0, MAGIC_REPLY, VERSION, flags, seq & U32, echo_ns, bench_ns,
                        c0 & U32, c1 & U32, c2 & U32, s0, s1, s2, 0, x1, x2, x3)
    _CRC.pack_into(buf, _REP_BODY.size, zlib.crc32(memoryview(buf)[:_REP_BODY.size]))
    return REPLY_SIZE


def _check(buf, n: int, size: int, body: struct.Struct, magic: bytes) -> int:
    if n != size or len(buf) < size:
        return E_SIZE
    if bytes(buf[0:4]) != magic:
        return E_MAGIC
    (version,) = struct.unpack_from("<H", buf, 4)
    if version != VERSION:
        return E_VERSION
    (crc,) = _CRC.unpack_from(buf, body.size)
    if crc != zlib.crc32(memoryview(buf)[:body.size]):
        return E_CRC
    return E_OK


def decode_request(buf, n: int):
    """``(error, fields)``: fields = (seq, flags, host_ns, u_code, u, q) when error is E_OK,
    else None. Never raises."""
    try:
        err = _check(buf, n, REQUEST_SIZE, _REQ_BODY, MAGIC_REQUEST)
        if err:
            return err, None
        _, _, flags, seq, host_ns, code, u, q = _REQ_BODY.unpack_from(buf, 0)
        if flags & ~_Q_KNOWN:
            return E_FIELD, None
        return E_OK, (seq, flags, host_ns, code, u, q)
    except Exception:  # noqa: BLE001 (a decoder of untrusted bytes must not raise)
        return E_SIZE, None


def _crc_table() -> np.ndarray:
    t = np.zeros(256, dtype=np.int64)
    for i in range(256):
        c = i
        for _ in range(8):
            c = (c >> 1) ^ 0xEDB88320 if c & 1 else c >> 1
        t[i] = c
    return t


_CRC_TABLE = _crc_table()  # the reflected IEEE 802.3 polynomial, as zlib's


@inline_law
def crc32(u8, n):
    """CRC-32 of u8[:n] (uint8), equal to ``zlib.crc32``."""
    c = 0xFFFFFFFF
    for i in range(n):
        c = _CRC_TABLE[(c ^ u8[i]) & 0xFF] ^ (c >> 8)
    return c ^ 0xFFFFFFFF


@inline_law
def _le(u8, o, size):
    """The little-endian unsigned integer of u8[o:o + size] (size <= 4), or for size 8 the
    int64 of the two's complement."""
    v = 0
    for j in range(size):
        v |= np.int64(u8[o + j]) << (8 * j)
    return v


@law
def reply_into(u8, n, want, meta, codes, status, truth_u8):
    """Decode a reply of ``n`` bytes in ``u8`` (uint8): returns its error code (``E_*``) and,
    only with ``E_OK``, writes meta = (seq, flags, echo_ns, bench_ns), codes (float64[3]),
    status (int64[3]) and the three floats into ``truth_u8`` (the bytes of a float64[3]).
    With ``want >= 0`` a reply for another tick is ``E_STALE`` (older) or ``E_FUTURE`` and
    writes nothing but meta[0]. Never raises."""
    if n != REPLY_SIZE or u8.size < REPLY_SIZE:
        return E_SIZE
    for j in range(4):
        if u8[j] != _MAGIC_REPLY_U8[j]:
            return E_MAGIC
    if _le(u8, 4, 2) != VERSION:
        return E_VERSION
    if _le(u8, _REP_CRC_AT, 4) != crc32(u8, _REP_CRC_AT):
        return E_CRC
    flags = _le(u8, 6, 2)
    if flags & ~_R_KNOWN or u8[40] > 3 or u8[41] > 3 or u8[42] > 3 or u8[43] != 0:
        return E_FIELD
    seq = _le(u8, 8, 4)
    meta[0] = seq
    if want >= 0 and seq != (want & U32):
        return E_STALE if seq < (want & U32) else E_FUTURE
    meta[1] = flags
    meta[2] = _le(u8, 12, 8)
    meta[3] = _le(u8, 20, 8)
    for c in range(3):
        codes[c] = _le(u8, 28 + 4 * c, 4)
        status[c] = u8[40 + c]
    for j in range(24):
        truth_u8[j] = u8[44 + j]
    return E_OK


def decode_reply(buf, n: int):
    """``(error, fields)``: fields = (seq, flags, echo_ns, bench_ns, c0, c1, c2, s0, s1, s2,
    x1, x2, x3) when error is E_OK, else None. Never raises. A status byte above 3 or an
    unknown flag is E_FIELD; the codes' range and the floats' finiteness are the safety
    layer's to judge (a NaN here is a fault, not a garbled datagram). (:func:`reply_into`
    on a copy of the bytes.)"""
    try:
        if n != REPLY_SIZE or len(buf) < REPLY_SIZE:
            return E_SIZE, None
        u8 = np.frombuffer(bytes(buf[:REPLY_SIZE]), dtype=np.uint8)
        meta = np.zeros(4, dtype=np.int64)
        codes = np.zeros(3)
        status = np.zeros(3, dtype=np.int64)
        x = np.zeros(3)
        err = reply_into(u8, n, -1, meta, codes, status, x.view(np.uint8))
        if err:
            return err, None
        return E_OK, (int(meta[0]), int(meta[1]), int(meta[2]), int(meta[3]), int(codes[0]),
                      int(codes[1]), int(codes[2]), int(status[0]), int(status[1]),
                      int(status[2]), float(x[0]), float(x[1]), float(x[2]))
    except Exception:  # noqa: BLE001
        return E_SIZE, None


def finite3(a: float, b: float, c: float) -> bool:
    return math.isfinite(a) and math.isfinite(b) and math.isfinite(c)


__all__ = [
    "E_CRC", "E_FIELD", "E_FUTURE", "E_MAGIC", "E_OK", "E_SIZE", "E_STALE", "E_VERSION",
    "ERROR_NAMES",
    "MAX_DATAGRAM", "Q_ADVANCE", "Q_RESET", "Q_SAFE", "R_IDEAL", "R_PLANT_LIMIT",
    "R_PLANT_NONFINITE", "R_RESYNC", "R_SIMULATED", "REPLY_SIZE", "REQUEST_SIZE", "VERSION",
    "crc32", "decode_reply", "decode_request", "encode_reply", "encode_request", "reply_into",
    "request_into",
]
