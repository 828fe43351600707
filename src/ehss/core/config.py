"""Generic, validated conversion between nested configuration mappings (TOML, JSON) and the
frozen dataclasses of the API. Errors name the offending field by its dotted path."""

from __future__ import annotations

import dataclasses
import functools
import types
import typing
from pathlib import Path
from typing import Any

from ehss.errors import ConfigError, ParameterError, did_you_mean


def to_dict(obj) -> Any:
    """A JSON-able mapping of a (nested) config dataclass; signals become lists of terms."""
    from ehss.signals import Signal, Term

    if isinstance(obj, Signal):
        return obj.to_list()
    if isinstance(obj, Term):
        return [obj.to_dict()]
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        out = {}
        if hasattr(obj, "type_name"):
            out["type"] = obj.type_name
            if getattr(obj, "import_path", None):  # a plug-in: where its class lives
                out["law"] = obj.import_path
        for f in dataclasses.fields(obj):
            out[f.name] = to_dict(getattr(obj, f.name))
        return out
    if isinstance(obj, dict):
        return {k: to_dict(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_dict(v) for v in obj]
    return obj


def _type_ok(value, hint) -> bool:
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        return any(_type_ok(value, a) for a in typing.get_args(hint))
    if hint is type(None):
        return value is None
    if hint is float:
        return isinstance(value, int | float) and not isinstance(value, bool)
    if hint is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if hint is bool:
        return isinstance(value, bool)
    if hint is str:
        return isinstance(value, str)
    if origin is dict or hint is dict:
        return isinstance(value, dict)
    return True


def from_dict(cls, data, path: str):
    """Build dataclass ``cls`` from mapping ``data``; unknown or mistyped fields raise
    :class:`ConfigError` naming ``path.field``, every wrong field of the mapping at once
    (:meth:`ConfigError.combine`)."""
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a table/mapping, got {data!r}", path=path)
    hints = _hints(cls)
    names = {f.name for f in dataclasses.fields(cls) if f.init}
    kwargs = {}
    errors: list[ConfigError] = []
    for key, value in data.items():
        if key in ("type", "law") and getattr(cls, "registry", None) is not None:
            continue
        try:
            _field(cls, key, value, names, hints, path, kwargs)
        except ConfigError as exc:
            errors.append(exc)
    if errors:  # every field's error, not the first only
        raise ConfigError.combine(errors)
    try:
        return cls(**kwargs)
    except ParameterError as exc:
        field = f"{path}.{exc.field}" if exc.field else path
        msg = str(exc)
        if exc.field and msg.startswith(f"{exc.field}: "):  # a unit error names its field
            msg = msg[len(exc.field) + 2:]
        raise ConfigError(f"{field}: {msg}", path=field) from None
    except TypeError as exc:  # pragma: no cover - missing required fields
        raise ConfigError(f"{path}: {exc}", path=path) from None


def _field(cls, key, value, names, hints, path, kwargs) -> None:
    """Validate field ``key`` of ``cls`` into ``kwargs``; a ConfigError naming it if wrong."""
    from ehss.signals import as_signal

    if key not in names:
        raise ConfigError(
            f"{path}.{key}: unknown field{did_you_mean(key, names)}; valid fields: "
            f"{', '.join(sorted(names))}",
            path=f"{path}.{key}",
        )
    hint = hints.get(key)
    sub = f"{path}.{key}"
    if hint is not None and _is_signal(hint):
        try:
            kwargs[key] = as_signal(value)
        except ParameterError as exc:
            raise ConfigError(f"{sub}: {exc}", path=sub) from None
        return
    dc = _dataclass_in(hint)
    if dc is not None and isinstance(value, dict):
        kwargs[key] = from_dict(_resolve(dc, value, sub), value, sub)
        return
    if hint is not None and not _type_ok(value, hint):
        raise ConfigError(
            f"{sub}: expected {_hint_name(hint)}, got {value!r} ({type(value).__name__})",
            path=sub,
        )
    kwargs[key] = tuple(value) if isinstance(value, list) else value


@functools.cache
def _hints(cls) -> dict:
    """The type hints of dataclass ``cls`` (resolved once per class: resolving them was two
    thirds of building a scenario from a mapping, which a study does per run)."""
    return typing.get_type_hints(cls)


def table_fields(cls) -> tuple[str, ...]:
    """The fields of dataclass ``cls`` that a config gives as a table (a nested dataclass, not
    a signal)."""
    hints = typing.get_type_hints(cls)
    return tuple(
        f.name for f in dataclasses.fields(cls)
        if f.init and not _is_signal(hints.get(f.name)) and _dataclass_in(hints.get(f.name))
        is not None
    )


def _is_signal(hint) -> bool:
    from ehss.signals import Signal

    return hint is Signal or (
        typing.get_origin(hint) in (typing.Union, types.UnionType)
        and Signal in typing.get_args(hint)
    )


def _dataclass_in(hint):
    if hint is None:
        return None
    if dataclasses.is_dataclass(hint):
        return hint
    for a in typing.get_args(hint):
        if dataclasses.is_dataclass(a):
            return a
    return None


def _resolve(base, value, path):
    """Polymorphic configs (controllers, observers) choose their class by ``type``."""
    registry = getattr(base, "registry", None)
    if registry is None:
        return base
    if "law" in value:  # a plug-in named by its import path ("module:Class")
        path_ = value["law"]
        if not isinstance(path_, str):
            raise ConfigError(f"{path}.law: expected 'module:Class', got {path_!r}",
                              path=f"{path}.law")
        try:
            cls = load_class(path_)
        except ConfigError as exc:
            raise ConfigError(f"{path}.{exc}", path=f"{path}.law") from None
        if not (isinstance(cls, type) and issubclass(cls, base)):
            raise ConfigError(f"{path}.law: {path_} is not a {base.__name__}",
                              path=f"{path}.law")
        if "type" in value and value["type"] != cls.type_name:
            raise ConfigError(f"{path}.type: {value['type']!r} is not the type of {path_} "
                              f"({cls.type_name!r})", path=f"{path}.type")
        return cls
    name = value.get("type")
    reg = registry()
    if name is None:
        raise ConfigError(
            f"{path}.type: missing; choose one of {', '.join(sorted(reg))}", path=f"{path}.type"
        )
    if not isinstance(name, str) or name not in reg:
        raise ConfigError(
            f"{path}.type: unknown {name!r}{did_you_mean(name, reg)}; choose one of "
            f"{', '.join(sorted(reg))}",
            path=f"{path}.type",
        )
    return reg[name]


def user_frame(exc: BaseException) -> str:
    """``file:line`` of the innermost frame of ``exc``'s traceback outside ehss and Python's
    import machinery (the line of the user's plug-in file that failed), else of the innermost
    frame."""
    import traceback

    pkg = str(Path(__file__).resolve().parents[1])
    frames = traceback.extract_tb(exc.__traceback__)
    mine = [f for f in frames if not f.filename.startswith(pkg)
            and not f.filename.startswith("<frozen") and "importlib" not in f.filename]
    f = (mine or frames or [None])[-1]
    return f"{f.filename}:{f.lineno}" if f is not None else "?"


def load_class(path: str):
    """The object a ``"module:Class"`` import path names (a plug-in's class: importing it
    registers it)."""
    import importlib

    mod, sep, name = path.partition(":") if isinstance(path, str) else ("", "", "")
    if not sep or not mod or not name:
        raise ConfigError(f"law = {path!r}: expected 'module:Class'", path="law")
    try:
        obj = importlib.import_module(mod)
    except SyntaxError as exc:  # the user's file (or one it imports) does not parse
        where = f"{exc.filename}:{exc.lineno}" if exc.filename else mod
        raise ConfigError(f"law = {path!r}: syntax error at {where}: {exc.msg}; fix that "
                          "line of the plug-in file", path="law") from None
    except ImportError as exc:
        if getattr(exc, "name", None) == mod:
            raise ConfigError(f"law = {path!r}: cannot import {mod!r}: {exc} (the module is "
                              "looked up beside the config file, then on the Python path)",
                              path="law") from None
        raise ConfigError(f"law = {path!r}: importing {mod!r} failed at {user_frame(exc)}: "
                          f"{exc}", path="law") from None
    except Exception as exc:  # the user's module raised while it was imported
        raise ConfigError(f"law = {path!r}: importing {mod!r} failed at {user_frame(exc)}: "
                          f"{type(exc).__name__}: {exc}", path="law") from None
    for part in name.split("."):
        obj = getattr(obj, part, None)
        if obj is None:
            raise ConfigError(f"law = {path!r}: {mod} has no {name}", path="law")
    return obj


def _hint_name(hint) -> str:
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        return " or ".join(_hint_name(a) for a in typing.get_args(hint))
    return getattr(hint, "__name__", str(hint))


# ----------------------------------------------------------------------------- JSON Schema
_QUANTITY = r"^\s*[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?\s*\S.*$"


def json_schema(cls, units: dict[str, str] | None = None, path: str = "",
                signal_units=None, *, concrete: bool = False) -> dict:
    """A JSON Schema (draft 2020-12) of the mapping :func:`from_dict` reads into dataclass
    ``cls``: its fields, their types and defaults, ``additionalProperties: false``; a field
    whose dotted path (from ``path``) has an SI unit in ``units`` takes a number in that unit
    or a quantity string (``"3000 psi"``); a polymorphic base (controllers, observers) takes
    one of its registered types. ``signal_units(field, key)`` gives the unit of a signal
    term's key where a signal field's terms have units."""
    import json

    from ehss.signals import _TERM_TYPES

    units = units or {}
    registry = getattr(cls, "registry", None)
    if registry is not None and not concrete:
        options = []
        for name, sub in sorted(registry().items()):
            s = json_schema(sub, units, path, signal_units, concrete=True)
            s["properties"] = {"type": {"const": name}, **s["properties"]}
            s["required"] = ["type"]
            s["title"] = name
            options.append(s)
        plugin = {"type": "object", "title": "plug-in",
                  "description": "a plug-in law named by its import path 'module:Class'",
                  "properties": {"law": {"type": "string", "pattern": r"^[\w.]+:[\w.]+$"},
                                 "type": {"type": "string"}},
                  "required": ["law"]}
        return {"anyOf": [*options, plugin]}
    hints = _hints(cls)
    props: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        if not f.init or f.name.startswith("_"):
            continue
        sub = f"{path}.{f.name}" if path else f.name
        hint = hints.get(f.name)
        if _is_signal(hint):
            term_schemas = []
            for tname, tcls in sorted(_TERM_TYPES.items()):
                tprops: dict[str, Any] = {"type": {"const": tname}}
                for tf in dataclasses.fields(tcls):
                    unit = signal_units(sub, tf.name) if signal_units else None
                    tprops[tf.name] = _leaf(_hints(tcls).get(tf.name), unit)
                term_schemas.append({"type": "object", "title": tname, "properties": tprops,
                                     "required": ["type"], "additionalProperties": False})
            term = {"anyOf": term_schemas}
            props[f.name] = {"anyOf": [term, {"type": "array", "items": term}],
                             "description": "a signal: one term or an array of terms"}
            continue
        dc = _dataclass_in(hint)
        if dc is not None:
            props[f.name] = json_schema(dc, units, sub, signal_units)
            continue
        props[f.name] = _leaf(hint, units.get(sub))
        default = f.default
        if default is not dataclasses.MISSING:
            try:
                json.dumps(default)
            except TypeError:
                pass
            else:
                if default is not None:
                    props[f.name]["default"] = default
    doc = (cls.__doc__ or "").strip().split("\n\n")[0]
    return {"type": "object", "title": cls.__name__, "description": " ".join(doc.split()),
            "properties": props, "additionalProperties": False}


def _leaf(hint, unit: str | None) -> dict:
    """The schema of one scalar field (a number, or a quantity string where it has a unit)."""
    kinds = []
    args = typing.get_args(hint) if typing.get_origin(hint) in (typing.Union,
                                                                 types.UnionType) else (hint,)
    for a in args:
        if a is float:
            kinds.append({"type": "number"})
        elif a is int:
            kinds.append({"type": "integer"})
        elif a is bool:
            kinds.append({"type": "boolean"})
        elif a is str:
            kinds.append({"type": "string"})
        elif typing.get_origin(a) in (tuple, list) or a in (tuple, list):
            kinds.append({"type": "array"})
        elif a is dict or typing.get_origin(a) is dict:
            kinds.append({"type": "object"})
    out: dict[str, Any] = {}
    if unit is not None:
        kinds = [k for k in kinds if k.get("type") != "string"]
        kinds.append({"type": "string", "pattern": _QUANTITY,
                      "description": f"a quantity with a unit compatible with {unit}"})
        out["description"] = f"[{unit}] a number in {unit}, or a string with a unit"
    if len(kinds) == 1:
        out.update(kinds[0] if unit is None else {"anyOf": kinds})
    elif kinds:
        out["anyOf"] = kinds
    return out
