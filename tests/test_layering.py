"""The package's layering: no import cycle between the subpackages of ``ehss`` and no import
against the layer order below.

Every module under src/ehss is parsed with :mod:`ast`; every import counts, at any depth (inside
functions, ``if TYPE_CHECKING:`` blocks, relative ones). A "unit" is a subpackage
(``ehss.simulation``) or a top-level module (``ehss.errors``); a module may import its own unit
freely. The top-level ``ehss/__init__.py`` (the public re-exports) is exempt.
"""

from __future__ import annotations

import ast
from collections.abc import Mapping, Sequence
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "ehss"

#: The layers, lowest first. A unit may import the units of its own layer and of the layers
#: below it, never one above (and the cycle check forbids two units importing each other).
#: This is issue 9's order with three additions the code needs: ``_layout`` (the constants the
#: laws read every block at) sits right above ``plant``, whose files declare the plant's and the
#: bench's blocks; ``metrics`` sits below
#: ``simulation``, because the simulation computes the metrics (simulation/batch.py streams
#: them, Result.metrics() delegates to them) while the metrics import nothing of ehss; and the
#: plug-in API ``plugins`` (built on the controller and observer bases) sits right above them.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("_jit", "_validate", "_version", "errors", "signals", "_slots", "_config", "outputs",
     "_cache", "constraint"),
    ("plant",),
    ("_layout",),
    ("observers", "controllers"),
    ("plugins",),
    ("metrics",),
    ("simulation",),
    ("interop",),
    ("reports",),
    ("realtime",),
    ("studies",),
    ("study",),
    ("cli",),
    ("__main__",),
)

#: Upward imports tolerated for now, (importing module, imported unit) -> why. Each is left out
#: of both checks.
ALLOWED: dict[tuple[str, str], str] = {
    ("ehss.simulation.result", "reports"):
        "Result.plot() is a convenience method that imports ehss.reports.plots when it is "
        "called, as pandas' DataFrame.plot reaches pandas.plotting: the method lives with the "
        "result users hold, the plotting code lives in reports (which imports simulation at "
        "module level, the real direction), and importing ehss.simulation never imports "
        "matplotlib. Checked below: it stays a call-time import.",
}


# ------------------------------------------------------------------------- the checker
def module_name(path: Path, root: Path) -> str:
    """Dotted name of the module at ``path`` in the package whose folder is ``root``."""
    parts = [root.name, *path.relative_to(root).with_suffix("").parts]
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imported_modules(path: Path, root: Path) -> list[tuple[str, int]]:
    """(dotted name, line) of every module the module at ``path`` imports, at any depth:
    ``X`` for ``import X`` and ``from X import a``, but ``<top>.a`` for ``from <top> import a``
    (``a`` may be a unit or a name re-exported by the top-level package)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    name = module_name(path, root)
    package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(a.name, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if mod == root.name:
                out += [(f"{mod}.{a.name}", node.lineno) for a in node.names]
            else:
                out.append((mod, node.lineno))
    return out


def units_of(root: Path) -> set[str]:
    """The subpackages and top-level modules of the package at ``root``."""
    units = {p.name for p in root.iterdir() if p.is_dir() and (p / "__init__.py").is_file()}
    units |= {p.stem for p in root.glob("*.py") if p.name != "__init__.py"}
    return units


def unit_graph(root: Path, allowed: Mapping[tuple[str, str], str] = ALLOWED,
               ) -> dict[str, dict[str, list[str]]]:
    """unit -> {imported unit: ['module:line', ...]} between different units of the package at
    ``root`` (its own ``__init__.py`` exempt, the ``allowed`` imports left out). Importing the
    top-level package itself (``import ehss``, ``from ehss import simulate``) counts as an
    import of the unit ``'<top>'``, which is above every layer."""
    units = units_of(root)
    graph: dict[str, dict[str, list[str]]] = {u: {} for u in units}
    for path in sorted(root.rglob("*.py")):
        if path == root / "__init__.py":
            continue
        mod = module_name(path, root)
        unit = mod.split(".")[1]
        for target, line in imported_modules(path, root):
            parts = target.split(".")
            if parts[0] != root.name:
                continue
            dest = parts[1] if len(parts) > 1 and parts[1] in units else "<top>"
            if dest != unit and (mod, dest) not in allowed:
                graph[unit].setdefault(dest, []).append(f"{mod}:{line}")
    return graph


def find_cycle(graph: Mapping[str, Mapping[str, object]]) -> list[str] | None:
    """One cycle of ``graph`` as [a, b, ..., a], or None."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    stack: list[str] = []

    def visit(u: str) -> list[str] | None:
        state[u] = 1
        stack.append(u)
        for v in sorted(graph.get(u, {})):
            if state.get(v) == 1:
                return stack[stack.index(v):] + [v]
            if v not in state and (found := visit(v)) is not None:
                return found
        stack.pop()
        state[u] = 2
        return None

    for u in sorted(graph):
        if u not in state and (found := visit(u)) is not None:
            return found
    return None


def upward_imports(graph: Mapping[str, Mapping[str, Sequence[str]]],
                   layers: Sequence[Sequence[str]] = LAYERS) -> list[str]:
    """Every import of a unit from a higher layer (or of the top-level package)."""
    rank = {u: i for i, layer in enumerate(layers) for u in layer}
    rank["<top>"] = len(layers)
    bad = []
    for unit, targets in sorted(graph.items()):
        for dest, where in sorted(targets.items()):
            if unit in rank and dest in rank and rank[dest] > rank[unit]:
                bad.append(f"{unit} (layer {rank[unit]}) imports {dest} (layer {rank[dest]}) "
                           f"at {', '.join(where)}")
    return bad


# ------------------------------------------------------------------- the package itself
def test_every_unit_has_a_layer():
    missing = units_of(SRC) - {u for layer in LAYERS for u in layer}
    assert not missing, f"add {sorted(missing)} to LAYERS in {Path(__file__).name}"


def test_no_import_cycle_between_subpackages():
    cycle = find_cycle(unit_graph(SRC))
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_no_upward_import():
    bad = upward_imports(unit_graph(SRC))
    assert not bad, "imports against the layer order:\n" + "\n".join(bad)


# -------------------------------------------------------------- the checker can fail
def _fake_package(root: Path, files: Mapping[str, str]) -> Path:
    pkg = root / "ehss"
    for rel, text in {"__init__.py": "from ehss.cli import main\n", **files}.items():
        path = pkg / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")
    return pkg


def test_checker_catches_a_cycle(tmp_path):
    pkg = _fake_package(tmp_path, {
        "plant/__init__.py": "",
        "plant/model.py": "def f():\n    from ehss.simulation.kernel import step\n",
        "simulation/__init__.py": "from . import kernel\n",
        "simulation/kernel.py": "from ..plant.model import f\nstep = f\n",
        "cli/__init__.py": "main = None\n",
    })
    graph = unit_graph(pkg, allowed={})
    assert graph["plant"] == {"simulation": ["ehss.plant.model:2"]}
    assert graph["simulation"] == {"plant": ["ehss.simulation.kernel:1"]}
    assert find_cycle(graph) == ["plant", "simulation", "plant"]
    # the same import, allowed, breaks the cycle
    assert find_cycle(unit_graph(pkg, allowed={("ehss.plant.model", "simulation"): ""})) is None


def test_checker_catches_an_upward_import(tmp_path):
    pkg = _fake_package(tmp_path, {
        "errors.py": "",
        "plant/__init__.py": (
            "from typing import TYPE_CHECKING\n"
            "from ehss import errors\n"
            "if TYPE_CHECKING:\n"
            "    from ehss.studies import paper\n"
        ),
        "studies/__init__.py": "",
        "studies/paper.py": "import ehss.plant\nfrom ehss import errors, simulate\n",
        "cli/__init__.py": "",
    })
    graph = unit_graph(pkg, allowed={})
    assert find_cycle(graph) == ["plant", "studies", "plant"]
    bad = upward_imports(graph)
    assert len(bad) == 2, bad
    studies = next(i for i, layer in enumerate(LAYERS) if "studies" in layer)
    assert bad[0] == f"plant (layer 1) imports studies (layer {studies}) at ehss.plant:4"
    # 'from ehss import simulate' pulls in the top-level package: above every layer
    assert bad[1] == (f"studies (layer {studies}) imports <top> (layer {len(LAYERS)}) at "
                      "ehss.studies.paper:2")
    assert "errors" not in "".join(bad)  # a lower layer is fine


def test_allowed_upward_imports_are_call_time_only():
    """Each tolerated upward import sits inside a function, never at module level, so importing
    the lower unit does not import the upper one."""
    for (module, unit), _why in ALLOWED.items():
        path = SRC.joinpath(*module.split(".")[1:]).with_suffix(".py")
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in tree.body:  # module level only
            if isinstance(node, ast.ImportFrom) and node.module:
                assert not node.module.startswith(f"ehss.{unit}"), (module, node.lineno)
            if isinstance(node, ast.Import):
                assert not any(a.name.startswith(f"ehss.{unit}") for a in node.names)
