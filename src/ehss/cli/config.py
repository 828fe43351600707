"""Scenario files for the command line: TOML with SI numbers or quantities with units.

A number is taken in the field's SI unit (``dt = 1e-6`` is 1e-6 s). A string with a unit is
converted to SI when its dimension is the field's (``dt = "1 us"``, ``p_s = "8 MPa"``,
``Q_r = "30 L/min"``, ``kb = "1 mm"``); a string of another dimension (``dt = "1 mm"``) or with an
unknown unit is refused with a :class:`~ehss.errors.ConfigError` naming the dotted field.
Gains and other fields without a unit in :data:`FIELD_UNITS` take plain numbers only.

``ehss compare`` files add a ``[[controllers]]`` array of tables, each with ``label``, a
``controller`` table and an optional ``observer`` table; everything else is shared. Both
commands read an optional ``[metrics]`` table with ``window = [t0, t1]`` [s].
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ehss.errors import ConfigError, did_you_mean
from ehss.simulation import Scenario

__all__ = [
    "FIELD_UNITS",
    "CompareConfig",
    "RunConfig",
    "load_compare",
    "load_scenario",
    "load_toml",
    "parse_quantity",
    "to_si",
]

# base dimensions: metre, kilogram, second, ampere, radian (kept apart so rad/s is not Hz)
_Dim = tuple[int, int, int, int, int]
_BASE: dict[str, tuple[float, _Dim]] = {
    "m": (1.0, (1, 0, 0, 0, 0)),
    "g": (1e-3, (0, 1, 0, 0, 0)),
    "s": (1.0, (0, 0, 1, 0, 0)),
    "min": (60.0, (0, 0, 1, 0, 0)),
    "h": (3600.0, (0, 0, 1, 0, 0)),
    "Hz": (1.0, (0, 0, -1, 0, 0)),
    "N": (1.0, (1, 1, -2, 0, 0)),
    "Pa": (1.0, (-1, 1, -2, 0, 0)),
    "bar": (1e5, (-1, 1, -2, 0, 0)),
    "L": (1e-3, (3, 0, 0, 0, 0)),
    "l": (1e-3, (3, 0, 0, 0, 0)),
    "V": (1.0, (2, 1, -3, -1, 0)),
    "A": (1.0, (0, 0, 0, 1, 0)),
    "rad": (1.0, (0, 0, 0, 0, 1)),
    "deg": (math.pi / 180.0, (0, 0, 0, 0, 1)),
}
_PREFIX = {"G": 1e9, "M": 1e6, "k": 1e3, "c": 1e-2, "m": 1e-3, "u": 1e-6, "µ": 1e-6,
           "n": 1e-9}
_DIM_NAMES: dict[_Dim, str] = {
    (1, 0, 0, 0, 0): "a length",
    (0, 1, 0, 0, 0): "a mass",
    (0, 0, 1, 0, 0): "a time",
    (0, 0, -1, 0, 0): "a frequency",
    (1, 1, -2, 0, 0): "a force",
    (-1, 1, -2, 0, 0): "a pressure",
    (-1, 1, -3, 0, 0): "a pressure rate",
    (3, 0, 0, 0, 0): "a volume",
    (2, 0, 0, 0, 0): "an area",
    (1, 0, -1, 0, 0): "a velocity",
    (1, 0, -2, 0, 0): "an acceleration",
    (3, 0, -1, 0, 0): "a flow",
    (0, 1, -1, 0, 0): "a damping coefficient",
    (4, -1, 1, 0, 0): "a leakage coefficient",
    (2, 1, -3, -1, 0): "a voltage",
    (0, 0, 0, 0, 1): "an angle",
    (0, 0, -1, 0, 1): "an angular velocity",
    (0, 0, 0, 0, 0): "dimensionless",
}

#: SI unit of each field that accepts a quantity string, by dotted path (signal terms are
#: handled by channel, see :func:`signal_unit`).
FIELD_UNITS: dict[str, str] = {
    "sim.duration": "s", "sim.dt": "s", "sim.Ts": "s", "sim.log_rate": "Hz", "sim.t0": "s",
    "controller.kb": "m", "controller.filter_omega": "rad/s", "controller.velocity_tau": "s",
    "plant.params.A_p": "m^2", "plant.params.m": "kg", "plant.params.B_p": "N s/m",
    "plant.params.C_il": "m^3/(s Pa)", "plant.params.V_t": "m^3", "plant.params.beta_e": "Pa",
    "plant.params.p_s": "Pa", "plant.params.u_max": "V", "plant.params.dp_r": "Pa",
    "plant.params.Q_r": "m^3/s",
    "plant.friction.coulomb": "N", "plant.friction.viscous": "N s/m",
    "plant.friction.smoothing_velocity": "m/s",
    "plant.limits.stroke": "m", "plant.limits.velocity": "m/s", "plant.limits.pressure": "Pa",
    "plant.chambers.stroke": "m", "plant.chambers.transition_pressure": "Pa",
    "plant.chambers.underlap": "V", "plant.chambers.fluid.vapour_pressure": "Pa",
    "initial.x1": "m", "initial.x2": "m/s", "initial.x3": "Pa", "initial.x_hat1": "m",
    "initial.x_hat2": "m/s", "initial.x_hat3": "Pa", "initial.Delta_hat1": "m/s^2",
    "initial.Delta_hat2": "Pa/s",
    "observer.omega": "rad/s", "observer.omega_p": "rad/s",
    "metrics.window": "s",
}
_CHANNEL_UNITS = {"reference": "m", "uncertainty.delta1": "m/s^2",
                  "uncertainty.delta2": "Pa/s", "uncertainty.load_force": "N",
                  "uncertainty.mu": "m/s^2"}
_TERM_FIELD_UNITS = {"frequency": "Hz", "f0": "Hz", "f1": "Hz", "bandwidth": "Hz",
                     "phase": "rad", "time": "s", "start": "s", "duration": "s"}

_NUMBER = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(.*?)\s*$")
_TOKEN = re.compile(r"\s*(\(|\)|\*|/|\.|[A-Za-zµ]+(?:\^-?\d+|\*\*-?\d+)?)")


def _unit_token(tok: str) -> tuple[float, _Dim]:
    name, power = tok, 1
    for sep in ("**", "^"):
        if sep in tok:
            name, p = tok.split(sep)
            power = int(p)
            break
    if name == "kg":
        f, d = 1.0, _BASE["g"][1]
    elif name in _BASE:
        f, d = _BASE[name]
    elif len(name) > 1 and name[0] in _PREFIX and name[1:] in _BASE:
        f, d = _PREFIX[name[0]] * _BASE[name[1:]][0], _BASE[name[1:]][1]
    else:
        raise ValueError(f"unknown unit {name!r}")
    return f**power, tuple(power * x for x in d)  # type: ignore[return-value]


def parse_unit(text: str) -> tuple[float, _Dim]:
    """``'m^3/(s Pa)'`` -> (factor to SI, dimension exponents over m, kg, s, A, rad)."""
    tokens = [t for t in _TOKEN.findall(text) if t.strip()]
    if "".join(tokens).replace(" ", "") != text.replace(" ", ""):
        raise ValueError(f"cannot read the unit {text!r}")
    pos = 0

    def expr() -> tuple[float, _Dim]:
        nonlocal pos
        f, d = term()
        while pos < len(tokens) and tokens[pos] != ")":
            op = tokens[pos]
            if op in ("*", "."):
                pos += 1
                f2, d2 = term()
                f, d = f * f2, tuple(a + b for a, b in zip(d, d2, strict=True))
            elif op == "/":
                pos += 1
                f2, d2 = term()
                f, d = f / f2, tuple(a - b for a, b in zip(d, d2, strict=True))
            else:  # juxtaposition: multiplication
                f2, d2 = term()
                f, d = f * f2, tuple(a + b for a, b in zip(d, d2, strict=True))
        return f, d

    def term() -> tuple[float, _Dim]:
        nonlocal pos
        if pos >= len(tokens):
            raise ValueError(f"cannot read the unit {text!r}")
        tok = tokens[pos]
        pos += 1
        if tok == "(":
            v = expr()
            if pos >= len(tokens) or tokens[pos] != ")":
                raise ValueError(f"unbalanced parentheses in the unit {text!r}")
            pos += 1
            return v
        if tok in (")", "*", "/", "."):
            raise ValueError(f"cannot read the unit {text!r}")
        return _unit_token(tok)

    if not tokens:
        raise ValueError("no unit")
    value = expr()
    if pos != len(tokens):
        raise ValueError(f"cannot read the unit {text!r}")
    return value


def parse_quantity(text: str) -> tuple[float, str]:
    """``'1 us'`` -> (1.0, 'us'); raises ValueError without a leading number.

    >>> parse_quantity("30 L/min")
    (30.0, 'L/min')
    """
    m = _NUMBER.match(text)
    if not m:
        raise ValueError(f"{text!r} is not a number followed by a unit")
    return float(m.group(1)), m.group(2)


def to_si(value: Any, unit: str, path: str) -> Any:
    """``value`` (number, or quantity string) in the SI ``unit`` of field ``path``; a
    quantity of another dimension raises a :class:`~ehss.errors.ConfigError` naming ``path``.

    >>> to_si("8 MPa", "Pa", "plant.params.p_s")
    8000000.0
    >>> round(to_si("30 L/min", "m^3/s", "plant.params.Q_r"), 9)
    0.0005
    >>> to_si(1e-6, "s", "sim.dt")  # a number is SI already
    1e-06
    """
    if not isinstance(value, str):
        return value
    want_f, want_d = parse_unit(unit)
    kind = _DIM_NAMES.get(want_d, f"in {unit}")
    try:
        number, u = parse_quantity(value)
    except ValueError:
        raise ConfigError(
            f"{path}: expected a number [{unit}] or a quantity such as '1 {unit}', "
            f"got {value!r}", path=path) from None
    if not u:
        raise ConfigError(
            f"{path}: {value!r} is a string without a unit; write {number!r} (a number in "
            f"{unit}) or '{number!r} {unit}'", path=path)
    try:
        f, d = parse_unit(u)
    except ValueError as exc:
        raise ConfigError(f"{path}: {value!r}: {exc}", path=path) from None
    if d != want_d:
        got = _DIM_NAMES.get(d, f"a quantity in {u}")
        raise ConfigError(
            f"{path}: {value!r} is {got}, but {path.split('.')[-1]} is {kind} [{unit}]; "
            f"give it in {unit} or a compatible unit", path=path)
    return number * f / want_f


def signal_unit(channel: str, key: str) -> str | None:
    base = _CHANNEL_UNITS.get(channel)
    if base is None:
        return None
    if key in _TERM_FIELD_UNITS:
        return _TERM_FIELD_UNITS[key]
    if key in ("amplitude", "value", "rms"):
        return base
    if key == "slope":
        return f"({base})/s"
    return None


def convert_units(data: Any, path: str = "", shown: str = "scenario") -> Any:
    """Return ``data`` with every quantity string converted to SI (see the module docstring).

    ``path`` is the dotted location inside the scenario; ``shown`` the prefix used in errors.
    """
    if isinstance(data, dict):
        out = {}
        for k, v in data.items():
            sub = f"{path}.{k}" if path else str(k)
            out[k] = convert_units(v, sub, shown)
        return out
    where = f"{shown}.{path}" if shown else path
    if isinstance(data, list):
        if path in _CHANNEL_UNITS:
            return [_convert_term(term, path, i, shown) for i, term in enumerate(data)]
        if path in FIELD_UNITS:
            return [to_si(v, FIELD_UNITS[path], f"{where}[{i}]") for i, v in enumerate(data)]
        return [convert_units(v, f"{path}[{i}]", shown) for i, v in enumerate(data)]
    if path in FIELD_UNITS:
        return to_si(data, FIELD_UNITS[path], where)
    return data


def _convert_term(term: Any, channel: str, i: int, shown: str) -> Any:
    if not isinstance(term, dict):
        return term
    out = {}
    for k, v in term.items():
        unit = signal_unit(channel, k)
        out[k] = to_si(v, unit, f"{shown}.{channel}[{i}].{k}") if unit else v
    return out


def _as_term_list(data: dict) -> dict:
    """Accept one signal term as a table (``reference = {type = "Sine", ...}``) as well as an
    array of tables."""
    data = dict(data)
    if isinstance(data.get("reference"), dict):
        data["reference"] = [data["reference"]]
    unc = data.get("uncertainty")
    if isinstance(unc, dict):
        unc = dict(unc)
        for k in ("delta1", "delta2", "load_force", "mu"):
            if isinstance(unc.get(k), dict):
                unc[k] = [unc[k]]
        data["uncertainty"] = unc
    return data


def _plugin_path(path: str | Path) -> None:
    """A plug-in named in a config (``law = "module:Class"``) is looked up beside the config
    file first (then on the usual import path)."""
    import sys

    folder = str(Path(path).resolve().parent)
    if folder not in sys.path:
        sys.path.insert(0, folder)


#: Largest configuration file read (a scenario is a few kB; this refuses a wrong file early).
MAX_CONFIG_BYTES = 4 * 2**20


def load_toml(path: str | Path) -> dict:
    """Read a TOML file; errors (missing, not a regular file, not UTF-8, bad syntax, empty) as
    one-line ConfigErrors."""
    p = Path(path)
    try:
        if p.exists() and not p.is_dir() and not p.is_file():
            raise ConfigError(f"{p}: not a regular file (a device, FIFO or socket); give a "
                              "TOML file", path=str(p))
        with open(p, "rb") as fh:
            raw = fh.read(MAX_CONFIG_BYTES + 1)
    except FileNotFoundError:
        raise ConfigError(f"{p}: no such file", path=str(p)) from None
    except IsADirectoryError:
        raise ConfigError(f"{p}: is a directory, not a TOML file", path=str(p)) from None
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read: {exc.strerror}", path=str(p)) from None
    if len(raw) > MAX_CONFIG_BYTES:
        raise ConfigError(f"{p}: larger than {MAX_CONFIG_BYTES // 2**20} MiB; not a scenario "
                          "file", path=str(p))
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{p}: not UTF-8 text (byte {exc.start}); a TOML file is UTF-8",
                          path=str(p)) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: invalid TOML: {exc}", path=str(p)) from None
    if not data:
        raise ConfigError(f"{p}: the file is empty; a scenario needs at least a [sim] table "
                          "(duration, dt) and a [controller] table (type)", path=str(p))
    return data


def _check_tables(raw: dict) -> None:
    """Every table-valued field given as a table (``sim = 5`` is refused here, naming the
    field, not deep inside the loader)."""
    from ehss.core.config import table_fields

    tables = set(table_fields(Scenario)) | set(_CLI_SECTIONS)
    for key, value in raw.items():
        if key in tables and value is not None and not isinstance(value, dict):
            raise ConfigError(f"scenario.{key}: expected a table [{key}], got {value!r} "
                              f"({type(value).__name__})", path=f"scenario.{key}")


def _require(raw: dict, required: tuple[str, ...]) -> None:
    """The tables a scenario file must state (checked after the fields are validated, so a
    wrong field is reported as such first)."""
    for key in required:
        if key not in raw:
            raise ConfigError(
                f"scenario.{key}: missing; a scenario file states its [{key}] table (the "
                "defaults are not silently assumed)", path=f"scenario.{key}")


@dataclass(frozen=True)
class RunConfig:
    """One scenario and its metric window (``None``: the whole run)."""

    scenario: Scenario
    window: tuple[float, float] | None = None


@dataclass(frozen=True)
class CompareConfig:
    """Several labelled scenarios sharing everything but the controller and observer."""

    scenarios: dict[str, Scenario]
    window: tuple[float, float] | None = None


_CLI_SECTIONS = ("metrics", "rt")  # read by the CLI (rt: ehss rt run, bench serve)


def _window(data: dict) -> tuple[float, float] | None:
    m = data.get("metrics")
    if m is None:
        return None
    if not isinstance(m, dict):
        raise ConfigError("scenario.metrics: expected a table with window = [t0, t1]",
                          path="metrics")
    unknown = set(m) - {"window"}
    if unknown:
        key = sorted(unknown)[0]
        raise ConfigError(f"scenario.metrics.{key}: unknown field{did_you_mean(key, ['window'])}"
                          "; valid fields: window", path="metrics")
    w = m.get("window")
    if w is None:
        return None
    if (not isinstance(w, list) or len(w) != 2
            or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in w)
            or not w[0] < w[1]):
        raise ConfigError(f"scenario.metrics.window: expected [t0, t1] with t0 < t1 [s], got "
                          f"{w!r}", path="metrics.window")
    return float(w[0]), float(w[1])


def _apply_overrides(data: dict, overrides: dict | None) -> dict:
    if not overrides:
        return data
    data = dict(data)
    overrides = {k: v for k, v in overrides.items() if v is not None}
    if "seed" in overrides:  # the scenario's own field, not one of [sim]
        data["seed"] = overrides.pop("seed")
    sim = dict(data.get("sim") or {})
    sim.update(overrides)
    data["sim"] = sim
    return data


def load_scenario(path: str | Path, overrides: dict | None = None) -> RunConfig:
    """Read one scenario file (``ehss simulate``); ``overrides`` replaces ``[sim]`` fields
    (and ``seed``, the scenario's)."""
    raw = load_toml(path)
    _plugin_path(path)
    if "controllers" in raw:
        raise ConfigError("scenario.controllers: a [[controllers]] array is for 'ehss compare';"
                          " 'ehss simulate' takes one [controller] table", path="controllers")
    _check_tables(raw)
    data = convert_units(_as_term_list(raw))
    window = _window(data)
    data = {k: v for k, v in data.items() if k not in _CLI_SECTIONS}
    data = _apply_overrides(data, overrides)
    scenario = Scenario.from_dict(data, path="scenario")
    _require(raw, ("sim", "controller"))
    return RunConfig(scenario, window)


def load_compare(path: str | Path, overrides: dict | None = None) -> CompareConfig:
    """Read a comparison file (``ehss compare``): shared scenario + ``[[controllers]]``."""
    raw = load_toml(path)
    _plugin_path(path)
    _check_tables({k: v for k, v in raw.items() if k != "controllers"})
    entries = raw.get("controllers")
    if not isinstance(entries, list) or not entries:
        raise ConfigError(
            "scenario.controllers: missing; add [[controllers]] tables, each with label and a "
            "controller table (and optionally an observer table)", path="controllers")
    for key in ("controller", "observer"):
        if key in raw:
            raise ConfigError(
                f"scenario.{key}: in a comparison file the {key} goes inside each "
                "[[controllers]] entry", path=key)
    shared = {k: v for k, v in raw.items() if k != "controllers"}
    shared = convert_units(_as_term_list(shared))
    window = _window(shared)
    shared = {k: v for k, v in shared.items() if k not in _CLI_SECTIONS}
    shared = _apply_overrides(shared, overrides)
    scenarios: dict[str, Scenario] = {}
    for i, entry in enumerate(entries):
        where = f"controllers[{i}]"
        if not isinstance(entry, dict):
            raise ConfigError(f"{where}: expected a table", path=where)
        unknown = set(entry) - {"label", "controller", "observer"}
        if unknown:
            key = sorted(unknown)[0]
            hint = did_you_mean(key, ("label", "controller", "observer"))
            raise ConfigError(f"{where}.{key}: unknown field{hint}; valid fields: "
                              "controller, label, observer", path=where)
        if "controller" not in entry:
            raise ConfigError(f"{where}.controller: missing", path=f"{where}.controller")
        label = entry.get("label", entry["controller"].get("type", f"run{i}")
                          if isinstance(entry["controller"], dict) else f"run{i}")
        if (not isinstance(label, str) or not re.fullmatch(r"[A-Za-z0-9_+-][A-Za-z0-9_.+-]*",
                                                            label) or len(label) > 64):
            raise ConfigError(f"{where}.label: 1 to 64 letters, digits and _ . + -, not "
                              f"starting with '.' (it names files), got {label!r}",
                              path=f"{where}.label")
        if label in scenarios:
            raise ConfigError(f"{where}.label: {label!r} is used twice", path=f"{where}.label")
        part = convert_units({k: entry[k] for k in ("controller", "observer") if k in entry},
                             shown=where)
        d = {**shared, **part, "name": label}
        try:
            scenarios[label] = Scenario.from_dict(d, path="scenario")
        except ConfigError as exc:
            p = exc.path or ""
            if p.startswith(("scenario.controller", "scenario.observer")):
                msg = str(exc).replace("scenario.", f"{where}.", 1)
                raise ConfigError(msg, path=p.replace("scenario", where, 1)) from None
            raise
    _require(raw, ("sim",))
    return CompareConfig(scenarios, window)
