"""Units a hydraulics engineer types (ehss.core.units): one pint-based layer for scenario
files and the Python API. Every spelling is converted exactly as pint converts it (pint's
default registry with ehss's stated DEFINITIONS), a wrong dimension is refused naming the
field, and a file with three errors reports three. Nothing here simulates."""

from __future__ import annotations

import subprocess
import sys

import pint
import pytest

from ehss.cli.config import load_scenario
from ehss.controllers import OCNCS
from ehss.core.units import DEFINITIONS, convert, registry
from ehss.errors import ConfigError, ParameterError
from ehss.plant import Limits
from ehss.plant.parameters import HydraulicParameters
from ehss.simulation.scenario import SimSettings


@pytest.fixture(scope="module")
def pint_reference():
    """A fresh pint registry (pint's defaults + ehss's DEFINITIONS), not ehss's own."""
    ureg = pint.UnitRegistry(on_redefinition="ignore", cache_folder=None)
    for d in DEFINITIONS:
        ureg.define(d)
    return ureg


# (TOML section, field, Python class, SI unit of the field, value typed)
SPELLINGS = [
    # pressure
    ("plant.params", "p_s", "params", "Pa", "3000 psi"),
    ("plant.params", "p_s", "params", "Pa", "210 bar"),
    ("plant.params", "p_s", "params", "Pa", "8 MPa"),
    ("plant.params", "dp_r", "params", "Pa", "21e3 kPa"),
    ("plant.params", "beta_e", "params", "Pa", "100000 psi"),
    ("plant.params", "beta_e", "params", "Pa", "1.5 GPa"),
    # flow
    ("plant.params", "Q_r", "params", "m^3/s", "10 gpm"),
    ("plant.params", "Q_r", "params", "m^3/s", "30 L/min"),
    ("plant.params", "Q_r", "params", "m^3/s", "5e-4 m^3/s"),
    ("plant.params", "Q_r", "params", "m^3/s", "2 l/s"),
    # length
    ("controller", "kb", "controller", "m", "2 in"),
    ("controller", "kb", "controller", "m", "1 mm"),
    ("controller", "kb", "controller", "m", "0.5 cm"),
    ("controller", "kb", "controller", "m", "800 um"),
    # volume
    ("plant.params", "V_t", "params", "m^3", "50 cc"),
    ("plant.params", "V_t", "params", "m^3", "23 in^3"),
    ("plant.params", "V_t", "params", "m^3", "0.38 L"),
    ("plant.params", "V_t", "params", "m^3", "1e-3 m3"),
    ("plant.params", "V_t", "params", "m^3", "380 mL"),
    # force-related (the viscous damping is a force per velocity; the limits' velocity too)
    ("plant.params", "B_p", "params", "N s/m", "7500 N s/m"),
    ("plant.params", "B_p", "params", "N s/m", "40 lbf s/in"),
    ("plant.params", "B_p", "params", "N s/m", "7.5 kN*s/m"),
    # mass
    ("plant.params", "m", "params", "kg", "1100 lb"),
    # time
    ("sim", "dt", "sim", "s", "1 us"),
    ("sim", "dt", "sim", "s", "1 µs"),
    ("sim", "dt", "sim", "s", "0.01 ms"),
    ("sim", "duration", "sim", "s", "10 ms"),
    ("sim", "duration", "sim", "s", "0.5 s"),
    ("sim", "log_rate", "sim", "Hz", "2 kHz"),
    ("limits", "velocity", "limits", "m/s", "20 in/s"),
]


def _python(kind: str, field: str, value):
    """The Python API object built with ``field=value`` and the value it holds."""
    if kind == "params":
        return getattr(HydraulicParameters(**{field: value}), field)
    if kind == "controller":
        return getattr(OCNCS(**{field: value}), field)
    if kind == "limits":
        return getattr(Limits(**{field: value}), field)
    kw = {field: value}
    if field == "dt":
        kw["duration"] = 1e-3
    return getattr(SimSettings(**kw), field)


def _toml(section: str, field: str, value: str) -> str:
    if section == "limits":
        section = "plant.limits"
    sim = {"duration": "1 ms", "dt": "1 us"}
    if section == "sim":
        sim[field] = value
    lines = ["[sim]", *(f'{k} = "{v}"' for k, v in sim.items()), "[controller]",
             'type = "OCNCS"']
    if section == "controller":
        lines.append(f'{field} = "{value}"')
    elif section != "sim":
        lines += [f"[{section}]", f'{field} = "{value}"']
    return "\n".join(lines) + "\n"


def _from_toml(tmp_path, section, field, value):
    path = tmp_path / "units.toml"
    path.write_text(_toml(section, field, value), encoding="utf-8")
    sc = load_scenario(path).scenario
    obj = {"sim": sc.sim, "controller": sc.controller, "plant.params": sc.plant.params,
           "limits": sc.plant.limits}[section]
    return getattr(obj, field)


def test_the_table_spans_at_least_20_spellings_and_six_dimensions():
    assert len({v.split(" ", 1)[1] for *_, v in SPELLINGS}) >= 20
    assert {"Pa", "m^3/s", "m", "m^3", "N s/m", "s"} <= {u for _, _, _, u, _ in SPELLINGS}


@pytest.mark.parametrize("section, field, kind, unit, value", SPELLINGS,
                         ids=[f"{f}={v}" for _, f, _, _, v in SPELLINGS])
def test_each_spelling_converts_exactly_as_pint_in_toml_and_python(
        tmp_path, pint_reference, section, field, kind, unit, value):
    number, text = value.split(" ", 1)
    text = {"m3": "m**3"}.get(text, text)
    want = pint_reference.Quantity(float(number), text).to(unit).magnitude
    assert convert(value, unit, field) == want  # exactly, not approximately
    assert _python(kind, field, value) == want
    assert _from_toml(tmp_path, section, field, value) == want


def test_the_litre_is_exact_and_plain_pint_agrees_to_an_ulp():
    """ehss's DEFINITIONS make the litre 1e-3 m^3 exactly (pint's decimetre cubed is one
    rounding off); any other spelling converts as plain pint does."""
    plain = pint.UnitRegistry()
    assert convert("0.38 L", "m^3", "V_t") == 0.38e-3
    assert plain.Quantity(0.38, "L").to("m^3").magnitude == pytest.approx(0.38e-3, rel=1e-15)
    assert convert("3000 psi", "Pa", "p_s") == plain.Quantity(3000.0, "psi").to("Pa").magnitude


@pytest.mark.parametrize("field, kind, value, needle", [
    ("dt", "sim", "1 mm", "'1 mm' is a length, but dt is a time [s]"),
    ("duration", "sim", "3000 psi", "is a pressure, but duration is a time [s]"),
    ("p_s", "params", "10 gpm", "is a flow, but p_s is a pressure [Pa]"),
    ("Q_r", "params", "2 in", "is a length, but Q_r is a flow [m^3/s]"),
    ("V_t", "params", "50 N", "is a force, but V_t is a volume [m^3]"),
    ("kb", "controller", "1 us", "is a time, but kb is a length [m]"),
    ("velocity", "limits", "1 Hz", "is a frequency, but velocity is a velocity [m/s]"),
])
def test_a_wrong_dimension_is_refused_naming_the_field(tmp_path, field, kind, value, needle):
    with pytest.raises(ParameterError) as exc:
        _python(kind, field, value)
    assert needle in str(exc.value) and str(exc.value).startswith(f"{field}: ")
    assert exc.value.field == field and "\n" not in str(exc.value)
    section = {"sim": "sim", "params": "plant.params", "controller": "controller",
               "limits": "limits"}[kind]
    with pytest.raises(ConfigError) as exc:
        _from_toml(tmp_path, section, field, value)
    dotted = f"scenario.{'plant.' if kind == 'limits' else ''}{section}.{field}"
    assert str(exc.value).startswith(f"{dotted}: ") and needle in str(exc.value)


def test_angular_rates_and_frequencies_are_not_mixed_up():
    assert convert("100 rad/s", "rad/s", "omega") == 100.0
    with pytest.raises(ParameterError, match="is a frequency, but omega is an angular"):
        convert("100 Hz", "rad/s", "omega")


def test_sim_settings_take_unit_strings():
    s = SimSettings(dt="1 us", duration="5 ms")
    assert s.dt == 1e-6 and s.duration == 0.005 and s.steps == 5000


def test_a_file_with_three_errors_reports_three(tmp_path):
    path = tmp_path / "three.toml"
    path.write_text('[sim]\nduration = "10 ms"\ndt = "1 mm"\n'
                    '[controller]\ntype = "OCNCS"\nkb = "2 wobbles"\ntypo = 3\n'
                    '[plant.params]\np_s = "3000 psi"\n', encoding="utf-8")
    with pytest.raises(ConfigError) as exc:
        load_scenario(path)
    paths = [e.path for e in exc.value.errors]
    assert paths == ["scenario.sim.dt", "scenario.controller.kb", "scenario.controller.typo"]
    assert len(str(exc.value).splitlines()) == 3
    p = subprocess.run([sys.executable, "-m", "ehss", "validate", str(path)],
                       capture_output=True, text=True, check=False)
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 3 and all(line.startswith("ehss: error: ") for line in lines)
    assert "unknown unit 'wobbles'" in lines[1] and "Traceback" not in p.stderr


def test_importing_ehss_leaves_pint_alone():
    """ehss's registry is its own: importing ehss imports no pint, converting a quantity does
    not set pint's application registry, and ehss's registry is created once."""
    code = ("import sys, ehss\nassert 'pint' not in sys.modules\n"
            "import pint\napp = pint.get_application_registry().get()\n"
            "from ehss.simulation.scenario import SimSettings\nSimSettings(dt='1 us')\n"
            "assert pint.get_application_registry().get() is app\n"
            "from ehss.core.units import registry\nassert registry() is registry()\n"
            "assert registry() is not app\n")
    subprocess.run([sys.executable, "-c", code], check=True)
    assert registry() is registry()


def test_a_comparison_file_reports_every_error_once(tmp_path):
    from ehss.cli.config import load_compare

    path = tmp_path / "compare.toml"
    path.write_text('[sim]\nduration = "10 ms"\ndt = "1 mm"\n'
                    '[[controllers]]\nlabel = "a"\n'
                    'controller = { type = "OCNCS", kb = "2 wobbles" }\n'
                    '[[controllers]]\nlabel = "b"\ncontroller = { type = "BC", k9 = 1 }\n',
                    encoding="utf-8")
    with pytest.raises(ConfigError) as exc:
        load_compare(path)
    assert [e.path for e in exc.value.errors] == [
        "scenario.sim.dt", "controllers[0].controller.kb", "controllers[1].controller.k9"]
