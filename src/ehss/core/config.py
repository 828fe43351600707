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
    :class:`ConfigError` naming ``path.field``."""
    from ehss.signals import as_signal

    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a table/mapping, got {data!r}", path=path)
    hints = _hints(cls)
    names = {f.name for f in dataclasses.fields(cls) if f.init}
    kwargs = {}
    for key, value in data.items():
        if key in ("type", "law") and getattr(cls, "registry", None) is not None:
            continue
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
            continue
        dc = _dataclass_in(hint)
        if dc is not None and isinstance(value, dict):
            kwargs[key] = from_dict(_resolve(dc, value, sub), value, sub)
            continue
        if hint is not None and not _type_ok(value, hint):
            raise ConfigError(
                f"{sub}: expected {_hint_name(hint)}, got {value!r} ({type(value).__name__})",
                path=sub,
            )
        kwargs[key] = tuple(value) if isinstance(value, list) else value
    try:
        return cls(**kwargs)
    except ParameterError as exc:
        field = f"{path}.{exc.field}" if exc.field else path
        raise ConfigError(f"{field}: {exc}", path=field) from None
    except TypeError as exc:  # pragma: no cover - missing required fields
        raise ConfigError(f"{path}: {exc}", path=path) from None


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
