"""Scenario files for the command line: TOML with SI numbers or quantities with units.

A number is taken in the field's SI unit (``dt = 1e-6`` is 1e-6 s). A string with a unit is
converted to SI by :mod:`ehss.core.units` (pint) when its dimension is the field's (``dt = "1 us"``,
``p_s = "3000 psi"``, ``Q_r = "10 gpm"``, ``kb = "2 in"``); a string of another dimension
(``dt = "1 mm"``) or with an unknown unit is refused with a :class:`~ehss.errors.ConfigError`
naming the dotted field. Every error of a file is reported at once (the error's ``errors``).
Gains and other fields without a unit in :data:`FIELD_UNITS` take plain numbers only.

``ehss compare`` files add a ``[[controllers]]`` array of tables, each with ``label``, a
``controller`` table and an optional ``observer`` table; everything else is shared. Both
commands read an optional ``[metrics]`` table with ``window = [t0, t1]`` [s].
"""

from __future__ import annotations

import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ehss.errors import ConfigError, ParameterError, did_you_mean
from ehss.signals import CHANNEL_UNITS, field_unit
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
    "plant.chambers.V0": "m^3", "plant.chambers.p_r": "Pa", "plant.chambers.C_el": "m^3/(s Pa)",
    "plant.friction.static": "N", "plant.friction.stribeck_velocity": "m/s",
    "plant.spool.bandwidth_hz": "Hz", "plant.spool.u_max": "V",
    "plant.end_stops.x_min": "m", "plant.end_stops.x_max": "m",
    "plant.end_stops.stiffness": "N/m", "plant.end_stops.damping": "N s/m",
    "bench.delay": "s",
    "initial.x1": "m", "initial.x2": "m/s", "initial.x3": "Pa", "initial.x_hat1": "m",
    "initial.x_hat2": "m/s", "initial.x_hat3": "Pa", "initial.Delta_hat1": "m/s^2",
    "initial.Delta_hat2": "Pa/s",
    "observer.omega": "rad/s", "observer.omega_p": "rad/s",
    "metrics.window": "s",
}
# the signal channels by their place in a scenario file, in ehss.signals's units (one table)
_CHANNEL_UNITS = {("reference" if k == "reference" else f"uncertainty.{k}"): u
                  for k, u in CHANNEL_UNITS.items()}

def parse_quantity(text: str) -> tuple[float, str]:
    """``'1 us'`` -> (1.0, 'us'); raises ValueError without a leading number.

    >>> parse_quantity("30 L/min")
    (30.0, 'L/min')
    """
    from ehss.core.units import _NUMBER

    m = _NUMBER.match(text)
    if not m:
        raise ValueError(f"{text!r} is not a number followed by a unit")
    return float(m.group(1)), m.group(2)


def to_si(value: Any, unit: str, path: str) -> Any:
    """``value`` (number, or quantity string) in the SI ``unit`` of field ``path``
    (``ehss.core.units.convert``); a quantity of another dimension raises a
    :class:`~ehss.errors.ConfigError` naming ``path``.

    >>> to_si("8 MPa", "Pa", "plant.params.p_s")
    8000000.0
    >>> round(to_si("30 L/min", "m^3/s", "plant.params.Q_r"), 9)
    0.0005
    >>> to_si(1e-6, "s", "sim.dt")  # a number is SI already
    1e-06
    """
    from ehss.core.units import convert

    try:
        return convert(value, unit, path)
    except ParameterError as exc:
        raise ConfigError(str(exc), path=path) from None


def signal_unit(channel: str, key: str) -> str | None:
    """The SI unit of key ``key`` of a term of the signal at ``channel`` (``'reference'``,
    ``'uncertainty.delta1'``, ...), as the Python API reads it
    (:func:`ehss.signals.field_unit`); None: no unit, or not a signal."""
    base = _CHANNEL_UNITS.get(channel)
    return None if base is None else field_unit(base, key)


_DROP = object()  # a field whose conversion failed (reported once, left out of the mapping)


def convert_units(data: Any, path: str = "", shown: str = "scenario",
                  errors: list[ConfigError] | None = None) -> Any:
    """Return ``data`` with every quantity string converted to SI (see the module docstring).

    ``path`` is the dotted location inside the scenario; ``shown`` the prefix used in errors.
    Every field that cannot be converted is reported: appended to ``errors`` (and left out of
    the mapping returned) when a list is given, else raised together as one ConfigError.
    """
    collect = [] if errors is None else errors
    out = _convert(data, path, shown, collect)
    if errors is None and collect:
        raise ConfigError.combine(collect)
    return out


def _convert(data: Any, path: str, shown: str, errors: list[ConfigError]) -> Any:
    if isinstance(data, dict):
        out = {}
        for k, v in data.items():
            sub = f"{path}.{k}" if path else str(k)
            got = _convert(v, sub, shown, errors)
            if got is not _DROP:
                out[k] = got
        return out
    where = f"{shown}.{path}" if shown else path
    if isinstance(data, list):
        if path in _CHANNEL_UNITS:
            items = [_convert_term(term, path, i, shown, errors) for i, term in enumerate(data)]
        elif path in FIELD_UNITS:
            items = [_si(v, FIELD_UNITS[path], f"{where}[{i}]", errors)
                     for i, v in enumerate(data)]
        else:
            items = [_convert(v, f"{path}[{i}]", shown, errors) for i, v in enumerate(data)]
        return _DROP if any(v is _DROP for v in items) else items
    if path in FIELD_UNITS:
        return _si(data, FIELD_UNITS[path], where, errors)
    return data


def _si(value: Any, unit: str, where: str, errors: list[ConfigError]) -> Any:
    try:
        return to_si(value, unit, where)
    except ConfigError as exc:
        errors.append(exc)
        return _DROP


def _convert_term(term: Any, channel: str, i: int, shown: str,
                  errors: list[ConfigError]) -> Any:
    if not isinstance(term, dict):
        return term
    out = {}
    for k, v in term.items():
        unit = signal_unit(channel, k)
        out[k] = _si(v, unit, f"{shown}.{channel}[{i}].{k}", errors) if unit else v
    return _DROP if any(v is _DROP for v in out.values()) else out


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
    errors: list[ConfigError] = []
    data = convert_units(_as_term_list(raw), errors=errors)
    window = _collect(errors, _window, data)
    data = {k: v for k, v in data.items() if k not in _CLI_SECTIONS}
    data = _apply_overrides(data, overrides)
    scenario = _collect(errors, Scenario.from_dict, data, path="scenario")
    if not errors:  # a missing table once the fields given are right (as before)
        _require(raw, ("sim", "controller"))
    if errors:  # every error of the file at once
        raise ConfigError.combine(errors)
    return RunConfig(scenario, window)


def _collect(errors: list[ConfigError], func, *args, **kwargs):
    """``func(*args, **kwargs)``, its ConfigError appended to ``errors`` (None returned)."""
    try:
        return func(*args, **kwargs)
    except ConfigError as exc:
        errors.append(exc)
        return None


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
    errors: list[ConfigError] = []
    shared = convert_units(_as_term_list(shared), errors=errors)
    window = _collect(errors, _window, shared)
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
                             shown=where, errors=errors)
        d = {**shared, **part, "name": label}
        try:
            scenarios[label] = Scenario.from_dict(d, path="scenario")
        except ConfigError as exc:
            for e in exc.errors:
                p = e.path or ""
                if p.startswith(("scenario.controller", "scenario.observer")):
                    msg = str(e).replace("scenario.", f"{where}.", 1)
                    e = ConfigError(msg, path=p.replace("scenario", where, 1))
                if all(str(e) != str(f) for f in errors):  # a shared field's error once
                    errors.append(e)
    if not errors:  # a missing table once the fields given are right (as before)
        _require(raw, ("sim",))
    if errors:  # every error of the file at once
        raise ConfigError.combine(errors)
    return CompareConfig(scenarios, window)


def scenario_schema() -> dict:
    """The JSON Schema (draft 2020-12) of a scenario file (``ehss simulate``, ``ehss
    compare``): every table and field :func:`load_scenario` and :func:`load_compare` read,
    their types, defaults and SI units (a quantity field takes a number in its SI unit or a
    string with a compatible unit). ``ehss config schema`` prints it, for editors that complete
    and check TOML files against a JSON Schema (e.g. Taplo, the Even Better TOML extension)."""
    from ehss._version import __version__
    from ehss.core.config import json_schema

    schema = json_schema(Scenario, FIELD_UNITS, signal_units=signal_unit)
    props = schema["properties"]
    props["metrics"] = {
        "type": "object", "additionalProperties": False,
        "description": "the metric window of ehss simulate / compare",
        "properties": {"window": {"type": "array", "minItems": 2, "maxItems": 2,
                                  "items": {"type": "number"},
                                  "description": "[t0, t1] [s], t0 < t1"}}}
    props["rt"] = {"type": "object", "description": "settings of ehss rt run and ehss bench "
                                                    "serve (see ehss.realtime)"}
    entry = {"type": "object", "additionalProperties": False, "required": ["controller"],
             "properties": {"label": {"type": "string",
                                      "pattern": r"^[A-Za-z0-9_+-][A-Za-z0-9_.+-]{0,63}$"},
                            "controller": props["controller"],
                            "observer": props["observer"]}}
    props["controllers"] = {"type": "array", "minItems": 1, "items": entry,
                            "description": "ehss compare: the runs compared (the other tables "
                                           "are shared)"}
    schema.update({"$schema": "https://json-schema.org/draft/2020-12/schema",
                   "$id": f"https://ehss.invalid/schema/scenario-{__version__}.json",
                   "title": "ehss scenario file",
                   "description": "A scenario file of ehss simulate (one [controller]) or ehss "
                                  "compare ([[controllers]]). Numbers are SI; a string with a "
                                  "unit ('3000 psi', '10 gpm', '1 us') is converted."})
    return schema
