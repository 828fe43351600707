"""Units of signal terms (issue 24, 3): a term's fields take a number in SI or a quantity
string in TOML and in the Python API alike, through the one unit layer (ehss.core.units),
converted exactly as pint converts them; a level (value, amplitude, rms, slope) takes the unit
of the channel the term is placed on, its dimension checked against that channel's quantity,
and a wrong one is refused in one line naming the field. Nothing here simulates."""

from __future__ import annotations

import pint
import pytest

from ehss.cli.config import load_scenario
from ehss.core.units import DEFINITIONS
from ehss.errors import ConfigError, ParameterError
from ehss.plant import Uncertainty
from ehss.signals import (
    CHANNEL_UNITS,
    BandLimitedNoise,
    Chirp,
    Constant,
    Ramp,
    Signal,
    Sine,
    Step,
    field_unit,
)
from ehss.simulation import Scenario

TERMS = {"Sine": Sine, "Step": Step, "Ramp": Ramp, "Constant": Constant, "Chirp": Chirp,
         "BandLimitedNoise": BandLimitedNoise}
# a complete term of each type in SI numbers; a case replaces one field by a quantity string
BASE = {"Sine": {"amplitude": 0.01, "frequency": 1.0},
        "Constant": {"value": 1.0},
        "Step": {"amplitude": 1.0, "time": 0.1},
        "Ramp": {"slope": 1.0, "start": 0.1},
        "Chirp": {"amplitude": 1.0, "f0": 1.0, "f1": 10.0, "duration": 1.0},
        "BandLimitedNoise": {"rms": 1.0, "bandwidth": 50.0}}

# (channel, term type, field, value typed)
CASES = [
    ("reference", "Sine", "amplitude", "10 mm"),
    ("reference", "Sine", "amplitude", "0.5 in"),
    ("reference", "Sine", "frequency", "500 mHz"),
    ("reference", "Sine", "frequency", "0.002 kHz"),
    ("reference", "Sine", "phase", "90 deg"),
    ("reference", "Constant", "value", "2 cm"),
    ("delta1", "Sine", "amplitude", "2 m/s^2"),
    ("delta1", "Sine", "amplitude", "0.2 g_0"),
    ("delta2", "Sine", "amplitude", "2000 MPa/s"),
    ("delta2", "Sine", "amplitude", "3000 psi/s"),
    ("delta2", "BandLimitedNoise", "rms", "20 bar/ms"),
    ("delta2", "BandLimitedNoise", "bandwidth", "0.1 kHz"),
    ("load_force", "Step", "amplitude", "2 kN"),
    ("load_force", "Step", "amplitude", "500 lbf"),
    ("load_force", "Step", "time", "50 ms"),
    ("load_force", "Ramp", "slope", "100 N/s"),
    ("load_force", "Ramp", "slope", "1 kN/min"),
    ("load_force", "Ramp", "start", "200 ms"),
    ("load_force", "Chirp", "amplitude", "1 kN"),
    ("load_force", "Chirp", "f1", "20 Hz"),
    ("load_force", "Chirp", "duration", "1500 ms"),
    ("load_force", "Chirp", "start", "0.1 min"),
    ("mu", "Constant", "value", "3 m/s^2"),
    ("mu", "Constant", "value", "300 cm/s**2"),
    ("delta1", "Step", "amplitude", "5 mm/ms^2"),
    ("mu", "Sine", "amplitude", "10 in/s^2"),
]


@pytest.fixture(scope="module")
def ureg():
    """A fresh pint registry (pint's defaults + ehss's DEFINITIONS), not ehss's own."""
    reg = pint.UnitRegistry(on_redefinition="ignore", cache_folder=None)
    for d in DEFINITIONS:
        reg.define(d)
    return reg


def _placed(channel: str, term) -> Signal:
    """The signal as the Python API holds it once the term is placed on ``channel``."""
    if channel == "reference":
        return Scenario(reference=term).reference
    return getattr(Uncertainty(**{channel: term}), channel)


def _toml_value(v) -> str:
    return f'"{v}"' if isinstance(v, str) else repr(v)


def _from_toml(tmp_path, channel: str, typ: str, fields: dict) -> Signal:
    table = ", ".join([f'type = "{typ}"'] + [f"{k} = {_toml_value(v)}" for k, v in
                                             fields.items()])
    head = [f"reference = [{{ {table} }}]"] if channel == "reference" else []
    lines = [*head, "[sim]", 'duration = "1 ms"', 'dt = "1 us"', "[controller]",
             'type = "OCNCS"']
    if channel != "reference":
        lines += ["[uncertainty]", f"{channel} = [{{ {table} }}]"]
    path = tmp_path / "signal_units.toml"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    sc = load_scenario(path).scenario
    return sc.reference if channel == "reference" else getattr(sc.uncertainty, channel)


def test_the_table_spans_every_channel_term_and_field_with_a_unit():
    assert {c for c, *_ in CASES} == set(CHANNEL_UNITS)
    assert {t for _, t, *_ in CASES} == set(TERMS)
    fields = {f for _, _, f, _ in CASES}
    assert {"amplitude", "value", "rms", "slope", "frequency", "phase", "time", "start",
            "duration", "bandwidth", "f1"} <= fields
    assert len({v.split(" ", 1)[1] for *_, v in CASES}) >= 20


@pytest.mark.parametrize("channel, typ, field, value", CASES,
                         ids=[f"{c}.{t}.{f}={v}" for c, t, f, v in CASES])
def test_each_quantity_converts_exactly_as_pint_in_python_and_toml(tmp_path, ureg, channel, typ,
                                                                    field, value):
    unit = field_unit(CHANNEL_UNITS[channel], field)
    number, text = value.split(" ", 1)
    want = ureg.Quantity(float(number), text).to(unit).magnitude
    fields = {**BASE[typ], field: value}
    py = _placed(channel, TERMS[typ](**fields)).terms[0]
    assert getattr(py, field) == want  # exactly, not approximately
    toml = _from_toml(tmp_path, channel, typ, fields).terms[0]
    assert getattr(toml, field) == want
    assert py == toml  # every other field too: one layer, one result


def test_a_number_is_si_and_the_placed_term_packs_as_the_numbers_do():
    by_units = Scenario(reference=Sine("10 mm", "1 Hz", "0 rad"),
                        uncertainty=Uncertainty(load_force=Step("2 kN", "50 ms")))
    by_numbers = Scenario(reference=Sine(0.01, 1.0), uncertainty=Uncertainty(
        load_force=Step(2000.0, 0.05)))
    assert by_units.reference == by_numbers.reference
    assert by_units.uncertainty == by_numbers.uncertainty
    a, b = by_units.pack(), by_numbers.pack()
    assert all((x == y).all() for x, y in zip(a, b, strict=True))
    # a bare quantity string is a constant of that channel
    assert Uncertainty(mu="3 m/s^2").mu == Signal((Constant(3.0),))


@pytest.mark.parametrize("channel, term, needle", [
    ("reference", Sine("2 N", 1.0), "reference[0].amplitude: '2 N' is a force, but amplitude "
                                    "is a length [m]"),
    ("delta1", Sine("2 Pa", 1.0), "delta1[0].amplitude: '2 Pa' is a pressure, but amplitude "
                                  "is an acceleration [m/s^2]"),
    ("delta2", Constant("1 mm"), "delta2[0].value: '1 mm' is a length, but value is a "
                                 "pressure rate [Pa/s]"),
    ("load_force", Ramp("100 N"), "load_force[0].slope: '100 N' is a force, but slope is "),
    ("mu", BandLimitedNoise("1 m/s", 10.0), "mu[0].rms: '1 m/s' is a velocity, but rms is an "
                                            "acceleration [m/s^2]"),
])
def test_a_level_of_the_wrong_dimension_is_refused_naming_the_field(tmp_path, channel, term,
                                                                     needle):
    with pytest.raises(ParameterError) as exc:
        _placed(channel, term)
    msg = str(exc.value)
    assert msg.startswith(needle) and "\n" not in msg
    assert exc.value.field == needle.split(":", 1)[0]
    typ = type(term).__name__
    fields = {**BASE[typ], **{k: v for k, v in term.to_dict().items()
                              if k != "type" and isinstance(v, str)}}
    with pytest.raises(ConfigError) as cfg:
        _from_toml(tmp_path, channel, typ, fields)
    where = "scenario." + ("" if channel == "reference" else "uncertainty.")
    assert str(cfg.value).startswith(where + needle.split(":", 1)[0] + ": ")


@pytest.mark.parametrize("make, needle", [
    (lambda: Sine(0.01, "1 m"), "Sine.frequency: '1 m' is a length, but frequency is a "
                                "frequency [Hz]"),
    (lambda: Sine(0.01, 1.0, "1 s"), "Sine.phase: '1 s' is a time, but phase is an angle"),
    (lambda: Step(1.0, "2 Hz"), "Step.time: '2 Hz' is a frequency, but time is a time [s]"),
    (lambda: Chirp(1.0, 1.0, 2.0, "1 N"), "Chirp.duration: '1 N' is a force"),
    (lambda: Sine("2 furlongz", 1.0), "Sine.amplitude: '2 furlongz': unknown unit"),
    (lambda: Sine("2", 1.0), "Sine.amplitude: '2' is a string without a unit"),
    (lambda: BandLimitedNoise("-1 N", 10.0), "BandLimitedNoise.rms must be >= 0"),
    (lambda: Sine("2 mm", 1.0)(0.0), "Sine.amplitude = '2 mm': a level with a unit takes the "
                                     "unit of the channel"),
])
def test_a_field_is_checked_when_the_term_is_made(make, needle):
    with pytest.raises(ParameterError) as exc:
        make()
    assert str(exc.value).startswith(needle) and "\n" not in str(exc.value)


def test_to_si_converts_an_unplaced_signal_by_hand():
    s = (Sine("10 mm", 1.0) + Constant("2 cm")).to_si("m", "y_d")
    assert s == Signal((Sine(0.01, 1.0), Constant(0.02)))
    assert s(0.0) == pytest.approx(0.02)
    with pytest.raises(ParameterError, match=r"^y_d\[1\]\.value: '2 N' is a force"):
        (Sine(0.01, 1.0) + Constant("2 N")).to_si("m", "y_d")
