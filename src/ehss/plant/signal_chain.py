"""The bench's signal chain: transmitters, conditioning, A/D and D/A converters (Sect. 4.2).

The experimental bench of the paper (Sect. 4.2) reads the displacement sensor and the two chamber
pressure sensors as 4-20 mA loop currents, which the signal conditioning system turns into
2-10 V for the 16-bit A/D board PCI-1716; the control voltage of -10..10 V from the 12-bit D/A
board ACL-6126 is conditioned into a -40..40 mA servo-valve current. The sample time is 1 ms.
This module models each stage, in both directions, as a compiled pure function:

.. code-block:: text

    value [SI] -> transmitter -> i [mA] (+ noise, clip 0..24 mA, NE43 status)
               -> 500 ohm shunt -> v [V] -> A/D code -> v_q [V] -> nominal scaling -> reading [SI]

    u [V] -> clamp -> D/A code -> u_applied [V] -> conditioning -> i_valve [mA]

Converter convention (used by both the A/D and the D/A)
-------------------------------------------------------
An ``N``-bit converter over ``[vmin, vmax]`` has the step (one LSB)

.. math::

    q = \\frac{v_{max} - v_{min}}{2^N}, \\qquad v(k) = v_{min} + k q, \\quad k = 0 .. 2^N - 1,

and a voltage is coded by rounding to the nearest code, ``k = floor((v - vmin)/q + 1/2)``,
clipped to ``[0, 2^N - 1]``. This is the convention of the boards' data sheets (offset binary):
code 0 is ``vmin``, the mid-scale code ``2^(N-1)`` of a bipolar range is exactly 0 V (so a zero
control voltage gives exactly zero valve current) and the top code is ``vmax - q``; ``vmax``
itself is not a code. Hence the quantisation error is at most ``q/2`` for
``vmin <= v <= vmax - q/2`` and at most ``q`` up to ``vmax``; beyond the range the converter
clips.

Noise and calibration errors
----------------------------
:func:`sense` models a transmitter with gain and offset errors and additive loop noise. The
noise standard deviation is given in the **measured quantity's SI unit** (m, Pa), referred to the
sensor input, and injected as loop current, ``(16 mA / (hi - lo)) * noise_std * noise_sample``,
so that it is clipped and flagged with the rest of the current. ``noise_sample`` is a standard
normal supplied by the caller (e.g. :func:`ehss.plant.rng.rng_normal`), which keeps the function
pure and the noise reproducible. The reading is converted back with the **nominal** scaling: the
controller never sees the calibration errors, only their effect.

Loop status (NAMUR NE43 style)
------------------------------
A loop current below 3.6 mA is a wire break (``STATUS_WIRE_BREAK``), one above 21 mA is
over-range (``STATUS_OVER_RANGE``); a non-finite value or current is ``STATUS_INVALID``. A flagged
reading is **not** scaled: :func:`sense` returns NaN and the status, and the caller decides what
to do (hold the last good sample, stop the run, switch to an observer...). The status is taken
from the loop current, as a conditioner's diagnostics would; a 0..10 V A/D could not see an
over-range current by itself. Currents between 20 and 21 mA are valid but the 0..10 V A/D
saturates there, so such readings saturate near ``hi``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ehss.core.jit import njit
from ehss.core.slots import Slot
from ehss.core.validate import finite, nonnegative
from ehss.errors import ParameterError

__all__ = [
    "ACTUATOR_DAC_BITS",
    "ACTUATOR_DAC_VMAX",
    "ACTUATOR_DAC_VMIN",
    "ACTUATOR_MA_PER_V",
    "ACTUATOR_SIZE",
    "BENCH_DISPLACEMENT_SENSOR",
    "BENCH_PRESSURE_SENSOR_P1",
    "BENCH_PRESSURE_SENSOR_P2",
    "BENCH_VALVE_ACTUATOR",
    "I_LOOP_MAX_MA",
    "I_LOOP_MIN_MA",
    "I_OVER_RANGE_MA",
    "I_SPAN_MA",
    "I_WIRE_BREAK_MA",
    "I_ZERO_MA",
    "SENSOR_ADC_BITS",
    "SENSOR_ADC_VMAX",
    "SENSOR_ADC_VMIN",
    "SENSOR_GAIN_ERROR",
    "SENSOR_HI",
    "SENSOR_LO",
    "SENSOR_NOISE_STD",
    "SENSOR_OFFSET_ERROR",
    "SENSOR_SIZE",
    "SHUNT_V_PER_MA",
    "STATUS_INVALID",
    "STATUS_OK",
    "STATUS_OVER_RANGE",
    "STATUS_WIRE_BREAK",
    "VALVE_MA_PER_V",
    "Actuator",
    "Sensor",
    "actuate",
    "actuate_packed",
    "adc_code",
    "adc_quantise",
    "adc_step",
    "adc_voltage",
    "code_to_current",
    "code_to_physical",
    "current_status",
    "current_to_physical",
    "current_to_voltage",
    "dac_code",
    "dac_quantise",
    "dac_step",
    "dac_voltage",
    "load_pressure",
    "physical_to_current",
    "sense",
    "transmit",
    "valve_current_to_voltage",
    "voltage_to_current",
    "voltage_to_valve_current",
]

# ----------------------------------------------------------------------------- constants
I_ZERO_MA = 4.0  # transmitter current at the lower range value lo [mA]
I_SPAN_MA = 16.0  # transmitter span: 20 mA at hi [mA]
I_LOOP_MIN_MA = 0.0  # physically possible loop current range [mA]
I_LOOP_MAX_MA = 24.0
I_WIRE_BREAK_MA = 3.6  # NE43 failure limit: below it the loop is flagged as broken [mA]
I_OVER_RANGE_MA = 21.0  # NE43 failure limit: above it the loop is flagged over-range [mA]
SHUNT_V_PER_MA = 0.5  # conditioning 4-20 mA -> 2-10 V: a 500 ohm shunt [V/mA]
VALVE_MA_PER_V = 4.0  # valve conditioning -10..10 V -> -40..40 mA [mA/V]

STATUS_OK = 0
STATUS_WIRE_BREAK = 1
STATUS_OVER_RANGE = 2
STATUS_INVALID = 3  # non-finite value, noise or current

#: one sensor's parameters, in the order of :meth:`Sensor.to_array` (the bench declares three)
SENSOR_SLOTS = tuple(Slot(n, u, d) for n, u, d in (
    ("lo", "SI", "measured value at 4 mA (lower range value)"),
    ("hi", "SI", "measured value at 20 mA (upper range value)"),
    ("gain_error", "-", "relative gain error"), ("offset_error", "SI", "offset error"),
    ("noise_std", "SI", "noise standard deviation referred to the input"),
    ("adc_vmin", "V", "A/D input range, low"), ("adc_vmax", "V", "A/D input range, high"),
    ("adc_bits", "-", "A/D resolution [bits], stored as a float"),
))
(SENSOR_LO, SENSOR_HI, SENSOR_GAIN_ERROR, SENSOR_OFFSET_ERROR, SENSOR_NOISE_STD,
 SENSOR_ADC_VMIN, SENSOR_ADC_VMAX, SENSOR_ADC_BITS) = range(len(SENSOR_SLOTS))
SENSOR_SIZE = len(SENSOR_SLOTS)

#: the valve command's D/A and amplifier, in the order of :meth:`Actuator.to_array`
ACTUATOR_SLOTS = tuple(Slot(n, u, d) for n, u, d in (
    ("dac_vmin", "V", "D/A output range, low"), ("dac_vmax", "V", "D/A output range, high"),
    ("dac_bits", "-", "D/A resolution [bits], stored as a float"),
    ("ma_per_v", "mA/V", "valve amplifier (conditioning) gain"),
))
ACTUATOR_DAC_VMIN, ACTUATOR_DAC_VMAX, ACTUATOR_DAC_BITS, ACTUATOR_MA_PER_V = range(
    len(ACTUATOR_SLOTS))
ACTUATOR_SIZE = len(ACTUATOR_SLOTS)


# ----------------------------------------------------------------------------- transmitter
@njit(cache=True)
def physical_to_current(value, lo, hi):
    """Transmitter: ``i = 4 + 16 (value - lo)/(hi - lo)`` [mA] (4 mA at lo, 20 mA at hi).

    ``value``, ``lo``, ``hi`` in the same SI unit; not clipped (see :func:`sense`).
    """
    return I_ZERO_MA + I_SPAN_MA * ((value - lo) / (hi - lo))


@njit(cache=True)
def current_to_physical(i_mA, lo, hi):
    """Inverse transmitter scaling: ``value = lo (1 - t) + hi t`` with ``t = (i - 4)/16`` [SI].

    Written as an interpolation so that 4 mA gives ``lo`` and 20 mA gives ``hi`` exactly.
    """
    t = (i_mA - I_ZERO_MA) / I_SPAN_MA
    return lo * (1.0 - t) + hi * t


# ----------------------------------------------------------------------------- conditioning
@njit(cache=True)
def current_to_voltage(i_mA):
    """Sensor conditioning: ``v = 0.5 V/mA * i`` (500 ohm shunt; 4-20 mA -> 2-10 V) [V]."""
    return SHUNT_V_PER_MA * i_mA


@njit(cache=True)
def voltage_to_current(v):
    """Inverse sensor conditioning: ``i = v / (0.5 V/mA)`` [mA]."""
    return v / SHUNT_V_PER_MA


@njit(cache=True)
def voltage_to_valve_current(v, ma_per_volt=VALVE_MA_PER_V):
    """Valve conditioning: ``i = 4 mA/V * v`` (-10..10 V -> -40..40 mA) [mA]."""
    return ma_per_volt * v


@njit(cache=True)
def valve_current_to_voltage(i_mA, ma_per_volt=VALVE_MA_PER_V):
    """Inverse valve conditioning: ``v = i / (4 mA/V)`` [V]."""
    return i_mA / ma_per_volt


# ----------------------------------------------------------------------------- converters
@njit(cache=True, inline="always")
def _step(vmin, vmax, bits):
    return (vmax - vmin) / (2.0**bits)


@njit(cache=True, inline="always")
def _code(v, vmin, vmax, bits):
    top = int(2.0**bits) - 1
    if not (v == v):  # NaN: callers guard; code 0 keeps the result defined
        return 0
    x = (v - vmin) / _step(vmin, vmax, bits) + 0.5
    if x <= 0.0:
        return 0
    if x >= top:
        return top
    return int(math.floor(x))


@njit(cache=True)
def adc_step(vmin, vmax, bits):
    """A/D quantisation step (one LSB) ``q = (vmax - vmin) / 2^bits`` [V]."""
    return _step(vmin, vmax, bits)


@njit(cache=True)
def adc_code(v, vmin, vmax, bits):
    """A/D code of voltage v [V]: ``floor((v - vmin)/q + 1/2)`` clipped to ``[0, 2^bits - 1]``.

    Rounds to the nearest code (halves up). A NaN voltage gives code 0; :func:`sense` never
    passes one.
    """
    return _code(v, vmin, vmax, bits)


@njit(cache=True)
def adc_voltage(code, vmin, vmax, bits):
    """Voltage of A/D code k: ``vmin + k q`` [V]."""
    return vmin + code * _step(vmin, vmax, bits)


@njit(cache=True)
def adc_quantise(v, vmin, vmax, bits):
    """The voltage the A/D reports for input v: ``adc_voltage(adc_code(v))`` [V]."""
    return adc_voltage(_code(v, vmin, vmax, bits), vmin, vmax, bits)


@njit(cache=True)
def dac_step(vmin, vmax, bits):
    """D/A step (one LSB) ``q = (vmax - vmin) / 2^bits`` [V]."""
    return _step(vmin, vmax, bits)


@njit(cache=True)
def dac_code(v, vmin, vmax, bits):
    """D/A code for the demanded voltage v [V]: clamp to ``[vmin, vmax]``, round to nearest.

    Same convention as :func:`adc_code`; the demanded ``vmax`` gives the top code
    ``2^bits - 1`` (i.e. ``vmax - q``). NaN gives code 0; :func:`actuate` never passes one.
    """
    return _code(v, vmin, vmax, bits)


@njit(cache=True)
def dac_voltage(code, vmin, vmax, bits):
    """Output voltage of D/A code k: ``vmin + k q`` [V]."""
    return vmin + code * _step(vmin, vmax, bits)


@njit(cache=True)
def dac_quantise(v, vmin, vmax, bits):
    """Voltage the D/A puts out for the demanded v: ``dac_voltage(dac_code(v))`` [V]."""
    return dac_voltage(_code(v, vmin, vmax, bits), vmin, vmax, bits)


# ----------------------------------------------------------------------------- status
@njit(cache=True)
def current_status(i_mA):
    """NE43-style loop status: 0 ok, 1 wire break (i < 3.6 mA), 2 over-range (i > 21 mA),
    3 invalid (NaN)."""
    if not (i_mA == i_mA):
        return STATUS_INVALID
    if i_mA < I_WIRE_BREAK_MA:
        return STATUS_WIRE_BREAK
    if i_mA > I_OVER_RANGE_MA:
        return STATUS_OVER_RANGE
    return STATUS_OK


# ----------------------------------------------------------------------------- full paths
@njit(cache=True)
def transmit(value, sensor, noise_sample):
    """The bench side of one sample: physical value [SI] -> (A/D code, status, loop current
    [mA]), the raw reading a driver or the bench datagram (:mod:`ehss.realtime.protocol`)
    carries; ``sensor`` the sensor's parameters in the layout ``SENSOR_*`` (a
    :meth:`Sensor.to_array` vector, or the sensor's slots of P), ``noise_sample`` the standard
    normal sample n. :func:`sense` is this followed by :func:`code_to_physical`.

    The current is computed as in :func:`sense`; a non-finite current gives code 0, status
    ``STATUS_INVALID`` and a NaN current; a flagged current (wire break, over-range) still has
    the code the A/D would show (a conditioner flags it, the A/D saturates).
    """
    lo = sensor[SENSOR_LO]
    hi = sensor[SENSOR_HI]
    span = hi - lo
    i = physical_to_current(value * (1.0 + sensor[SENSOR_GAIN_ERROR])
                            + sensor[SENSOR_OFFSET_ERROR], lo, hi)
    i += (I_SPAN_MA / span) * sensor[SENSOR_NOISE_STD] * noise_sample
    if not math.isfinite(i):
        return 0, STATUS_INVALID, math.nan
    i = min(max(i, I_LOOP_MIN_MA), I_LOOP_MAX_MA)
    status = current_status(i)
    return (_code(current_to_voltage(i), sensor[SENSOR_ADC_VMIN], sensor[SENSOR_ADC_VMAX],
                  sensor[SENSOR_ADC_BITS]), status, i)


@njit(cache=True)
def code_to_current(code, adc_vmin, adc_vmax, adc_bits):
    """The loop current [mA] an A/D code stands for: ``voltage_to_current(adc_voltage(k))``."""
    return voltage_to_current(adc_voltage(code, adc_vmin, adc_vmax, adc_bits))


@njit(cache=True)
def code_to_physical(code, lo, hi, adc_vmin, adc_vmax, adc_bits):
    """The reading [SI] of A/D code k with the nominal scaling: code -> V -> mA -> SI
    (:func:`adc_voltage`, :func:`voltage_to_current`, :func:`current_to_physical`)."""
    return current_to_physical(code_to_current(code, adc_vmin, adc_vmax, adc_bits), lo, hi)


@njit(cache=True)
def sense(value, sensor, noise_sample):
    """One sample of a bench sensor with parameters ``sensor`` (layout ``SENSOR_*``, as for
    :func:`transmit`): physical value [SI] -> (reading [SI], status).

    .. math::

        i = 4 + 16\\,\\frac{value (1 + e_g) + e_o - lo}{hi - lo}
            + \\frac{16}{hi - lo}\\,\\sigma\\,n, \\qquad i \\leftarrow \\mathrm{clip}(i, 0, 24)

    with the range ``lo``, ``hi``, the gain error ``e_g`` [-], the offset error ``e_o`` [SI],
    the input-referred noise standard deviation ``sigma`` [SI] of ``sensor`` and the standard
    normal sample ``n``. The current is
    flagged by :func:`current_status`; if flagged the reading is NaN (not scaled) and the
    status is returned for the caller to act on. Otherwise the current is conditioned to volts
    (:func:`current_to_voltage`), quantised by the A/D and converted back with the nominal
    scaling: :func:`transmit` then :func:`code_to_physical`, the two halves a bench and a
    real-time loop run on either side of a datagram.

    Returns
    -------
    reading : float
        Measured value [SI], NaN when ``status != 0``.
    status : int
        ``STATUS_OK``, ``STATUS_WIRE_BREAK``, ``STATUS_OVER_RANGE`` or ``STATUS_INVALID``.
    """
    code, status, _ = transmit(value, sensor, noise_sample)
    if status != STATUS_OK:
        return math.nan, status
    return code_to_physical(code, sensor[SENSOR_LO], sensor[SENSOR_HI], sensor[SENSOR_ADC_VMIN],
                            sensor[SENSOR_ADC_VMAX], sensor[SENSOR_ADC_BITS]), status


@njit(cache=True)
def load_pressure(p1_reading, p1_status, p2_reading, p2_status):
    """Load pressure ``p_L = p_1 - p_2`` [Pa] from two sensor readings (p_L of (1)).

    Returns ``(p_L, status)``; if either reading is flagged the result is NaN with the first
    non-zero status (p1's before p2's).
    """
    if p1_status != STATUS_OK:
        return math.nan, p1_status
    if p2_status != STATUS_OK:
        return math.nan, p2_status
    return p1_reading - p2_reading, STATUS_OK


@njit(cache=True)
def actuate(u_volts, dac_vmin, dac_vmax, dac_bits, ma_per_volt=VALVE_MA_PER_V):
    """Control voltage demanded by the law [V] -> (applied voltage [V], valve current [mA]).

    The demand is clamped to ``[dac_vmin, dac_vmax]`` (the +-10 V of the ACL-6126), quantised
    by the D/A (:func:`dac_quantise`) and conditioned to the valve current
    (:func:`voltage_to_valve_current`, 4 mA/V). An infinite demand is clamped like any other;
    a NaN demand returns ``(NaN, NaN)`` so that the simulation's divergence check sees it (a
    real D/A would hold or output code 0, i.e. full negative drive: neither is a safe silent
    default).
    """
    if u_volts != u_volts:
        return math.nan, math.nan
    u = min(max(u_volts, dac_vmin), dac_vmax)
    ua = dac_quantise(u, dac_vmin, dac_vmax, dac_bits)
    return ua, voltage_to_valve_current(ua, ma_per_volt)


@njit(cache=True)
def actuate_packed(u_volts, actuator):
    """:func:`actuate` with the parameters read from an ``Actuator.to_array()`` vector."""
    return actuate(
        u_volts,
        actuator[ACTUATOR_DAC_VMIN],
        actuator[ACTUATOR_DAC_VMAX],
        int(actuator[ACTUATOR_DAC_BITS]),
        actuator[ACTUATOR_MA_PER_V],
    )


# ----------------------------------------------------------------------------- Python side
def _bits(name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or not 1 <= value <= 32:
        raise ParameterError(
            f"{name} must be an integer number of bits in 1..32, got {value!r} "
            "(the bench uses 16 for the A/D and 12 for the D/A)",
            field=name,
            value=value,
        )
    return int(value)


def _range(name: str, value) -> tuple[float, float]:
    try:
        a, b = value
    except (TypeError, ValueError):
        raise ParameterError(
            f"{name} must be a pair (vmin, vmax) in volts, got {value!r}", field=name, value=value
        ) from None
    a = finite(f"{name}[0]", a)
    b = finite(f"{name}[1]", b)
    if not a < b:
        raise ParameterError(
            f"{name} must satisfy vmin < vmax, got {value!r}; swap or widen the range",
            field=name,
            value=value,
        )
    return (a, b)


@dataclass(frozen=True)
class Sensor:
    """A 4-20 mA transmitter read through the 2-10 V conditioning and the A/D (Sect. 4.2).

    Parameters
    ----------
    lo, hi : float
        Range of the transmitter [SI]: ``lo`` gives 4 mA, ``hi`` gives 20 mA; ``lo < hi``.
    unit : str
        SI unit of the measured quantity (``"m"``, ``"Pa"``), for labels.
    gain_error : float
        Relative gain error of the transmitter [-]; the sensed value is ``value (1 + gain_error)
        + offset_error``. Must exceed -1.
    offset_error : float
        Offset error [SI].
    noise_std : float
        Standard deviation of the loop noise, referred to the input, in the SI unit [SI].
    adc_bits : int
        A/D resolution, 1..32 bits (PCI-1716: 16).
    adc_range : (float, float)
        A/D input range [V]; must contain the conditioned 2..10 V (PCI-1716: 0..10 V unipolar;
        a bipolar range such as (-10, 10) works too, at half the resolution).
    """

    lo: float
    hi: float
    unit: str
    gain_error: float = 0.0
    offset_error: float = 0.0
    noise_std: float = 0.0
    adc_bits: int = 16
    adc_range: tuple[float, float] = (0.0, 10.0)

    def __post_init__(self):
        lo = finite("lo", self.lo)
        hi = finite("hi", self.hi)
        if not lo < hi:
            raise ParameterError(
                f"lo must be < hi, got lo={self.lo!r}, hi={self.hi!r}; the transmitter gives "
                "4 mA at lo and 20 mA at hi (swap them or fix the range)",
                field="lo",
                value=self.lo,
            )
        if not isinstance(self.unit, str) or not self.unit:
            raise ParameterError(
                f"unit must be a non-empty string such as 'm' or 'Pa', got {self.unit!r}",
                field="unit",
                value=self.unit,
            )
        ge = finite("gain_error", self.gain_error)
        if ge <= -1.0:
            raise ParameterError(
                f"gain_error must be > -1 (a relative error), got {self.gain_error!r}; "
                "use e.g. 0.01 for +1 %",
                field="gain_error",
                value=self.gain_error,
            )
        rng = _range("adc_range", self.adc_range)
        if rng[0] > 2.0 or rng[1] < 10.0:
            raise ParameterError(
                f"adc_range {self.adc_range!r} V does not contain the conditioned 2..10 V signal; "
                "use (0.0, 10.0) (PCI-1716 unipolar) or (-10.0, 10.0)",
                field="adc_range",
                value=self.adc_range,
            )
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)
        object.__setattr__(self, "gain_error", ge)
        object.__setattr__(self, "offset_error", finite("offset_error", self.offset_error))
        object.__setattr__(self, "noise_std", nonnegative("noise_std", self.noise_std, self.unit))
        object.__setattr__(self, "adc_bits", _bits("adc_bits", self.adc_bits))
        object.__setattr__(self, "adc_range", rng)

    @property
    def adc_step_volts(self) -> float:
        """A/D step q [V]."""
        return float(adc_step(self.adc_range[0], self.adc_range[1], self.adc_bits))

    @property
    def resolution(self) -> float:
        """One A/D step expressed in the measured quantity [SI]: ``q / 0.5 V/mA * (hi-lo)/16``."""
        return self.adc_step_volts / SHUNT_V_PER_MA * (self.hi - self.lo) / I_SPAN_MA

    def to_array(self) -> np.ndarray:
        """Pack into a float64 vector of length ``SENSOR_SIZE`` (layout: ``SENSOR_*``)."""
        a = np.empty(SENSOR_SIZE)
        a[SENSOR_LO] = self.lo
        a[SENSOR_HI] = self.hi
        a[SENSOR_GAIN_ERROR] = self.gain_error
        a[SENSOR_OFFSET_ERROR] = self.offset_error
        a[SENSOR_NOISE_STD] = self.noise_std
        a[SENSOR_ADC_VMIN] = self.adc_range[0]
        a[SENSOR_ADC_VMAX] = self.adc_range[1]
        a[SENSOR_ADC_BITS] = self.adc_bits
        return a

    def read(self, value: float, noise_sample: float = 0.0) -> tuple[float, int]:
        """One reading of ``value`` [SI]: ``(reading [SI] or NaN, status)``; see :func:`sense`."""
        r, s = sense(float(value), self.to_array(), float(noise_sample))
        return float(r), int(s)


@dataclass(frozen=True)
class Actuator:
    """The valve drive: D/A board and the voltage-to-current conditioning (Sect. 4.2).

    Parameters
    ----------
    dac_bits : int
        D/A resolution, 1..32 bits (ACL-6126: 12).
    dac_range : (float, float)
        D/A output range [V] (ACL-6126: -10..10 V); demands are clamped to it.
    current_range_mA : float
        Valve current at full-scale voltage [mA] (40 mA at 10 V); the conditioning gain is
        ``current_range_mA / max(|vmin|, |vmax|)`` [mA/V].
    """

    dac_bits: int = 12
    dac_range: tuple[float, float] = (-10.0, 10.0)
    current_range_mA: float = 40.0

    def __post_init__(self):
        object.__setattr__(self, "dac_bits", _bits("dac_bits", self.dac_bits))
        object.__setattr__(self, "dac_range", _range("dac_range", self.dac_range))
        c = finite("current_range_mA", self.current_range_mA)
        if c <= 0.0:
            raise ParameterError(
                f"current_range_mA must be > 0 mA, got {self.current_range_mA!r}; the bench "
                "uses 40.0",
                field="current_range_mA",
                value=self.current_range_mA,
            )
        object.__setattr__(self, "current_range_mA", c)

    @property
    def ma_per_volt(self) -> float:
        """Valve conditioning gain [mA/V] (4 mA/V on the bench)."""
        return self.current_range_mA / max(abs(self.dac_range[0]), abs(self.dac_range[1]))

    @property
    def dac_step_volts(self) -> float:
        """D/A step q [V]."""
        return float(dac_step(self.dac_range[0], self.dac_range[1], self.dac_bits))

    def to_array(self) -> np.ndarray:
        """Pack into a float64 vector of length ``ACTUATOR_SIZE`` (layout: ``ACTUATOR_*``)."""
        a = np.empty(ACTUATOR_SIZE)
        a[ACTUATOR_DAC_VMIN] = self.dac_range[0]
        a[ACTUATOR_DAC_VMAX] = self.dac_range[1]
        a[ACTUATOR_DAC_BITS] = self.dac_bits
        a[ACTUATOR_MA_PER_V] = self.ma_per_volt
        return a

    def apply(self, u_volts: float) -> tuple[float, float]:
        """``(applied voltage [V], valve current [mA])`` for the demand; see :func:`actuate`."""
        ua, i = actuate(
            float(u_volts), self.dac_range[0], self.dac_range[1], self.dac_bits, self.ma_per_volt
        )
        return float(ua), float(i)


# ----------------------------------------------------------------------------- bench presets
#: Displacement transmitter. ASSUMPTION (the paper gives no range): a 100 mm span centred on the
#: mid-stroke rod position, -0.05..0.05 m (x_p = 0 gives 12 mA); it covers the 0.01 m sine of
#: Sect. 4 with margin. Resolution through the 16-bit 0..10 V A/D: about 1.9e-6 m.
BENCH_DISPLACEMENT_SENSOR = Sensor(lo=-0.05, hi=0.05, unit="m")
#: Chamber pressure transmitters. ASSUMPTION: 0..25 MPa gauge (supply is 8 MPa, Table 1).
#: Resolution: about 477 Pa. ``p_L = p_1 - p_2`` is formed by :func:`load_pressure`.
BENCH_PRESSURE_SENSOR_P1 = Sensor(lo=0.0, hi=25e6, unit="Pa")
BENCH_PRESSURE_SENSOR_P2 = Sensor(lo=0.0, hi=25e6, unit="Pa")
#: Valve chain: 12-bit ACL-6126, -10..10 V, conditioned to -40..40 mA.
BENCH_VALVE_ACTUATOR = Actuator()
