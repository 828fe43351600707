"""Bench signal chain (Sect. 4.2) and the compiled RNG that feeds its noise."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ehss.errors import ParameterError
from ehss.plant import signal_chain as sc
from ehss.plant.rng import (
    rng_next_u64,
    rng_normal,
    rng_normal_at,
    rng_uniform,
    rng_uniform_at,
    seed_state,
)

DISP = sc.BENCH_DISPLACEMENT_SENSOR
P1 = sc.BENCH_PRESSURE_SENSOR_P1
P2 = sc.BENCH_PRESSURE_SENSOR_P2
ACT = sc.BENCH_VALVE_ACTUATOR
GRID = np.linspace(0.0, 1.0, 1001)


# ----------------------------------------------------------------------------- RNG
def _splitmix64_reference(state: int, n: int) -> list[int]:
    """Pure-Python splitmix64 with big integers (the published algorithm)."""
    mask = (1 << 64) - 1
    out = []
    for _ in range(n):
        state = (state + 0x9E3779B97F4A7C15) & mask
        z = state
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & mask
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & mask
        out.append(z ^ (z >> 31))
    return out


def test_splitmix64_matches_reference():
    s = np.zeros(1, dtype=np.uint64)
    got = [int(rng_next_u64(s)) for _ in range(5)]
    assert got[0] == 0xE220A8397B1DCDAF  # published first output for seed 0
    assert got == _splitmix64_reference(0, 5)
    s = seed_state(123, 4)
    start = int(s[0])
    assert [int(rng_next_u64(s)) for _ in range(5)] == _splitmix64_reference(start, 5)


def test_same_seed_same_sequence_and_streams_differ():
    a, b = seed_state(7, 0), seed_state(7, 0)
    seq_a = [rng_normal(a) for _ in range(100)]
    seq_b = [rng_normal(b) for _ in range(100)]
    assert seq_a == seq_b
    c = seed_state(7, 1)
    d = seed_state(8, 0)
    seq_c = [rng_normal(c) for _ in range(100)]
    seq_d = [rng_normal(d) for _ in range(100)]
    assert seq_c != seq_a and seq_d != seq_a and seq_c != seq_d
    # independent streams: the sample correlation is within 5 sigma (1/sqrt(n)) of zero
    s1, s2 = seed_state(7, 2), seed_state(7, 3)
    n = 20000
    u = np.array([rng_normal(s1) for _ in range(n)])
    v = np.array([rng_normal(s2) for _ in range(n)])
    assert abs(np.corrcoef(u, v)[0, 1]) < 5.0 / math.sqrt(n)


def test_counter_based_draws_equal_stateful_draws():
    key = seed_state(99, 5)[0]
    s = seed_state(99, 5)
    assert [rng_uniform(s) for _ in range(10)] == [rng_uniform_at(key, k) for k in range(10)]
    s = seed_state(99, 5)
    assert [rng_normal(s) for _ in range(10)] == [rng_normal_at(key, k) for k in range(10)]


def test_normal_moments_within_statistical_tolerance():
    n = 100_000
    s = seed_state(2024, 0)
    x = np.array([rng_normal(s) for _ in range(n)])
    assert np.all(np.isfinite(x))
    # standard errors: mean 1/sqrt(n) = 3.2e-3, variance sqrt(2/n) = 4.5e-3; allow 5 sigma
    assert abs(x.mean()) < 5.0 / math.sqrt(n)
    assert abs(x.var() - 1.0) < 5.0 * math.sqrt(2.0 / n)
    s = seed_state(2024, 1)
    u = np.array([rng_uniform(s) for _ in range(n)])
    assert u.min() >= 0.0 and u.max() < 1.0
    assert abs(u.mean() - 0.5) < 5.0 * math.sqrt(1.0 / 12.0 / n)


@pytest.mark.parametrize("bad", [-1, 2**64, 1.5, "3"])
def test_seed_validation(bad):
    with pytest.raises(ParameterError) as e:
        seed_state(bad, 0)
    assert e.value.field == "seed"


# ----------------------------------------------------------------------------- stages
@pytest.mark.parametrize(("lo", "hi"), [(-0.05, 0.05), (0.0, 25e6), (0.0, 0.1), (-1.0, 3.0)])
def test_transmitter_end_points_exact(lo, hi):
    assert sc.physical_to_current(lo, lo, hi) == 4.0
    assert sc.physical_to_current(hi, lo, hi) == 20.0
    assert sc.current_to_physical(4.0, lo, hi) == lo
    assert sc.current_to_physical(20.0, lo, hi) == hi
    for t in GRID:
        x = lo + t * (hi - lo)
        i = sc.physical_to_current(x, lo, hi)
        assert i == pytest.approx(4.0 + 16.0 * t, abs=1e-12)
        assert sc.current_to_physical(i, lo, hi) == pytest.approx(x, abs=1e-12 * (hi - lo))


def test_conditioning_both_directions():
    assert sc.current_to_voltage(4.0) == 2.0
    assert sc.current_to_voltage(20.0) == 10.0
    assert sc.voltage_to_current(2.0) == 4.0
    assert sc.voltage_to_current(10.0) == 20.0
    assert sc.voltage_to_valve_current(10.0) == 40.0
    assert sc.voltage_to_valve_current(-10.0) == -40.0
    assert sc.valve_current_to_voltage(40.0) == 10.0
    for i in 4.0 + 16.0 * GRID:
        assert sc.voltage_to_current(sc.current_to_voltage(i)) == pytest.approx(i, rel=1e-15)
    for v in -10.0 + 20.0 * GRID:
        assert sc.valve_current_to_voltage(sc.voltage_to_valve_current(v)) == pytest.approx(v)


@pytest.mark.parametrize(
    ("vmin", "vmax", "bits"),
    [(0.0, 10.0, 16), (-10.0, 10.0, 16), (-10.0, 10.0, 12), (-5.0, 5.0, 3)],
)
def test_adc_round_trip_within_one_step_and_clipping(vmin, vmax, bits):
    q = sc.adc_step(vmin, vmax, bits)
    assert q == (vmax - vmin) / 2**bits
    top = 2**bits - 1
    for v in vmin + (vmax - vmin) * GRID:
        k = sc.adc_code(v, vmin, vmax, bits)
        assert 0 <= k <= top
        assert abs(sc.adc_voltage(k, vmin, vmax, bits) - v) <= q * (1 + 1e-12)
        if v <= vmax - q / 2:  # below the top half-step: round to nearest
            assert abs(sc.adc_quantise(v, vmin, vmax, bits) - v) <= q / 2 * (1 + 1e-9)
    # every code maps back to itself
    for k in range(0, top + 1, max(1, top // 257)):
        assert sc.adc_code(sc.adc_voltage(k, vmin, vmax, bits), vmin, vmax, bits) == k
    # clipping at the ends (and beyond, including infinities)
    assert sc.adc_code(vmin, vmin, vmax, bits) == 0
    assert sc.adc_code(vmin - 1.0, vmin, vmax, bits) == 0
    assert sc.adc_code(-math.inf, vmin, vmax, bits) == 0
    assert sc.adc_code(vmax, vmin, vmax, bits) == top
    assert sc.adc_code(vmax + 1.0, vmin, vmax, bits) == top
    assert sc.adc_code(math.inf, vmin, vmax, bits) == top


def test_adc_rounds_to_nearest():
    q = sc.adc_step(0.0, 10.0, 16)
    assert sc.adc_code(5 * q + 0.49 * q, 0.0, 10.0, 16) == 5
    assert sc.adc_code(5 * q + 0.51 * q, 0.0, 10.0, 16) == 6


def test_bipolar_zero_is_a_code():
    assert sc.dac_code(0.0, -10.0, 10.0, 12) == 2048
    assert sc.dac_quantise(0.0, -10.0, 10.0, 12) == 0.0
    assert sc.adc_quantise(0.0, -10.0, 10.0, 16) == 0.0


@settings(max_examples=300, deadline=None)
@given(st.floats(-10.0, 10.0))
def test_dac_round_trip_within_one_step(v):
    q = sc.dac_step(-10.0, 10.0, 12)
    assert abs(sc.dac_quantise(v, -10.0, 10.0, 12) - v) <= q * (1 + 1e-12)
    if v <= 10.0 - q / 2:
        assert abs(sc.dac_quantise(v, -10.0, 10.0, 12) - v) <= q / 2 * (1 + 1e-9)


def test_dac_clamps_at_10_volts():
    q = ACT.dac_step_volts
    assert q == 20.0 / 4096
    for u in (10.0, 10.5, 1e6, math.inf):
        ua, i = sc.actuate(u, -10.0, 10.0, 12)
        assert ua == 10.0 - q  # the top code
        assert i == pytest.approx(4.0 * ua)
    for u in (-10.0, -10.5, -1e6, -math.inf):
        ua, i = sc.actuate(u, -10.0, 10.0, 12)
        assert ua == -10.0
        assert i == -40.0
    assert sc.dac_code(15.0, -10.0, 10.0, 12) == 4095
    assert sc.dac_code(-15.0, -10.0, 10.0, 12) == 0
    ua, i = sc.actuate(math.nan, -10.0, 10.0, 12)
    assert math.isnan(ua) and math.isnan(i)


def test_actuator_wrapper_and_packing():
    a = ACT.to_array()
    assert a.shape == (sc.ACTUATOR_SIZE,)
    assert a[sc.ACTUATOR_MA_PER_V] == 4.0
    for u in np.linspace(-12.0, 12.0, 97):
        assert sc.actuate_packed(u, a) == ACT.apply(u)
        ua, i = ACT.apply(u)
        assert abs(ua - min(max(u, -10.0), 10.0)) <= ACT.dac_step_volts
        assert -40.0 <= i <= 40.0


# ----------------------------------------------------------------------------- status
def test_current_status_thresholds():
    assert sc.current_status(4.0) == sc.STATUS_OK
    assert sc.current_status(3.6) == sc.STATUS_OK
    assert sc.current_status(3.59) == sc.STATUS_WIRE_BREAK
    assert sc.current_status(0.0) == sc.STATUS_WIRE_BREAK
    assert sc.current_status(21.0) == sc.STATUS_OK
    assert sc.current_status(21.01) == sc.STATUS_OVER_RANGE
    assert sc.current_status(math.nan) == sc.STATUS_INVALID


def _current_for(sensor, i_mA):
    return sc.current_to_physical(i_mA, sensor.lo, sensor.hi)


@pytest.mark.parametrize("sensor", [DISP, P1])
def test_flagged_readings_are_nan_not_scaled(sensor):
    for i in (3.5, 2.0, 0.0, -5.0):  # wire break (the loop clips at 0 mA)
        r, s = sensor.read(_current_for(sensor, i))
        assert s == sc.STATUS_WIRE_BREAK and math.isnan(r)
    for i in (21.5, 24.0, 30.0):  # over-range (the loop clips at 24 mA)
        r, s = sensor.read(_current_for(sensor, i))
        assert s == sc.STATUS_OVER_RANGE and math.isnan(r)
    r, s = sensor.read(math.nan)
    assert s == sc.STATUS_INVALID and math.isnan(r)
    # just inside the NE43 band: valid; between 20 and 21 mA the 0..10 V A/D saturates at hi
    r, s = sensor.read(_current_for(sensor, 3.7))
    assert s == sc.STATUS_OK and r == pytest.approx(
        _current_for(sensor, 3.7), abs=sensor.resolution
    )
    r, s = sensor.read(_current_for(sensor, 20.5))
    assert s == sc.STATUS_OK and sensor.hi - sensor.resolution <= r <= sensor.hi


def test_noise_pushes_reading_into_flag():
    # a reading at lo with a -3 sigma noise sample of 0.2 mA-equivalent breaks the 3.6 mA limit
    sigma = 0.2 * (DISP.hi - DISP.lo) / 16.0
    r, s = sc.sense(DISP.lo, sc.Sensor(DISP.lo, DISP.hi, "m", noise_std=sigma,
                                       adc_range=(0.0, 10.0), adc_bits=16).to_array(), -3.0)
    assert s == sc.STATUS_WIRE_BREAK and math.isnan(r)


# ----------------------------------------------------------------------------- sense()
@pytest.mark.parametrize("sensor", [DISP, P1, sc.Sensor(0.0, 0.1, "m", adc_range=(-10.0, 10.0))])
def test_sense_quantisation_error_at_most_half_step(sensor):
    res = sensor.resolution
    assert res == pytest.approx(sensor.adc_step_volts * 2.0 * (sensor.hi - sensor.lo) / 16.0)
    # the conditioned 10 V at hi is the top of a 0..10 V range, which is not a code:
    # half a step holds below the top half-LSB, one step up to hi
    for t in GRID:
        x = sensor.lo + t * (sensor.hi - sensor.lo)
        r, s = sensor.read(x)
        assert s == sc.STATUS_OK
        err = abs(r - x)
        assert err <= res * (1 + 1e-9)
        if x <= sensor.hi - res / 2:
            assert err <= res / 2 * (1 + 1e-6)


def test_sense_resolution_of_bench_presets():
    assert DISP.resolution == pytest.approx(0.1 / 8.0 * 10.0 / 2**16)  # ~1.9e-6 m
    assert P1.resolution == pytest.approx(25e6 / 8.0 * 10.0 / 2**16)  # ~477 Pa


def test_sense_uses_nominal_scaling_with_calibration_errors():
    s = sc.Sensor(-0.05, 0.05, "m", gain_error=0.02, offset_error=1e-3)
    x = 0.01
    r, st_ = s.read(x)
    assert st_ == sc.STATUS_OK
    assert r == pytest.approx(x * 1.02 + 1e-3, abs=s.resolution)


def test_noise_reproducible_by_seed():
    sensor = sc.Sensor(0.0, 25e6, "Pa", noise_std=2e4)
    packed = sensor.to_array()

    def run(seed):
        state = seed_state(seed, 1)
        return np.array([sc.sense(4e6, packed, rng_normal(state))[0] for _ in range(200)])

    a, b, c = run(11), run(11), run(12)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    # the noise has the stated input-referred standard deviation (quantisation adds q^2/12)
    state = seed_state(5, 1)
    x = np.array([sc.sense(4e6, packed, rng_normal(state))[0] for _ in range(20000)])
    assert x.std() == pytest.approx(2e4, rel=0.05)
    assert x.mean() == pytest.approx(4e6, abs=5 * 2e4 / math.sqrt(20000) + sensor.resolution)


def test_sense_is_transmit_then_code_to_physical():
    a = DISP.to_array()
    assert a.shape == (sc.SENSOR_SIZE,)
    assert a[sc.SENSOR_LO] == DISP.lo and a[sc.SENSOR_HI] == DISP.hi
    assert a[sc.SENSOR_ADC_BITS] == 16 and a[sc.SENSOR_ADC_VMAX] == 10.0
    for x in np.linspace(-0.06, 0.06, 41):
        r1, s1 = sc.sense(x, a, 0.0)
        code, s2, _ = sc.transmit(x, a, 0.0)
        assert s1 == s2
        if s2 == sc.STATUS_OK:
            assert r1 == sc.code_to_physical(code, DISP.lo, DISP.hi, *DISP.adc_range,
                                             DISP.adc_bits)
        else:
            assert math.isnan(r1)


def test_load_pressure_from_two_sensors():
    p1, p2 = 6.0e6, 2.0e6
    r1, s1 = P1.read(p1)
    r2, s2 = P2.read(p2)
    pl, s = sc.load_pressure(r1, s1, r2, s2)
    assert s == sc.STATUS_OK
    assert pl == pytest.approx(p1 - p2, abs=P1.resolution)  # two half-step errors at most
    rb, sb = P2.read(-1e6)  # p2 transmitter below 4 mA: wire-break flag
    pl, s = sc.load_pressure(r1, s1, rb, sb)
    assert s == sc.STATUS_WIRE_BREAK and math.isnan(pl)


# ----------------------------------------------------------------------------- validation
@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"lo": 1.0, "hi": 1.0}, "lo"),
        ({"lo": 2.0, "hi": 1.0}, "lo"),
        ({"lo": math.nan, "hi": 1.0}, "lo"),
        ({"lo": 0.0, "hi": math.inf}, "hi"),
        ({"lo": 0.0, "hi": 1.0, "adc_bits": 0}, "adc_bits"),
        ({"lo": 0.0, "hi": 1.0, "adc_bits": 33}, "adc_bits"),
        ({"lo": 0.0, "hi": 1.0, "adc_bits": 16.0}, "adc_bits"),
        ({"lo": 0.0, "hi": 1.0, "adc_range": (0.0, 5.0)}, "adc_range"),
        ({"lo": 0.0, "hi": 1.0, "adc_range": (10.0, 0.0)}, "adc_range"),
        ({"lo": 0.0, "hi": 1.0, "noise_std": -1.0}, "noise_std"),
        ({"lo": 0.0, "hi": 1.0, "gain_error": -1.0}, "gain_error"),
        ({"lo": 0.0, "hi": 1.0, "offset_error": math.nan}, "offset_error"),
    ],
)
def test_sensor_validation_names_the_field(kwargs, field):
    kwargs.setdefault("unit", "m")
    with pytest.raises(ParameterError) as e:
        sc.Sensor(**kwargs)
    assert e.value.field == field


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"dac_bits": 0}, "dac_bits"),
        ({"dac_bits": True}, "dac_bits"),
        ({"dac_range": (10.0, -10.0)}, "dac_range"),
        ({"dac_range": (-10.0,)}, "dac_range"),
        ({"current_range_mA": 0.0}, "current_range_mA"),
    ],
)
def test_actuator_validation_names_the_field(kwargs, field):
    with pytest.raises(ParameterError) as e:
        sc.Actuator(**kwargs)
    assert e.value.field == field


def test_sensor_is_frozen():
    with pytest.raises(AttributeError):
        DISP.lo = 0.0  # type: ignore[misc]


def test_a_wire_break_holds_the_reading_and_is_counted():
    """A displacement transmitter ranged [-5, 50] mm sees the 10 mm sine go below its range:
    below lo - 0.025 (hi - lo) its loop current is under 3.6 mA, the wire-break flag. Those
    samples keep the last good reading, and simulate reports how many readings it held."""
    import ehss
    from ehss.plant import Bench

    lo, hi = -0.005, 0.05
    scen = ehss.Scenario(
        controller=ehss.BC.paper_experiment(feed="measured"), plant=ehss.Plant(input="valve"),
        sim=ehss.SimSettings(duration=1.0, dt=1e-4, mode="sampled", Ts=1e-3, log_rate=1000.0),
        bench=Bench(displacement=sc.Sensor(lo=lo, hi=hi, unit="m")), seed=1)
    res = ehss.simulate(scen)
    y, ym = res["y"], res["y_measured"]
    broken = y < lo + (3.6 - 4.0) / 16.0 * (hi - lo)  # the transmitters here have no noise
    assert 50 < broken.sum() < len(y) // 2
    assert res.stats["sensor_readings_held"] == broken.sum()
    k = np.flatnonzero(broken)
    np.testing.assert_array_equal(ym[k], ym[k - 1])  # held at the last good value
    assert ehss.simulate(scen.replace(bench=Bench())).stats["sensor_readings_held"] == 0
