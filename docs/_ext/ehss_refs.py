"""Resolve cross-references into ehss by what Python imports, not by how a docstring spells
the path.

A docstring may name an object by the module that defines it (``ehss.simulation.result.Result``)
or by the package that exports it (``ehss.Result``); the reference documents each object once
(``docs/reference/generate.py``). When Sphinx cannot find a ``py`` target that starts with
``ehss``, this extension imports it and links to where that object is documented, or, for an
object of a public module that the reference does not list (a module-level helper), to the
page of its module. A target that does not import stays unresolved, and ``-n -W`` fails the
build: a reference to an ehss name that does not exist is a broken link.
"""

from __future__ import annotations

import importlib
import inspect
import re

from docutils import nodes

_CANON: dict | None = None
_DOCUMENTED_MODULES: set[str] = set()


def _canon():
    global _CANON
    if _CANON is None:
        import generate

        _CANON = generate.canonical()
        _DOCUMENTED_MODULES.update(generate.API_MODULES)
        _DOCUMENTED_MODULES.update(m for _t, m in generate.FORMAT_MODULES)
        _DOCUMENTED_MODULES.update(generate.IMPL_MODULES)
        _DOCUMENTED_MODULES.add("ehss.cli.study")
    return _CANON


def _lookup(target: str):
    """The object dotted ``target`` names, importing modules on the way (None if none)."""
    parts = target.split(".")
    for i in range(len(parts), 0, -1):
        modname = ".".join(parts[:i])
        try:
            obj = importlib.import_module(modname)
        except ImportError:
            continue
        except Exception:  # noqa: BLE001 - an optional toolkit missing
            return None
        for attr in parts[i:]:
            fields = getattr(obj, "__dataclass_fields__", {}) if inspect.isclass(obj) else {}
            if attr in fields:  # a dataclass field: its class documents it ("Parameters")
                return obj
            try:
                obj = getattr(obj, attr)
            except AttributeError:
                return None
        return obj
    return None


def _module_of(target: str, obj) -> str | None:
    if inspect.ismodule(obj):
        return obj.__name__
    mod = getattr(obj, "__module__", None)
    if isinstance(mod, str) and mod.startswith("ehss"):
        return mod
    parts = target.split(".")
    for i in range(len(parts) - 1, 0, -1):
        name = ".".join(parts[:i])
        try:
            importlib.import_module(name)
            return name
        except ImportError:
            continue
    return None


def _candidates(target: str, node) -> list[str]:
    target = target.lstrip("~.")
    out = [target]
    mod = node.get("py:module")
    cls = node.get("py:class")
    if mod and not target.startswith("ehss"):
        if cls:
            out.append(f"{mod}.{cls}.{target}")
        out.append(f"{mod}.{target}")
    if not target.startswith("ehss"):
        out.append(f"ehss.{target}")
    return out


def missing_reference(app, env, node, contnode):
    if node.get("refdomain") != "py":
        return None
    target = node.get("reftarget", "")
    canon = _canon()
    py = env.get_domain("py")
    builder = app.builder
    for cand in _candidates(target, node):
        if not cand.startswith("ehss"):
            continue
        obj = _lookup(cand)
        if obj is None:
            continue
        key = ("module", obj.__name__) if inspect.ismodule(obj) else ("id", id(obj))
        names = [canon.get(key), canon.get(("name", cand))]
        if inspect.ismodule(obj) or key not in canon:
            names.append(_module_of(cand, obj))
        for name in names:
            if not name:
                continue
            for role in ("obj", "mod"):
                ref = py.resolve_xref(env, node.get("refdoc"), builder, role, name,
                                      node, contnode)
                if ref is not None:
                    return ref
        # an object that exists but lives in a module the reference does not document: its
        # source (viewcode) is not a target either, so show it as code, unlinked but checked
        if not inspect.ismodule(obj) or obj.__name__.startswith("ehss"):
            return nodes.literal(target, contnode.astext())
    return None


_LITERAL = re.compile(r"(``.+?``|:math:`[^`]*`|`[^`]*`)")
_BARS = re.compile(r"(?<![\\|\w])\|(?=[^\s|])([^|`\n]*?[^\s\\|])\|(?![\w|])")


def escape_bars(app, what, name, obj, options, lines):
    """``|z_1| < k_b`` in a docstring is an absolute value, never a reStructuredText
    substitution (ehss defines none): escape the bars outside literals, roles and math
    blocks, so that docutils renders them as text."""
    in_math = False
    math_indent = 0
    for i, line in enumerate(lines):
        stripped = line.lstrip()
        indent = len(line) - len(stripped)
        if in_math:
            if stripped and indent <= math_indent:
                in_math = False
            else:
                continue
        if stripped.startswith(".. math::"):
            in_math, math_indent = True, indent
            continue
        if stripped in ("|",) or stripped.startswith(("| ", "+-", "+=")):  # line blocks, grids
            continue
        parts = _LITERAL.split(line)
        for k in range(0, len(parts), 2):
            parts[k] = _BARS.sub(lambda m: "\\|" + m.group(1) + "\\|", parts[k])
        lines[i] = "".join(parts)


def setup(app):
    app.connect("missing-reference", missing_reference, priority=900)
    app.connect("autodoc-process-docstring", escape_bars)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
