"""Generate the reference pages of the ehss docs from the code (run by ``docs/conf.py`` before
Sphinx reads the sources; the pages go to ``docs/reference/generated/``, which git ignores).

* ``api/``: one page per public module, an autosummary of the names in its ``__all__``; each
  object is documented once, under the first public module that lists it
  (:data:`API_MODULES`), and every other place that exports it links there;
* ``cli.rst``: every ``ehss`` command and option, walked from :func:`ehss.cli.main.build_parser`;
* ``config.rst``: every field the scenario, comparison, ``[rt]`` and study loaders accept, from
  the configuration dataclasses themselves (:func:`config_fields`): type, default, SI unit,
  valid range (found by asking the validators) and meaning (the class's numpydoc
  ``Parameters`` entry or the slot's declaration);
* ``exit_codes.rst``: :data:`ehss.cli.main.EXIT_OK` and its siblings;
* ``formats.rst``: the file formats, from the modules that define them and their registries.

Nothing here is written by hand twice: the meaning of a field is its docstring, its unit
:data:`ehss.cli.config.FIELD_UNITS` or its slot, its range what the validator refuses.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import inspect
import math
import re
import struct
import textwrap
import typing
from pathlib import Path

# -------------------------------------------------------------------------------- the API
#: The public modules, in the order their objects are documented (an object listed by several
#: is documented under the first; the top-level package comes last and links to them all).
API_MODULES = (
    "ehss.simulation", "ehss.plant", "ehss.signals", "ehss.controllers", "ehss.observers",
    "ehss.metrics", "ehss.study", "ehss.plugins", "ehss.errors", "ehss.interop.control",
    "ehss.reports", "ehss.realtime", "ehss.paper.scenarios", "ehss.paper.published",
    "ehss.cli", "ehss.cli.config", "ehss.host", "ehss",
)
TITLES = {
    "ehss": "ehss (the top-level package)",
    "ehss.simulation": "ehss.simulation: scenarios, simulation, results",
    "ehss.plant": "ehss.plant: the actuator model (Table 1, (3)-(5))",
    "ehss.signals": "ehss.signals: references and disturbances",
    "ehss.controllers": "ehss.controllers: BC, OCNCS (31), RABC (57)-(58), PID",
    "ehss.observers": "ehss.observers: ESMO (8), (29), linear ESO",
    "ehss.metrics": "ehss.metrics: the scores of Tables 2-3",
    "ehss.study": "ehss.study: Monte Carlo, Sobol, sweeps, tuning",
    "ehss.plugins": "ehss.plugins: your own controller or observer",
    "ehss.errors": "ehss.errors: the exceptions",
    "ehss.interop.control": "ehss.interop.control: the python-control bridge",
    "ehss.reports": "ehss.reports: figures and tables",
    "ehss.realtime": "ehss.realtime: the real-time loop",
    "ehss.paper.scenarios": "ehss.paper.scenarios: the paper's scenarios",
    "ehss.paper.published": "ehss.paper.published: the published values",
    "ehss.cli": "ehss.cli: the command line entry point",
    "ehss.cli.config": "ehss.cli.config: scenario files",
    "ehss.host": "ehss.host: the bench host in a browser",
}

#: The modules that implement the paper's equations and the loop's machinery, documented with
#: their module-level functions (the compiled laws included), so that the explanation pages'
#: equation numbers link to the function that implements each; an object a public module
#: above already documents is not documented twice (the reference links there).
IMPL_MODULES = (
    "ehss.plant.model", "ehss.plant.dynamics", "ehss.plant.valve", "ehss.plant.realistic",
    "ehss.observers.esmo", "ehss.observers.esmo_sign", "ehss.controllers.bc",
    "ehss.controllers.backstepping", "ehss.controllers.ocncs", "ehss.controllers.rabc",
    "ehss.constraint", "ehss.simulation.family", "ehss.simulation.law_pointer",
    "ehss.simulation.pyengine",
    "ehss.core.units", "ehss.core.notice", "ehss.metrics.display", "ehss.paper.bench_setup",
    "ehss.study.report",
)


def public_names(modname: str) -> list[str]:
    """The public names of module ``modname``: its ``__all__`` or, without one, the classes,
    functions and exceptions defined in it whose names do not start with ``_``."""
    mod = importlib.import_module(modname)
    if hasattr(mod, "__all__"):
        return [n for n in mod.__all__ if n != "__version__"]
    return sorted(n for n, v in vars(mod).items() if not n.startswith("_")
                  and (inspect.isclass(v) or inspect.isfunction(v))
                  and getattr(v, "__module__", None) == modname)


def _value(modname: str, name: str):
    mod = importlib.import_module(modname)
    if hasattr(mod, name):
        return getattr(mod, name)
    return importlib.import_module(f"{modname}.{name}")  # a submodule listed in __all__


def _key(obj):
    return ("module", obj.__name__) if inspect.ismodule(obj) and not _is_data(obj) else (
        "id", id(obj))


def canonical() -> dict:
    """``{object key: documented dotted name}`` of every public object (see the module
    docstring); constants (numbers, strings) are keyed by their dotted name instead."""
    out: dict = {}
    for modname in API_MODULES:
        for name in public_names(modname):
            obj = _value(modname, name)
            if _is_constant(obj):
                out[("name", f"{modname}.{name}")] = f"{modname}.{name}"
                continue
            out.setdefault(_key(obj), f"{modname}.{name}")
    return out


def _is_constant(obj) -> bool:
    return isinstance(obj, int | float | str | bytes | bool | type(None))


def _is_data(obj) -> bool:
    """A constant: not a class, a function or an importable module (the slot offset
    namespaces of :mod:`ehss.core.slots` are modules nothing imports: constants)."""
    import sys

    if inspect.ismodule(obj):
        return sys.modules.get(obj.__name__) is not obj
    if inspect.isfunction(obj) and not obj.__doc__:  # an alias (``law = inline_law``) with a
        return True  # ``#:`` comment where it is bound
    return not (inspect.isclass(obj) or inspect.isroutine(obj) or callable(obj))


def _data_doc(modname: str, name: str) -> str:
    """The ``#:`` comment above ``name``'s assignment in ``modname`` or in the module of its
    package that defines it."""
    import pkgutil

    from sphinx.pycode import ModuleAnalyzer

    mod = importlib.import_module(modname)
    names = [modname]
    if hasattr(mod, "__path__"):
        names += [m.name for m in pkgutil.walk_packages(mod.__path__, modname + ".")]
    else:
        names.append(modname.rpartition(".")[0])
    for m in names:
        try:
            docs = ModuleAnalyzer.for_module(m).find_attr_docs()
        except Exception:  # noqa: BLE001 - a module without source
            continue
        if ("", name) in docs:
            lines = list(docs[("", name)])
            _escape_bars(lines)
            return "\n".join(lines).strip()
    return ""


def _escape_bars(lines: list[str]) -> None:
    """``|z_1|`` is an absolute value, not a substitution (``docs/_ext/ehss_refs.py``)."""
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "_ext"))
    from ehss_refs import escape_bars

    escape_bars(None, "data", "", None, None, lines)


def _data_summary(obj) -> str:
    if isinstance(obj, dict):
        keys = ", ".join(f"``{k}``" for k in list(obj)[:12])
        return f"A mapping of {len(obj)} entries: {keys}{', ...' if len(obj) > 12 else ''}."
    if isinstance(obj, tuple | list | frozenset | set):
        items = ", ".join(f"``{v!r}``" for v in list(obj)[:12])
        return f"{len(obj)} entries: {items}{', ...' if len(obj) > 12 else ''}."
    return f"``{obj!r}``"


def _summary(obj) -> str:
    doc = inspect.getdoc(obj) or ""
    first = doc.strip().split("\n\n")[0].replace("\n", " ").strip()
    return first


def _api_pages(out: Path) -> list[str]:
    api = out / "api"
    api.mkdir(parents=True, exist_ok=True)
    where = canonical()
    pages = []
    for modname in API_MODULES:
        own, elsewhere = [], []
        for name in public_names(modname):
            obj = _value(modname, name)
            full = f"{modname}.{name}"
            doc = where.get(("name", full)) if _is_constant(obj) else where[_key(obj)]
            (own if doc == full else elsewhere).append((name, doc, obj))
        title = TITLES.get(modname, modname)
        lines = [f".. _api-{modname}:", "", title, "=" * len(title), "",
                 f".. automodule:: {modname}", "   :no-members:", "   :no-index:", "",
                 f".. currentmodule:: {modname}", ""]
        code = [(n, d, o) for n, d, o in own if not _is_data(o)]
        data = [(n, d, o) for n, d, o in own if _is_data(o)]
        if code:
            lines += [".. autosummary::", "   :toctree: .", "   :nosignatures:", ""]
            lines += [f"   {name}" for name, _, _ in code]
            lines.append("")
        if data:
            lines += ["Constants", "---------", ""]
            for name, _doc, obj in data:
                lines += [f".. py:data:: {name}", ""]
                text = _data_doc(modname, name) or _data_summary(obj)
                lines += textwrap.indent(text, "   ").split("\n") + [""]
        if elsewhere:
            head = ("Also exported here" if own else "Exported here") + " (documented where " \
                                                                        "they are defined)"
            lines += [head, "-" * len(head), "", ".. list-table::", "   :widths: 30 70", ""]
            for name, doc, _obj in elsewhere:
                lines += [f"   * - :py:obj:`{name} <{doc}>`", f"     - ``{doc}``"]
            lines.append("")
        (api / f"{modname}.rst").write_text("\n".join(lines))
        pages.append(f"api/{modname}")
    impl = _impl_pages(api, where)
    title = "Python API"
    index = [".. _api:", "", title, "=" * len(title), "",
             "Generated from the numpydoc docstrings of the public modules: the names each "
             "lists in ``__all__``. ``import ehss`` gives the names of the top-level package; "
             "the subpackages hold the rest. Units are SI throughout; equation numbers are the "
             "paper's.", "",
             ".. toctree::", "   :maxdepth: 1", ""]
    index += [f"   {p}" for p in pages]
    index += ["", "The modules that implement the paper's equations and the loop's machinery, "
              "with their functions (the compiled laws among them):", "",
              ".. toctree::", "   :maxdepth: 1", ""]
    index += [f"   {p}" for p in impl]
    (out / "api.rst").write_text("\n".join(index) + "\n")
    return pages + impl


def _impl_pages(api: Path, where: dict) -> list[str]:
    """One page per :data:`IMPL_MODULES` entry: the module's docstring and its own documented
    functions and classes (``automodule :members:``), less those a public module documents."""
    pages = []
    for modname in IMPL_MODULES:
        mod = importlib.import_module(modname)
        documented_elsewhere = sorted(
            n for n, v in vars(mod).items()
            if not n.startswith("_") and not _is_constant(v) and _key(v) in where
            and (getattr(v, "__module__", None) == modname or n in getattr(mod, "__all__", ())))
        title = f"{modname} (implementation)"
        lines = [f".. _api-{modname}:", "", title, "=" * len(title), "",
                 f".. automodule:: {modname}", "   :no-members:", ""]
        # each member by its own directive, so that exactly these are documented: the module's
        # documented functions (its compiled laws among them, numba dispatchers that unwrap to
        # their Python function) and classes, in source order, less the public API's
        exported = getattr(mod, "__all__", ())
        for n, v in vars(mod).items():
            if (n.startswith("_") or n in documented_elsewhere or _is_constant(v)
                    or inspect.ismodule(v) or not inspect.getdoc(v)
                    or not (getattr(v, "__module__", None) == modname or n in exported)):
                continue
            if inspect.isclass(v):
                lines += [f".. autoclass:: {modname}.{n}", ""]
            elif inspect.isroutine(v) or inspect.isfunction(inspect.unwrap(v)):
                lines += [f".. autofunction:: {modname}.{n}", ""]
        if documented_elsewhere:
            lines += ["Also defined here (documented in the public API): " + ", ".join(
                f":py:obj:`{n} <{where[_key(getattr(mod, n))]}>`" for n in documented_elsewhere)
                + ".", ""]
        (api / f"impl.{modname}.rst").write_text("\n".join(lines))
        pages.append(f"api/impl.{modname}")
    return pages


# -------------------------------------------------------------------------------- the CLI
def _esc(text: str) -> str:
    return text.replace("*", r"\*").replace("`", r"\`").replace("|", r"\|")


def _subparsers(parser: argparse.ArgumentParser):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            helps = {a.dest: a.help for a in action._choices_actions}
            for name, sub in action.choices.items():
                yield name, sub, helps.get(name)


def cli_commands():
    """``[(command words, parser, one-line help)]`` of every ``ehss`` command, walked from the
    parser the command line runs (:func:`ehss.cli.main.build_parser`)."""
    from ehss.cli.main import build_parser

    root = build_parser()
    out = [(("ehss",), root, None)]

    def walk(words, parser):
        for name, sub, help_ in _subparsers(parser):
            out.append(((*words, name), sub, help_))
            walk((*words, name), sub)

    walk(("ehss",), root)
    return out


def _option_row(action) -> tuple[str, str] | None:
    if isinstance(action, argparse._SubParsersAction) or action.help == argparse.SUPPRESS:
        return None
    if action.option_strings:
        names = ", ".join(action.option_strings)
        if action.nargs != 0:
            names += " " + (action.metavar or action.dest.upper()) if isinstance(
                action.metavar, str | type(None)) else ""
    else:
        names = action.metavar or action.dest
    help_ = action.help or ""
    if "%(" in help_:
        try:
            help_ = help_ % {**vars(action), "prog": ""}
        except (KeyError, TypeError, ValueError):
            pass
    if action.choices is not None and not isinstance(action, argparse._SubParsersAction):
        help_ += f" (choices: {', '.join(map(str, action.choices))})"
    if action.required:
        help_ += " (required)"
    return names, help_


def _cli_page(out: Path) -> None:
    lines = [".. _cli:", "", "Command line", "============", "",
             "Generated from the argparse parsers of ``ehss`` (:func:`ehss.cli.main.build_parser`)"
             ": every command and option as ``ehss COMMAND --help`` prints it. Exit codes: "
             ":ref:`exit-codes`; scenario and study files: :ref:`config`.", ""]
    for words, parser, help_ in cli_commands():
        title = " ".join(words)
        anchor = "cli-" + "-".join(words[1:]) if len(words) > 1 else "cli-ehss"
        lines += [f".. _{anchor}:", "", f"``{title}``", "-" * (len(title) + 4), ""]
        if help_:
            lines += [_esc(help_[0].upper() + help_[1:]) + ".", ""]
        usage = parser.format_usage().strip()
        lines += ["::", "", textwrap.indent(usage, "    "), ""]
        if parser.description:
            lines += [_esc(parser.description), ""]
        rows = [r for r in map(_option_row, parser._actions) if r is not None]
        subs = list(_subparsers(parser))
        if rows:
            lines += [".. list-table::", "   :header-rows: 1", "   :widths: 30 70", "",
                      "   * - argument", "     - meaning"]
            for names, h in rows:
                lines += [f"   * - ``{names}``", f"     - {_esc(h) or '(no help text)'}"]
            lines.append("")
        if subs:
            lines += ["Commands: " + ", ".join(
                f":ref:`{n} <cli-{'-'.join((*words[1:], n))}>`" for n, _, _ in subs) + ".", ""]
        if parser.epilog:
            lines += [_esc(parser.epilog), ""]
    (out / "cli.rst").write_text("\n".join(lines))


# ----------------------------------------------------------------------------- exit codes
#: What each exit code of ``ehss`` means (keyed by the constant's name in ehss.cli.main; a test
#: checks that every ``EXIT_*`` constant is described here).
EXIT_MEANINGS = {
    "EXIT_OK": "success: every run finished and everything was written",
    "EXIT_RUN_FAILED": "a simulation stopped early (diverged, the barrier was reached, a "
                       "limit hit) or ``ehss rt run`` ended in FAULT; everything else, the "
                       "partial result included, is still written",
    "EXIT_USAGE": "a bad command line, configuration or scenario, refused before anything "
                  "runs or is written: one line on stderr naming the offending field, no "
                  "traceback",
    "EXIT_INTERRUPTED": "interrupted by Ctrl-C (SIGINT): the run in progress stops within a "
                        "few ms of work, its partial result is written with status "
                        "'interrupted', the remaining runs are skipped; ``--resume`` "
                        "continues later",
    "EXIT_TERMINATED": "terminated by SIGTERM, as for SIGINT",
    "EXIT_INTERNAL": "an internal error (a bug in ehss or an unforeseen failure): one line on "
                     "stderr naming the exception and the path of a saved report with its "
                     "traceback (``~/.cache/ehss/reports/``, or ``EHSS_REPORT_DIR``), never a "
                     "traceback on the terminal; a folder being written keeps its journal, so "
                     "it is visibly incomplete",
}


def exit_codes() -> dict[str, int]:
    """``{constant name: code}`` of the ``EXIT_*`` constants of :mod:`ehss.cli.main`."""
    m = importlib.import_module("ehss.cli.main")

    return {n: v for n, v in vars(m).items() if n.startswith("EXIT_") and isinstance(v, int)}


def _exit_page(out: Path) -> None:
    lines = [".. _exit-codes:", "", "Exit codes", "==========", "",
             "Every ``ehss`` command returns one of these (the constants of "
             ":mod:`ehss.cli.main`; ``tests/test_exit_codes.py`` checks them for every "
             "command).", "",
             ".. list-table::", "   :header-rows: 1", "   :widths: 10 25 65", "",
             "   * - code", "     - constant", "     - meaning"]
    for name, code in sorted(exit_codes().items(), key=lambda kv: kv[1]):
        lines += [f"   * - {code}", f"     - ``{name}``", f"     - {EXIT_MEANINGS[name]}"]
    (out / "exit_codes.rst").write_text("\n".join(lines) + "\n")


# ------------------------------------------------------------------------- configuration
@dataclasses.dataclass
class Field:
    """One configuration field as documented: where it is, what it takes."""

    file: str  # 'scenario', 'compare', 'study'
    table: str  # dotted table ('' for the top level), e.g. 'plant.params'
    name: str
    type: str
    default: str
    unit: str
    valid: str
    meaning: str

    @property
    def path(self) -> str:
        return f"{self.table}.{self.name}" if self.table else self.name


def _hint_text(hint) -> str:
    origin = typing.get_origin(hint)
    if origin in (typing.Union, __import__("types").UnionType):
        return " or ".join(_hint_text(a) for a in typing.get_args(hint))
    if hint is type(None):
        return "none"
    if dataclasses.is_dataclass(hint):
        return "table"
    if origin in (tuple, list):
        return "array"
    name = getattr(hint, "__name__", str(hint))
    return {"float": "number", "int": "integer", "bool": "boolean", "str": "string",
            "dict": "table", "Signal": "signal terms"}.get(name, name)


def _param_docs(cls) -> dict[str, str]:
    from numpydoc.docscrape import ClassDoc

    out = {}
    for klass in reversed(cls.__mro__):
        if klass is object or not klass.__doc__:
            continue
        try:
            doc = ClassDoc(klass, config={"show_class_members": False})
        except Exception:  # noqa: BLE001 - a docstring numpydoc cannot read documents nothing
            continue
        for sec in ("Parameters", "Attributes"):
            for p in doc[sec]:
                for n in p.name.split(","):
                    out[n.strip()] = " ".join(p.desc).strip()
    return out


def _unit_from(text: str) -> str:
    m = re.search(r"(?:^|\s)\[([^\]]+)\]", text)
    return m.group(1) if m and not re.search(r"\d,|\bt0\b", m.group(1)) else ""


_PROBES = (-1.0, 0.0, 1e-3, 1.0, 1e12)


def _probe(cls, name: str, kwargs: dict, default, make=None) -> str:
    """What the validator of ``cls`` accepts for ``name``, found by asking it (``make``:
    how to build one from ``{name: value}``, default ``cls(**kwargs, name=value)``)."""
    from ehss.errors import ConfigError, ParameterError

    def ok(v):
        try:
            (make or (lambda d: cls(**d)))({**kwargs, name: v})
            return True, ""
        except (ParameterError, ConfigError, ValueError, TypeError) as exc:
            return False, str(exc)

    if default is dataclasses.MISSING:
        default = 1.0
    if isinstance(default, bool):
        return "true or false"
    if isinstance(default, str) or default is None and False:
        good, msg = ok("\x00probe")
        m = re.search(r"one of (.+?)(;|$)", msg)
        if not good and m:
            return "one of " + m.group(1).strip()
        return "any string" if good else "a string (" + msg.split(";")[0] + ")"
    if isinstance(default, int | float) and not isinstance(default, bool):
        probes = dict(zip(_PROBES, (-1, 0, 1, 1, 10**12), strict=True)) if isinstance(
            default, int) else {v: v for v in _PROBES}
        res = {k: ok(v)[0] for k, v in probes.items()}
        if res[-1.0] and res[0.0] and res[1e-3]:
            base = "any number"
        elif not res[-1.0] and res[0.0]:
            base = ">= 0"
        elif not res[-1.0] and not res[0.0] and res[1e-3]:
            base = "> 0"
        else:
            return ""
        for big in (1.0, 1e12):
            if not res[big]:
                msg = ok(probes[big])[1].split(": ", 1)[-1]
                m = re.search(r"(outside \[[^\]]+\]|in \[[^)\]]+[)\]]|at most [^;,]+)", msg)
                bound = m.group(1).replace("outside", "in") if m else None
                base += f", {bound}" if bound else f" ({probes[big]:g} is refused: {msg[:70]})"
                break
        if isinstance(default, int):
            base = "integer " + base
        return base
    return ""


def _fmt_default(value) -> str:
    from ehss.core.config import to_dict

    v = to_dict(value)
    if v is None:
        return "none"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:.6g}" if math.isfinite(v) else repr(v)
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, dict | list):
        return "(table)" if isinstance(v, dict) else "(see the type)"
    return str(v)


def _dataclass_fields(cls, table: str, file: str, units: dict, seen: set) -> list[Field]:
    from ehss.core.config import _dataclass_in, _is_signal

    hints = typing.get_type_hints(cls)
    docs = _param_docs(cls)
    rows: list[Field] = []
    nested = []
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        hint = hints.get(f.name)
        path = f"{table}.{f.name}" if table else f.name
        if f.default is not dataclasses.MISSING:
            default = f.default
        elif f.default_factory is not dataclasses.MISSING:
            default = f.default_factory()
        else:
            default = dataclasses.MISSING
        slot = f.metadata.get("slot")
        meaning = slot.doc if slot is not None and slot.doc else docs.get(f.name, "")
        unit = units.get(path) or (slot.unit if slot is not None else "") or _unit_from(meaning)
        if slot is not None and slot.unit in ("-", "") and not units.get(path):
            unit = slot.unit or "-"
        sub = _dataclass_in(hint)
        if _is_signal(hint):
            typ, valid = "signal terms", "a term table or an array of term tables (Signal terms)"
        elif sub is not None:
            nested.append((sub, path))
            typ, valid = "table", f"[{path}] (below)"
        else:
            typ = _hint_text(hint)
            valid = ""
            choices = re.match(r"\{([^}]+)\}", _param_type(cls, f.name))
            if choices:
                valid = f"one of {choices.group(1)}"
            else:
                try:
                    kwargs = {g.name: 1.0 for g in dataclasses.fields(cls) if g.init
                              and g.default is dataclasses.MISSING
                              and g.default_factory is dataclasses.MISSING}
                    valid = _probe(cls, f.name, kwargs, default)
                except Exception:  # noqa: BLE001 - a class that needs other fields to probe
                    valid = ""
            if not valid:
                m = re.match(r"\{([^}]+)\}", _param_type(cls, f.name))
                valid = f"one of {m.group(1)}" if m else typ
        rows.append(Field(file, table, f.name, typ,
                          "required" if default is dataclasses.MISSING else _fmt_default(default),
                          unit, valid, meaning))
    for sub, path in nested:
        registry = getattr(sub, "registry", None)
        if registry is not None:
            continue  # polymorphic: documented per type by the caller
        key = (sub, path)
        if key in seen:
            continue
        seen.add(key)
        rows += _dataclass_fields(sub, path, file, units, seen)
    return rows


def _param_type(cls, name: str) -> str:
    from numpydoc.docscrape import ClassDoc

    try:
        doc = ClassDoc(cls, config={"show_class_members": False})
    except Exception:  # noqa: BLE001
        return ""
    for p in doc["Parameters"]:
        if name in [n.strip() for n in p.name.split(",")]:
            return p.type
    return ""


def _registered(base) -> dict:
    return dict(sorted(base.registry().items()))


def scenario_tables() -> list[tuple[str, type]]:
    """``[(table, class)]`` of the polymorphic tables (controller, observer) per type."""
    from ehss.controllers import Controller
    from ehss.observers import Observer

    out = []
    for table, base in (("controller", Controller), ("observer", Observer)):
        for name, cls in _registered(base).items():
            out.append((f"{table}:{name}", cls))
    return out


def config_fields() -> list[Field]:
    """Every documented configuration field (what ``config.rst`` lists)."""
    from ehss.cli.config import FIELD_UNITS
    from ehss.realtime.runtime import RtSettings
    from ehss.realtime.safety import SafetyLimits
    from ehss.signals import Term
    from ehss.simulation import Scenario

    rows = _dataclass_fields(Scenario, "", "scenario", FIELD_UNITS, set())
    for table, cls in scenario_tables():
        kind, name = table.split(":")
        units = {k.replace(kind, f"{kind}:{name}", 1): v for k, v in FIELD_UNITS.items()
                 if k.startswith(kind + ".")}
        rows += [r for r in _dataclass_fields(cls, table, "scenario", units, set())]
    from ehss.signals import LEVEL_FIELDS, TERM_UNITS

    for cls in _terms(Term):
        table = f"term:{cls.__name__}"
        units = {f"{table}.{k}": v for k, v in TERM_UNITS.items()}
        units.update({f"{table}.{k}": "channel's" for k in LEVEL_FIELDS if k != "slope"})
        units[f"{table}.slope"] = "channel's/s"
        rows += _dataclass_fields(cls, table, "scenario", units, set())
    rows.append(Field("scenario", "metrics", "window", "array", "the whole run", "s",
                      "[t0, t1] with t0 < t1",
                      "the time window the metrics score (Tables 2-3 score the steady state)"))
    rt_docs = _param_docs(RtSettings)
    scenario = Scenario()
    for f in dataclasses.fields(RtSettings):
        if f.name in RtSettings.FIELDS:
            meaning = rt_docs.get(f.name, "")
            typ = _hint_text(typing.get_type_hints(RtSettings)[f.name])
            valid = _probe(RtSettings, f.name, {}, f.default,
                           lambda d: RtSettings.from_table(d, scenario)) if f.default is not \
                None else ""
            m = re.match(r"\{([^}]+)\}", _param_type(RtSettings, f.name))
            valid = f"one of {m.group(1)}" if m else (valid or typ)
            rows.append(Field("scenario", "rt", f.name, typ, _fmt_default(f.default),
                              _unit_from(meaning), valid, meaning))
    rows += [dataclasses.replace(r, table="rt") for r in _dataclass_fields(
        SafetyLimits, "rt", "scenario", {}, set()) if r.name != "extra"]
    rows += [
        Field("compare", "controllers[]", "label", "string", "the controller's type", "",
              "1 to 64 letters, digits and _ . + -, not starting with '.'",
              "names the run and its output files (runs/LABEL.npz)"),
        Field("compare", "controllers[]", "controller", "table", "required", "",
              "a [controller] table", "the controller of this run"),
        Field("compare", "controllers[]", "observer", "table", "none", "",
              "an [observer] table", "the observer of this run (optional)"),
    ]
    rows += _study_fields()
    return rows


def _terms(base) -> list[type]:
    out = []
    for cls in base.__subclasses__():
        out.append(cls)
        out += _terms(cls)
    return sorted(set(out), key=lambda c: c.__name__)


def _study_fields() -> list[Field]:
    from ehss.cli import study as s
    from ehss.study.spec import Parameter, StudySpec

    spec_docs = _param_docs(StudySpec)
    par_docs = _param_docs(Parameter)
    rows = []
    spec_fields = {f.name: f for f in dataclasses.fields(StudySpec)}
    for key in sorted(s._STUDY_KEYS):
        f = spec_fields.get(key)
        default = "" if f is None else ("required" if f.default is dataclasses.MISSING and
                                        f.default_factory is dataclasses.MISSING
                                        else _fmt_default(f.default if f.default is not
                                                          dataclasses.MISSING
                                                          else f.default_factory()))
        meaning = spec_docs.get(key, STUDY_ONLY.get(key, ""))
        m = re.match(r"\{([^}]+)\}", _param_type(StudySpec, key))
        rows.append(Field("study", "study", key, STUDY_TYPES.get(key, ""), default or
                          STUDY_DEFAULTS.get(key, ""), _unit_from(meaning),
                          f"one of {m.group(1)}" if m else STUDY_TYPES.get(key, ""), meaning))
    par_fields = {f.name: f for f in dataclasses.fields(Parameter)}
    for key in sorted(s._PARAM_KEYS):
        f = par_fields.get(key)
        default = "" if f is None else ("required" if f.default is dataclasses.MISSING and
                                        f.default_factory is dataclasses.MISSING
                                        else _fmt_default(f.default if f.default is not
                                                          dataclasses.MISSING
                                                          else f.default_factory()))
        meaning = par_docs.get(key, "")
        typ = _param_type(Parameter, key)
        rows.append(Field("study", "study.parameters[]", key, typ, default,
                          _unit_from(meaning), typ, meaning))
    return rows


#: The study-file keys that are not fields of :class:`ehss.study.spec.StudySpec` (they are
#: read by :func:`ehss.cli.study.load_study_config` into it).
STUDY_ONLY = {
    "scenario": "the scenario file the study varies, relative to the study file: a compare "
                "file ([[controllers]]) or a simulate file",
    "controllers": "labels of the scenario file's controllers to run (default: all of them)",
    "sim": "overrides of the scenario's [sim] table (e.g. duration = \"1 s\")",
    "metrics": "window = [t0, t1] [s] scored (default: the scenario's [metrics] window)",
    "parameters": "the varied parameters, one [[study.parameters]] table each",
}
STUDY_TYPES = {"kind": "string", "scenario": "string", "controllers": "array of strings",
               "n": "integer", "seed": "integer", "chunk_draws": "integer", "worst": "integer",
               "worst_metric": "string", "heatmap": "array of 2 strings",
               "morris_levels": "integer", "sim": "table", "metrics": "table",
               "parameters": "array of tables", "tune": "table", "name": "string"}
STUDY_DEFAULTS = {"scenario": "required", "controllers": "all", "sim": "(none)",
                  "metrics": "the scenario's", "parameters": "(none)"}


def _rst_cell(text: str) -> str:
    return (text or "").replace("\n", " ").replace("|", r"\|") or " "


def _table(rows: list[Field]) -> list[str]:
    out = [".. list-table::", "   :header-rows: 1", "   :widths: 16 10 12 9 18 35", "",
           "   * - field", "     - type", "     - default", "     - unit", "     - valid",
           "     - meaning"]
    for r in rows:
        out += [f"   * - ``{r.name}``", f"     - {_rst_cell(r.type)}",
                f"     - {_rst_cell(r.default)}", f"     - {_rst_cell(r.unit)}",
                f"     - {_rst_cell(r.valid)}", f"     - {_rst_cell(r.meaning)}"]
    return out + [""]


def _config_page(out: Path) -> None:
    rows = config_fields()
    lines = [".. _config:", "", "Configuration files (TOML)", "==========================", "",
             "Generated from the configuration classes the loaders build "
             "(:func:`ehss.cli.config.load_scenario`, :func:`ehss.cli.config.load_compare`, "
             ":func:`ehss.cli.study.load_study_config`): every field they accept, with its "
             "default, SI unit, the values its validator accepts and its meaning. A number is "
             "taken in the field's SI unit; a field with a unit also takes a quantity string "
             "(``dt = \"1 us\"``, ``p_s = \"8 MPa\"``). An unknown field, a wrong type or a "
             "value outside the valid range stops ``ehss`` with one line naming the dotted "
             "field (exit code 2). ``tests/test_docs_config.py`` checks that this page lists "
             "exactly the fields the loaders accept.", ""]
    groups: dict[tuple[str, str], list[Field]] = {}
    for r in rows:
        groups.setdefault((r.file, r.table), []).append(r)
    heads = {"scenario": "Scenario files (``ehss simulate``, ``ehss compare``)",
             "compare": "Comparison files (``ehss compare``)",
             "study": "Study files (``ehss study``)"}
    done = set()
    for (file, table), rs in groups.items():
        if file not in done:
            done.add(file)
            lines += [heads[file], "-" * len(heads[file]), ""]
            if file == "compare":
                lines += ["A comparison file is a scenario file without ``[controller]`` and "
                          "``[observer]``; it has a ``[[controllers]]`` array instead, each "
                          "entry with:", ""]
            if file == "study":
                lines += [".. automodule:: ehss.cli.study", "   :no-members:", "   :no-index:",
                          ""]
        if table.startswith(("controller:", "observer:")):
            kind, name = table.split(":")
            title = f"[{kind}] type = \"{name}\""
        elif table.startswith("term:"):
            title = f"signal term type = \"{table[5:]}\""
        elif table:
            title = f"[{table}]" if not table.endswith("[]") else f"[[{table[:-2]}]]"
        else:
            title = "top level"
        lines += [f".. _config-{re.sub(r'[^a-z0-9]+', '-', (file + ' ' + table).lower())}:",
                  "", title, "~" * len(title), ""]
        lines += _table(rs)
    (out / "config.rst").write_text("\n".join(lines))


# -------------------------------------------------------------------------------- formats
FORMAT_MODULES = (
    ("Result files (``ehss simulate --format``, :meth:`ehss.Result.save`)",
     "ehss.simulation.result_io"),
    ("Output folders and ``manifest.json``", "ehss.outputs"),
    ("Batch and study tables (Parquet)", "ehss.simulation.batch_store"),
    ("The bench datagram (UDP)", "ehss.realtime.protocol"),
    ("The real-time log", "ehss.realtime.tick"),
)


def _formats_page(out: Path) -> None:
    from ehss.metrics import METRIC_UNITS
    from ehss.realtime import protocol as pr
    from ehss.simulation import result_io
    from ehss.simulation.batch_store import METRIC_COLUMNS

    lines = [".. _formats:", "", "File formats", "============", "",
             "What ehss writes, from the modules that define each format (their docstrings "
             "and declarations).", ""]
    for title, modname in FORMAT_MODULES:
        lines += [title, "-" * len(title), "", f".. automodule:: {modname}",
                  "   :no-members:", "   :no-index:", ""]
        if modname.endswith("result_io"):
            lines += ["The registered formats (:data:`ehss.simulation.result_io.FORMATS` "
                      "are the file formats):", "", ".. list-table::", "   :header-rows: 1",
                      "", "   * - name", "     - file suffix", "     - needs"]
            for name, e in result_io._REGISTRY.items():
                lines += [f"   * - ``{name}``", f"     - {e.suffix or '(a frame)'}",
                          f"     - {e.needs or '(nothing optional)'}"]
            lines.append("")
        if modname.endswith("batch_store"):
            from ehss.simulation.batch_store import _METRIC_COLUMN_UNITS

            lines += ["The columns of the metrics table "
                      "(:data:`ehss.simulation.batch_store.METRIC_COLUMNS`):", "",
                      ".. list-table::", "   :header-rows: 1", "",
                      "   * - column", "     - unit"]
            for c in METRIC_COLUMNS:
                u = _METRIC_COLUMN_UNITS.get(c, METRIC_UNITS.get(c, ""))
                lines += [f"   * - ``{c}``", f"     - {u or ' '}"]
            lines.append("")
        if modname.endswith("protocol"):
            sizes = []
            for name in ("REQUEST", "REPLY"):
                st = getattr(pr, name, None)
                if isinstance(st, struct.Struct):
                    sizes.append(f"``{name}`` is ``struct.Struct({st.format!r})``, "
                                 f"{st.size} bytes")
            if sizes:
                lines += ["Declared in the code: " + "; ".join(sizes) + ".", ""]
    (out / "formats.rst").write_text("\n".join(lines))


def _stub_names() -> set[str]:
    """The file names of the stubs autosummary writes for the API pages (objects documented
    where they are listed, and their members' pages are not separate)."""
    where = canonical()
    out = set()
    for modname in API_MODULES:
        for name in public_names(modname):
            obj = _value(modname, name)
            full = f"{modname}.{name}"
            if not _is_data(obj) and where.get(_key(obj)) == full:
                out.add(f"{full}.rst")
    return out


# ----------------------------------------------------------------------------------- all
def write_all(out: Path) -> None:
    """Write every generated page into ``out`` (only files whose text changed are rewritten,
    so Sphinx re-reads only what changed)."""
    import tempfile

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        t = Path(tmp)
        _api_pages(t)
        _cli_page(t)
        _exit_page(t)
        _config_page(t)
        _formats_page(t)
        # autosummary's stubs of names no longer listed (or now documented as constants)
        keep = {f.name for f in (t / "api").glob("*.rst")} | _stub_names()
        for f in (out / "api").glob("*.rst"):
            if f.name not in keep:
                f.unlink()
        for f in t.rglob("*.rst"):
            dest = out / f.relative_to(t)
            dest.parent.mkdir(parents=True, exist_ok=True)
            text = f.read_text()
            if not dest.exists() or dest.read_text() != text:
                dest.write_text(text)


if __name__ == "__main__":
    write_all(Path(__file__).parent / "generated")
