"""Quantities with units: the one unit layer of scenario files and of the Python API.

Every field with a physical unit takes a number in its SI unit or a string with any compatible
unit, converted by `pint <https://pint.readthedocs.io>`_::

    SimSettings(dt="1 us", duration="5 s")            # 1e-6 s, 5.0 s
    PlantParameters(p_s="3000 psi", V_t="50 in^3")     # Pa, m^3
    # in a scenario file: p_s = "210 bar", Q_r = "10 gpm", kb = "2 in", V0 = "50 cc"

Pressure (Pa, kPa, MPa, bar, psi), flow (m^3/s, L/min, gpm), length (m, mm, in), volume (m^3,
L, cc, in^3, ``m3``), force (N, kN, lbf), time (s, ms, us, µs, min), frequency (Hz, kHz),
kinematic viscosity (m^2/s, cSt) and any product or quotient of pint's units are read; the
dimension is checked against the field's, and a wrong one is refused with a one-line
:class:`~ehss.errors.ParameterError` naming the field. Angles are kept apart although pint
counts them as dimensionless: ``omega = "100 Hz"`` for a field in rad/s is refused (a
frequency in Hz is 2*pi times fewer radians per second), ``"100 rad/s"`` or ``"15.9 Hz * 2 pi
rad"``-style spellings are not guessed.

The registry is ehss's own (:func:`registry`), created on first use and cached: importing ehss
imports no pint, and ehss never touches pint's application registry
(``pint.get_application_registry()``), so a user's own pint quantities are unaffected. It is
pint's default registry with the definitions of :data:`DEFINITIONS`: the litre and the cubic
centimetre exactly 1e-3 and 1e-6 m^3 (pint derives them from the decimetre and centimetre
cubed, one rounding off: ``0.38 L`` would be 0.0003800000000000001 m^3), and ``gpm`` (US
gallons per minute).
"""

from __future__ import annotations

import functools
import math
import re
from typing import Any

from ehss.errors import ParameterError

__all__ = ["DEFINITIONS", "convert", "dimension_name", "parse", "registry", "to_si_fields"]

#: Definitions ehss adds to pint's defaults (``UnitRegistry.define`` syntax).
DEFINITIONS: tuple[str, ...] = (
    "liter = 1e-3 * meter ** 3 = l = L = ℓ = litre",
    "cubic_centimeter = 1e-6 * meter ** 3 = cc = ccm",
    "gallon_per_minute = gallon / minute = gpm",
)

_NUMBER = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(.*?)\s*$")
# "m3", "mm2", "in3": a unit name followed by an exponent (not pint's syntax)
_BARE_POWER = re.compile(r"(?<=[A-Za-zµμ])(\d+)(?![\d.])")

_KINDS = {
    "m": "a length", "kg": "a mass", "s": "a time", "Hz": "a frequency", "N": "a force",
    "Pa": "a pressure", "Pa/s": "a pressure rate", "m^3": "a volume", "m^2": "an area",
    "m/s": "a velocity", "m/s^2": "an acceleration", "m^3/s": "a flow",
    "N s/m": "a damping coefficient", "N/m": "a stiffness",
    "m^3/(s Pa)": "a leakage coefficient", "V": "a voltage", "A": "a current",
    "m^2/s": "a kinematic viscosity", "rad": "an angle", "rad/s": "an angular velocity",
    "": "dimensionless",
}


@functools.cache
def registry():
    """ehss's private :class:`pint.UnitRegistry` (pint's defaults with :data:`DEFINITIONS`),
    created once per process on first use."""
    import pint

    ureg = pint.UnitRegistry(on_redefinition="ignore", cache_folder=None)
    for d in DEFINITIONS:
        ureg.define(d)
    return ureg


def _angle_power(unit) -> float:
    """The power of plane angle in pint unit ``unit`` (pint counts angles as dimensionless:
    'rad/s' and 'Hz' are both 1/s to pint)."""
    return sum(exp * _radians(name) for name, exp in unit._units.items())


@functools.cache
def _radians(name: str) -> float:
    """The power of radian in the root units of pint unit ``name`` (1 for 'degree', 'rpm')."""
    return registry().get_root_units(name)[1]._units.get("radian", 0)


@functools.cache
def _target(unit: str):
    """(pint unit, dimensionality, angle power) of an SI unit string such as 'm^3/(s Pa)'."""
    u = registry().parse_units(unit) if unit else registry().dimensionless
    return u, u.dimensionality, _angle_power(u)


def dimension_name(unit: str) -> str:
    """'a pressure' for 'Pa', 'a quantity in <unit>' where no name is known."""
    if unit in _KINDS:
        return _KINDS[unit]
    dim = _target(unit)[1]
    for u, name in _KINDS.items():
        if _target(u)[1] == dim and _target(u)[2] == _target(unit)[2]:
            return name
    return f"a quantity in {unit}"


def _name_of(unit) -> str:
    dim, ang = unit.dimensionality, _angle_power(unit)
    for u, name in _KINDS.items():
        if u and _target(u)[1] == dim and _target(u)[2] == ang:
            return name
    if ang and not dim:
        return "an angle"
    if ang and dim == _target("Hz")[1]:
        return "an angular velocity"
    return f"a quantity in {unit:~}" if str(unit) else "dimensionless"


def parse(value: str, name: str, unit: str | None = None):
    """(number, pint unit) of the quantity string ``value`` of field ``name``, its dimension
    not checked: what :func:`convert` reads, for a field whose SI unit is known only later
    (a signal term's amplitude takes its channel's unit). ``unit``: the field's SI unit where
    known (for the messages).

    Raises
    ------
    ParameterError
        One line naming ``name``: not a number followed by a unit, or an unknown unit.
    """
    shown = unit if unit is not None else "SI"
    m = _NUMBER.match(value)
    if not m:
        example = f"'1 {unit}'" if unit is not None else "'2 mm'"
        raise ParameterError(
            f"{name}: expected a number [{shown}] or a quantity such as {example}, got "
            f"{value!r}", field=name, value=value)
    number, text = float(m.group(1)), m.group(2)
    if not text:
        hint = f"'{number!r} {unit}'" if unit is not None else "a quantity with its unit"
        raise ParameterError(
            f"{name}: {value!r} is a string without a unit; write {number!r} (a number in "
            f"{shown}) or {hint}", field=name, value=value)
    if not math.isfinite(number):  # pragma: no cover - the pattern reads finite numbers only
        raise ParameterError(f"{name} must be finite, got {value!r}", field=name, value=value)
    import pint

    ureg = registry()
    try:
        got = ureg.parse_units(_BARE_POWER.sub(r"**\1", text))
    except pint.UndefinedUnitError as exc:
        unknown = ", ".join(repr(u) for u in sorted(exc.unit_names)) if isinstance(
            exc.unit_names, (list, tuple, set)) else repr(exc.unit_names)
        raise ParameterError(f"{name}: {value!r}: unknown unit {unknown}", field=name,
                             value=value) from None
    except Exception:  # noqa: BLE001 - pint's parser raises several kinds on bad syntax
        raise ParameterError(f"{name}: {value!r}: cannot read the unit {text!r}", field=name,
                             value=value) from None
    return number, got


def convert(value: Any, unit: str, name: str) -> Any:
    """``value`` in the SI ``unit`` of field ``name``: a number is returned as given (it is
    already SI); a string ``'<number> <unit>'`` is converted by pint to ``unit``.

    Raises
    ------
    ParameterError
        One line naming ``name``: not a number followed by a unit, an unknown unit, or a unit
        of another dimension than ``unit``'s.
    """
    if not isinstance(value, str):
        return value
    number, got = parse(value, name, unit)
    ureg = registry()
    want, want_dim, want_ang = _target(unit)
    if got.dimensionality != want_dim or _angle_power(got) != want_ang:
        field = name.rsplit(".", 1)[-1]
        raise ParameterError(
            f"{name}: {value!r} is {_name_of(got)}, but {field} is {dimension_name(unit)} "
            f"[{unit}]; give it in {unit} or a compatible unit", field=name, value=value)
    return ureg.Quantity(number, got).to(want).magnitude


def to_si_fields(obj, units: dict[str, str]) -> None:
    """Convert the quantity strings among the fields ``units`` names (field -> SI unit) of the
    frozen dataclass ``obj`` to SI numbers, in place (the first lines of a ``__post_init__``:
    ``SimSettings(dt="1 us")`` holds ``dt = 1e-06``)."""
    for field, unit in units.items():
        value = getattr(obj, field, None)
        if isinstance(value, str):
            object.__setattr__(obj, field, convert(value, unit, field))
