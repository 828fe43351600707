"""The package's layering: no import cycle between the subpackages of ``ehss``, none between its
modules, and no import against the layer order below.

Every module under src/ehss is parsed with :mod:`ast`; every import counts, at any depth (inside
functions, ``if TYPE_CHECKING:`` blocks, relative ones). A "unit" is a subpackage
(``ehss.simulation``) or a top-level module (``ehss.errors``), except in the packages of
:data:`SPLIT`, whose modules are units of their own; a module may import its own unit freely.
The top-level ``ehss/__init__.py`` (the public re-exports) is exempt.
"""

from __future__ import annotations

import ast
from collections.abc import Mapping, Sequence
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src" / "ehss"

#: The layers, lowest first. A unit may import the units of its own layer and of the layers
#: below it, never one above (and the cycle check forbids two units importing each other).
#: Three placements the code needs: ``core.layout`` (the constants the
#: laws read every block at) sits right above ``plant``, whose files declare the plant's and the
#: bench's blocks; ``metrics`` sits below
#: ``simulation``, because the simulation computes the metrics (simulation/batch.py streams
#: them, Result.metrics() delegates to them) while the metrics import nothing of ehss; and the
#: plug-in API ``plugins`` (built on the controller and observer bases) sits right above them.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("core", "core.jit", "core.units", "core.notice", "core.validate", "_version", "errors",
     "signals", "core.slots", "core.config", "outputs", "core.cache", "constraint"),
    ("plant",),
    ("core.layout",),
    ("observers", "controllers"),
    ("plugins",),
    ("metrics",),
    ("simulation",),
    ("interop",),
    ("reports",),
    ("realtime",),
    ("host",),
    ("paper",),
    ("study",),
    ("cli",),
    ("__main__",),
)

#: Packages whose modules are units of their own: ``ehss.core`` gathers the compiled core's
#: interface, whose ``slots`` the plant's files declare their blocks with and whose ``layout``
#: stands on those blocks (the package's ``__init__`` imports nothing).
SPLIT = frozenset({"core"})

#: Upward imports tolerated for now, (importing module, imported unit) -> why. Each is left out
#: of both checks.
ALLOWED: dict[tuple[str, str], str] = {
    ("ehss.simulation.result", "reports"):
        "Result.plot() looks its kind up in the plot registry ehss.reports.plot_kinds when "
        "it is called, as pandas' DataFrame.plot reaches pandas.plotting: the method lives "
        "with the result users hold, the plot kinds live in reports (which imports "
        "simulation, the real direction), and importing ehss.simulation never imports "
        "matplotlib. This is the registry's one lookup from below; checked below that it "
        "stays a call-time import.",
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
    for pkg in SPLIT & units:
        units |= {f"{pkg}.{p.stem}" for p in (root / pkg).glob("*.py") if p.name != "__init__.py"}
    return units


def unit_of(parts: Sequence[str], units: set[str]) -> str:
    """The unit of the module ``parts`` (``['ehss', 'core', 'slots']`` -> ``'core.slots'``)."""
    if len(parts) > 2 and parts[1] in SPLIT and f"{parts[1]}.{parts[2]}" in units:
        return f"{parts[1]}.{parts[2]}"
    return parts[1]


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
        unit = unit_of(mod.split("."), units)
        for target, line in imported_modules(path, root):
            parts = target.split(".")
            if parts[0] != root.name:
                continue
            dest = unit_of(parts, units) if len(parts) > 1 and parts[1] in units else "<top>"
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


def modules_of(root: Path) -> dict[str, Path]:
    """Dotted name -> file of every module of the package at ``root``."""
    return {module_name(p, root): p for p in sorted(root.rglob("*.py"))}


def module_graph(root: Path) -> dict[str, dict[str, list[int]]]:
    """module -> {imported module of the package: [lines]}, every import at any depth
    (:func:`imported_modules`). ``from P import m`` with ``P.m`` a module is an import of
    ``P.m`` (a subpackage's own ``__init__`` runs first whatever imports it, so an import from
    inside ``P`` of its submodule adds no order); of ``P`` itself when a name imported is not a
    module. The top-level ``__init__.py`` (the public re-exports) is exempt, as above."""
    mods = modules_of(root)
    graph: dict[str, dict[str, list[int]]] = {m: {} for m in mods}
    for mod, path in mods.items():
        if path == root / "__init__.py":
            continue
        names: dict[int, list[str]] = {}
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom):
                names.setdefault(node.lineno, []).extend(a.name for a in node.names)
        for target, line in imported_modules(path, root):
            imported = names.get(line, [])
            subs = [f"{target}.{n}" for n in imported if f"{target}.{n}" in mods]
            whole = [target] if len(subs) < len(imported) or not imported else []
            for dest in subs + whole:
                if dest in mods and dest != mod:
                    graph[mod].setdefault(dest, []).append(line)
    return graph


def strongly_connected(graph: Mapping[str, Mapping[str, object]]) -> list[list[str]]:
    """The strongly connected components of ``graph`` with more than one node (each sorted):
    the import cycles (Tarjan's algorithm)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []

    def visit(u: str) -> None:
        index[u] = low[u] = len(index)
        stack.append(u)
        on_stack.add(u)
        for v in graph.get(u, {}):
            if v not in index:
                visit(v)
                low[u] = min(low[u], low[v])
            elif v in on_stack:
                low[u] = min(low[u], index[v])
        if low[u] == index[u]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == u:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for u in sorted(graph):
        if u not in index:
            visit(u)
    return sorted(out)


def describe(graph: Mapping[str, Mapping[str, list[int]]], comp: Sequence[str]) -> str:
    return "; ".join(f"{u} -> {v} (line {', '.join(map(str, graph[u][v]))})"
                     for u in comp for v in comp if v in graph[u])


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


def test_no_import_cycle_between_modules():
    """Zero cycles among the modules of src/ehss, counting imports inside functions too."""
    graph = module_graph(SRC)
    cycles = strongly_connected(graph)
    assert not cycles, "import cycles between modules:\n" + "\n".join(
        describe(graph, c) for c in cycles)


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
            "    from ehss.paper import scenarios\n"
        ),
        "paper/__init__.py": "",
        "paper/scenarios.py": "import ehss.plant\nfrom ehss import errors, simulate\n",
        "cli/__init__.py": "",
    })
    graph = unit_graph(pkg, allowed={})
    assert find_cycle(graph) == ["paper", "plant", "paper"]
    bad = upward_imports(graph)
    assert len(bad) == 2, bad
    paper = next(i for i, layer in enumerate(LAYERS) if "paper" in layer)
    assert bad[1] == f"plant (layer 1) imports paper (layer {paper}) at ehss.plant:4"
    # 'from ehss import simulate' pulls in the top-level package: above every layer
    assert bad[0] == (f"paper (layer {paper}) imports <top> (layer {len(LAYERS)}) at "
                      "ehss.paper.scenarios:2")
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


def test_module_checker_catches_a_cycle_through_a_function_level_import(tmp_path):
    pkg = _fake_package(tmp_path, {
        "cli/__init__.py": "",
        "cli/main.py": "def run():\n    from ehss.cli import tools\n",
        "cli/tools.py": "from ehss.cli.main import run\n",
        "cli/rt.py": "from ehss.cli import tools\n",
        "plant/__init__.py": "from ehss.plant import model\n",
        "plant/model.py": "from ehss.plant import dynamics\n",  # a submodule: no cycle
        "plant/dynamics.py": "",
    })
    graph = module_graph(pkg)
    assert graph["ehss.cli.main"] == {"ehss.cli.tools": [2]}
    assert graph["ehss.plant.model"] == {"ehss.plant.dynamics": [1]}
    assert strongly_connected(graph) == [["ehss.cli.main", "ehss.cli.tools"]]
