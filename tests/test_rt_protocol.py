"""The bench datagrams (ehss.realtime.protocol): round trips, and a decoder that never raises
and never accepts garbage."""

import dataclasses
import math
import struct
import zlib

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from ehss.plant.signal_chain import (
    BENCH_DISPLACEMENT_SENSOR,
    adc_code,
    code_to_physical,
    current_to_voltage,
    physical_to_current,
    sense,
    transmit,
)
from ehss.realtime import protocol as pr


def test_sizes_are_the_documented_ones():
    assert pr.REQUEST_SIZE == 44 and pr.REPLY_SIZE == 72
    assert pr.REQUEST_SIZE < pr.MAX_DATAGRAM and pr.REPLY_SIZE < pr.MAX_DATAGRAM


def test_request_round_trip_and_crc_position():
    buf = bytearray(pr.MAX_DATAGRAM)
    n = pr.encode_request(buf, 123456, pr.Q_ADVANCE | pr.Q_SAFE, -5, 2048, -1.25, 3.5e-5)
    assert n == pr.REQUEST_SIZE
    assert bytes(buf[:4]) == b"EHSq"
    (crc,) = struct.unpack_from("<I", buf, n - 4)
    assert crc == zlib.crc32(bytes(buf[:n - 4]))
    err, f = pr.decode_request(buf, n)
    assert err == pr.E_OK
    assert f == (123456, pr.Q_ADVANCE | pr.Q_SAFE, -5, 2048, -1.25, 3.5e-5)


def test_reply_round_trip_keeps_nan_for_the_safety_layer():
    buf = bytearray(pr.MAX_DATAGRAM)
    n = pr.encode_reply(buf, 7, pr.R_SIMULATED, 11, 22, 1, 65535, 3, 0, 1, 2, 0.01,
                        math.nan, -2e6)
    err, f = pr.decode_reply(buf, n)
    assert err == pr.E_OK
    assert f[:10] == (7, pr.R_SIMULATED, 11, 22, 1, 65535, 3, 0, 1, 2)
    assert f[10] == 0.01 and math.isnan(f[11]) and f[12] == -2e6


def test_each_kind_of_damage_is_named():
    buf = bytearray(pr.MAX_DATAGRAM)
    n = pr.encode_reply(buf, 1, 0, 0, 0, 1, 2, 3, 0, 0, 0, 0.0, 0.0, 0.0)
    good = bytes(buf[:n])
    assert pr.decode_reply(good[:-1], n - 1) == (pr.E_SIZE, None)
    assert pr.decode_reply(b"XXXX" + good[4:], n)[0] == pr.E_MAGIC
    v2 = bytearray(good)
    struct.pack_into("<H", v2, 4, 2)
    assert pr.decode_reply(v2, n)[0] == pr.E_VERSION
    flipped = bytearray(good)
    flipped[30] ^= 1
    assert pr.decode_reply(flipped, n)[0] == pr.E_CRC
    # a valid CRC over an impossible field (status 9) is still refused
    bad = bytearray(good)
    bad[40] = 9
    struct.pack_into("<I", bad, n - 4, zlib.crc32(bytes(bad[:n - 4])))
    assert pr.decode_reply(bad, n)[0] == pr.E_FIELD
    # a request is not a reply
    q = bytearray(pr.MAX_DATAGRAM)
    m = pr.encode_request(q, 1, 0, 0, 0, 0.0, 0.0)
    assert pr.decode_reply(q, m)[0] == pr.E_SIZE


@settings(max_examples=400, deadline=None, derandomize=True)
@given(st.binary(max_size=200))
def test_garbage_never_raises_and_never_decodes(data):
    for decode in (pr.decode_reply, pr.decode_request):
        err, f = decode(data, len(data))
        assert (err == pr.E_OK) == (f is not None)
        assert err != pr.E_OK  # 2**-32 per valid-looking frame: never with these sizes


@settings(max_examples=300, deadline=None, derandomize=True)
@given(st.integers(0, pr.REPLY_SIZE - 1), st.integers(1, 255))
def test_any_single_byte_error_is_caught(pos, xor):
    buf = bytearray(pr.MAX_DATAGRAM)
    n = pr.encode_reply(buf, 99, pr.R_SIMULATED, 1, 2, 100, 200, 300, 0, 0, 0, 0.1, 0.2, 0.3)
    buf[pos] ^= xor
    err, f = pr.decode_reply(buf, n)
    assert err != pr.E_OK and f is None


@settings(max_examples=100, deadline=None, derandomize=True)
@given(st.binary(min_size=0, max_size=100), st.integers(-10, 1000))
def test_wrong_lengths_never_raise(data, n):
    err, f = pr.decode_reply(data, n)
    assert err != pr.E_OK and f is None


def test_transmit_then_code_to_physical_is_sense():
    s = BENCH_DISPLACEMENT_SENSOR
    a = dataclasses.replace(s, gain_error=0.01, offset_error=1e-5, noise_std=2e-6).to_array()
    for value, noise in ((0.0123, 0.3), (-0.04, -1.2), (0.049, 2.0)):
        code, status, cur = transmit(value, a, noise)
        r, st_ = sense(value, a, noise)
        assert status == st_ == 0
        assert code_to_physical(code, s.lo, s.hi, *s.adc_range, s.adc_bits) == r
        i = physical_to_current(value * 1.01 + 1e-5, s.lo, s.hi) + 16 / (s.hi - s.lo) * 2e-6 \
            * noise
        assert cur == i
        assert code == adc_code(current_to_voltage(i), *s.adc_range, s.adc_bits)
    # a broken wire: the status says so and sense gives NaN
    ideal = dataclasses.replace(s, gain_error=0.0, offset_error=0.0, noise_std=0.0).to_array()
    code, status, cur = transmit(-0.06, ideal, 0.0)
    assert status == 1 and cur < 3.6
    assert np.isnan(sense(-0.06, ideal, 0.0)[0])


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.binary(max_size=200))
def test_the_compiled_crc_is_zlibs(data):
    assert pr.crc32(np.frombuffer(data, dtype=np.uint8), len(data)) == zlib.crc32(data)


def test_reply_into_decodes_in_place_and_checks_the_tick():
    """The target's per-tick decoder writes the fields into its buffers only for a valid reply
    of the tick it waits for: a stale or a future one is refused and leaves them as they were."""
    buf = bytearray(pr.MAX_DATAGRAM)
    n = pr.encode_reply(buf, 41, pr.R_SIMULATED, -3, 9, 1, 65535, 3, 0, 1, 2, 0.01, -2.5, 1e6)
    u8 = np.frombuffer(buf, dtype=np.uint8)
    meta, codes, status = np.zeros(4, dtype=np.int64), np.zeros(3), np.zeros(3, dtype=np.int64)
    x = np.zeros(3)
    for want, err in ((40, pr.E_FUTURE), (42, pr.E_STALE)):
        assert pr.reply_into(u8, n, want, meta, codes, status, x.view(np.uint8)) == err
        assert not codes.any() and not x.any() and meta[0] == 41
    assert pr.reply_into(u8, n, 41, meta, codes, status, x.view(np.uint8)) == pr.E_OK
    assert meta.tolist() == [41, pr.R_SIMULATED, -3, 9]
    assert codes.tolist() == [1.0, 65535.0, 3.0] and status.tolist() == [0, 1, 2]
    assert x.tolist() == [0.01, -2.5, 1e6]


def test_the_compiled_request_is_the_documented_layout():
    buf = bytearray(pr.MAX_DATAGRAM)
    n = pr.encode_request(buf, 2**32 + 5, pr.Q_ADVANCE | pr.Q_SAFE, -7, 4095, -1.25, 3.5e-5)
    body = struct.pack("<4sHHIqIdd", b"EHSq", pr.VERSION, 5, 5, -7, 4095, -1.25, 3.5e-5)
    assert n == pr.REQUEST_SIZE and bytes(buf[:n]) == body + struct.pack("<I", zlib.crc32(body))
