"""Scenario files (ehss.cli.config): units, validation with dotted field names, comparison
files. Nothing here simulates."""

from __future__ import annotations

import math
import tomllib

import pytest

import ehss
from ehss.cli.config import (
    convert_units,
    load_compare,
    load_scenario,
    parse_quantity,
    to_si,
)
from ehss.core.units import convert, registry
from ehss.errors import ConfigError, ParameterError

# ------------------------------------------------------------------------------------ units


@pytest.mark.parametrize("unit, factor", [
    ("m", 1.0), ("mm", 1e-3), ("um", 1e-6), ("µm", 1e-6), ("s", 1.0), ("ms", 1e-3),
    ("us", 1e-6), ("min", 60.0), ("kHz", 1e3), ("MPa", 1e6), ("bar", 1e5), ("kg", 1.0),
    ("g", 1e-3), ("L/min", 1e-3 / 60), ("m^3/s", 1.0), ("m^3/(s Pa)", 1.0), ("N s/m", 1.0),
    ("N*s/m", 1.0), ("MPa/s", 1e6), ("m/s^2", 1.0), ("mm^2", 1e-6), ("deg", math.pi / 180),
    ("kN", 1e3), ("L", 1e-3),
])
def test_unit_factors(unit, factor):
    si = {"deg": "rad"}.get(unit) or str(registry().Quantity(1.0, unit).to_base_units().units)
    assert convert(f"1 {unit}", si, "x") == pytest.approx(factor, rel=1e-12)


def test_unit_dimensions_are_compared():
    assert convert("1 L/min", "m^3/s", "q") == pytest.approx(1e-3 / 60)
    assert convert("1 N s/m", "kg/s", "b") == 1.0
    assert convert("1 m^3/(s Pa)", "m^3/s/Pa", "c") == 1.0
    with pytest.raises(ParameterError):  # 2 pi apart: never mixed up
        convert("1 rad/s", "Hz", "f")
    with pytest.raises(ParameterError):
        convert("1 Hz", "rad/s", "w")


@pytest.mark.parametrize("bad", ["wobbles", "m^", "(m", "m//s", "1/s"])
def test_unreadable_units(bad):
    with pytest.raises(ParameterError):
        convert(f"1 {bad}", "m", "x")


def test_to_si():
    assert to_si("1 us", "s", "sim.dt") == pytest.approx(1e-6)
    assert to_si("30 L/min", "m^3/s", "q") == pytest.approx(5e-4)
    assert to_si("8 MPa", "Pa", "p") == pytest.approx(8e6)
    assert to_si(0.25, "s", "x") == 0.25  # numbers are SI already
    assert to_si("-1.5e-3 m", "m", "x") == pytest.approx(-1.5e-3)
    assert parse_quantity("2.5e3 Pa/s") == (2500.0, "Pa/s")


@pytest.mark.parametrize("value, needle", [
    ("1 mm", "is a length, but dt is a time [s]"),
    ("5", "without a unit"),
    ("fast", "expected a number [s]"),
    ("3 wobbles", "unknown unit"),
])
def test_to_si_errors_name_the_field(value, needle):
    with pytest.raises(ConfigError) as exc:
        to_si(value, "s", "scenario.sim.dt")
    assert needle in str(exc.value)
    assert str(exc.value).startswith("scenario.sim.dt: ")
    assert exc.value.path == "scenario.sim.dt"


def test_convert_units_walks_sections_and_signal_terms():
    data = {
        "sim": {"dt": "2 us", "duration": 1.0, "mode": "continuous"},
        "reference": [{"type": "Sine", "amplitude": "10 mm", "frequency": "2 Hz",
                       "phase": "90 deg"}],
        "uncertainty": {"delta2": [{"type": "Sine", "amplitude": "2000 MPa/s",
                                    "frequency": 1.0}],
                        "load_force": [{"type": "Step", "amplitude": "1 kN", "time": "2 s"}]},
        "controller": {"type": "OCNCS", "kb": "1 mm", "k1": 200.0},
    }
    out = convert_units(data)
    assert out["sim"] == {"dt": pytest.approx(2e-6), "duration": 1.0, "mode": "continuous"}
    term = out["reference"][0]
    assert term["amplitude"] == pytest.approx(0.01) and term["frequency"] == 2.0
    assert term["phase"] == pytest.approx(math.pi / 2)
    assert out["uncertainty"]["delta2"][0]["amplitude"] == pytest.approx(2e9)
    assert out["uncertainty"]["load_force"][0] == {"type": "Step", "amplitude": 1000.0,
                                                   "time": 2.0}
    assert out["controller"]["kb"] == pytest.approx(1e-3)
    with pytest.raises(ConfigError, match=r"scenario\.uncertainty\.delta1\[0\]\.amplitude"):
        convert_units({"uncertainty": {"delta1": [{"type": "Sine", "amplitude": "2 m",
                                                   "frequency": 1}]}})


# ------------------------------------------------------------------------------- scenarios

def _write(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def _toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()
                                if x is not None) + " }"
    return repr(float(v)) if isinstance(v, float) else str(v)


def _to_toml(d, prefix=""):
    """A small TOML writer for a Scenario.to_dict() (no None, nested tables)."""
    lines, tables = [], []
    for k, v in d.items():
        if v is None:
            continue
        if isinstance(v, dict):
            tables.append((k, v))
        else:
            lines.append(f"{k} = {_toml_value(v)}")
    for k, v in tables:
        name = f"{prefix}.{k}" if prefix else k
        lines.append(f"[{name}]")
        lines.append(_to_toml(v, name))
    return "\n".join(lines)


def test_a_scenario_round_trips_through_toml(tmp_path):
    sc = ehss.paper_setup("ESMO-OCNCS", derivative="numeric")
    d = sc.to_dict()
    d.pop("bench", None)  # an optional section of another module; defaults either way
    path = _write(tmp_path, _to_toml(d))
    got = load_scenario(path).scenario
    assert got.to_dict() == sc.to_dict()


def test_load_scenario_window_and_overrides(tmp_path):
    path = _write(tmp_path, '[sim]\nduration = "2 s"\ndt = "10 us"\n[metrics]\n'
                            'window = [1.0, 2.0]\n[controller]\ntype = "BC"\n')
    cfg = load_scenario(path, {"duration": 0.5, "dt": None})
    assert cfg.window == (1.0, 2.0)
    assert cfg.scenario.sim.duration == 0.5 and cfg.scenario.sim.dt == pytest.approx(1e-5)
    # one term may be written as a table
    path = _write(tmp_path, 'reference = { type = "Sine", amplitude = 0.02, frequency = 0.5 }\n'
                            '[sim]\n[controller]\ntype = "BC"\n')
    assert load_scenario(path).scenario.reference(0.5) == pytest.approx(0.02)


@pytest.mark.parametrize("text, field", [
    ("[sim]\nbogus = 1\n", "scenario.sim.bogus"),
    ("nonsense = 1\n", "scenario.nonsense"),
    ('[sim]\nduration = "1 mm"\n', "scenario.sim.duration"),
    ('[sim]\ndt = "quick"\n', "scenario.sim.dt"),
    ("[sim]\ndt = true\n", "scenario.sim.dt"),
    ('[controller]\ntype = "OCNCS"\nk1 = -200.0\n', "scenario.controller.k1"),
    ('[controller]\ntype = "BC"\nk3 = "300"\n', "scenario.controller.k3"),
    ('[controller]\ntype = "OCNCS"\nkb = 0.0\n', "scenario.controller.kb"),
    ('[controller]\ntype = "OCNCS"\nkb = "-2 mm"\n', "scenario.controller.kb"),
    ('[controller]\ntype = "LQR"\n', "scenario.controller.type"),
    ('[controller]\ntype = "OCNCS"\nuse_estimates = true\n', "scenario.observer"),
    ('[plant.params]\nm = "500 g/s"\n', "scenario.plant.params.m"),
    ('[plant.params]\nbeta_e = -1.0\n', "scenario.plant.params.beta_e"),
    ('[metrics]\nwindow = [2.0, 1.0]\n', "scenario.metrics.window"),
    ('[metrics]\nfrom = 1\n', "scenario.metrics.from"),
    ('[[controllers]]\nlabel = "x"\ncontroller = { type = "BC" }\n', "scenario.controllers"),
])
def test_bad_scenarios_name_the_field_in_one_line(tmp_path, text, field):
    with pytest.raises(ConfigError) as exc:
        load_scenario(_write(tmp_path, text))
    msg = str(exc.value)
    assert msg.startswith(field), msg
    # one line naming the field (a missing [sim] or [controller] table is reported once the
    # fields given are right)
    assert len(msg.splitlines()) == len(exc.value.errors)
    assert all("\n" not in str(e) and str(e).startswith("scenario.") for e in exc.value.errors)


def test_unreadable_files(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        load_scenario(tmp_path / "missing.toml")
    with pytest.raises(ConfigError, match="invalid TOML"):
        load_scenario(_write(tmp_path, "[sim\n"))


# --------------------------------------------------------------------------- comparisons

COMPARE = """
reference = [{ type = "Sine", amplitude = 0.01, frequency = 1.0 }]
[sim]
duration = "1 s"
[[controllers]]
label = "A"
controller = { type = "OCNCS" }
[[controllers]]
label = "B"
controller = { type = "OCNCS", use_estimates = true }
observer = { type = "ESMO", L4 = 300.0 }
"""


def test_load_compare(tmp_path):
    cfg = load_compare(_write(tmp_path, COMPARE))
    assert list(cfg.scenarios) == ["A", "B"]
    a, b = cfg.scenarios["A"], cfg.scenarios["B"]
    assert a.observer is None and b.observer.L4 == 300.0
    assert a.sim == b.sim and a.sim.duration == 1.0
    assert b.name == "B"


@pytest.mark.parametrize("edit, field", [
    (("k1 = -1.0", 'type = "OCNCS", k1 = -1.0'), "controllers[0].controller.k1"),
    (("L4 = 300.0", "L4 = -3.0"), "controllers[1].observer.L4"),
    (('label = "B"', 'label = "A"'), "controllers[1].label"),
    (('label = "B"', 'label = "B"\ncolour = "red"'), "controllers[1].colour"),
    (('duration = "1 s"', 'duration = "1 kg"'), "scenario.sim.duration"),
])
def test_bad_comparisons_name_the_field(tmp_path, edit, field):
    old, new = edit
    text = COMPARE.replace('type = "OCNCS" }', 'type = "OCNCS", k1 = -1.0 }', 1) \
        if old == "k1 = -1.0" else COMPARE.replace(old, new)
    with pytest.raises(ConfigError) as exc:
        load_compare(_write(tmp_path, text))
    assert str(exc.value).startswith(field), str(exc.value)


def test_compare_needs_controllers(tmp_path):
    with pytest.raises(ConfigError, match="controllers"):
        load_compare(_write(tmp_path, "[sim]\nduration = 1.0\n"))
    with pytest.raises(ConfigError, match="inside each"):
        load_compare(_write(tmp_path, COMPARE + '[controller]\ntype = "BC"\n'))


def test_examples_parse_as_toml():
    """Every example is valid TOML (the examples test runs them)."""
    from pathlib import Path

    for p in (Path(__file__).parents[1] / "examples").glob("*.toml"):
        with open(p, "rb") as fh:
            tomllib.load(fh)
