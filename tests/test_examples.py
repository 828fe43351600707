"""Every examples/*.toml runs through the command line (at a short duration) and the paper's
ESMO-OCNCS example is the scenario of the reproduction."""

from __future__ import annotations

import json
import re
import tomllib
from pathlib import Path

import pytest

from ehss.cli.config import FIELD_UNITS, load_scenario
from ehss.cli.main import main
from ehss.paper.settings import ReproduceSettings

EXAMPLES = Path(__file__).parents[1] / "examples"
FILES = sorted(EXAMPLES.glob("*.toml"))


def _is_compare(path: Path) -> bool:
    with open(path, "rb") as fh:
        return "controllers" in tomllib.load(fh)


def test_there_are_examples_and_the_readme_lists_them():
    assert len(FILES) >= 3
    readme = (EXAMPLES / "README.md").read_text()
    for path in FILES:
        assert f"`{path.name}`" in readme, path.name


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_example_runs(path, tmp_path, capsys):
    cmd = "compare" if _is_compare(path) else "simulate"
    out = tmp_path / path.stem
    rc = main([cmd, str(path), "--out", str(out), "--duration", "0.2", "-q",
               *(["--no-figures"] if cmd == "compare" else [])])
    assert rc == 0, capsys.readouterr().err
    data = json.loads((out / "metrics.json").read_text())
    entries = data["runs"].values() if cmd == "compare" else [data]
    for e in entries:
        assert e["status"] == "ok" and e["metrics"]["pe"] > 0


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_example_fields_with_units_are_documented(path):
    """Every field that has a unit (:data:`ehss.cli.config.FIELD_UNITS`, signal terms) either
    carries its unit in the value ("1 us") or a comment on its line or the line above."""
    lines = path.read_text().splitlines()
    table = ""
    for i, line in enumerate(lines):
        s = line.strip()
        m = re.match(r"^\[\[?([A-Za-z_0-9.]+)\]\]?", s)
        if m:
            table = m.group(1)
            continue
        m = re.match(r"^([A-Za-z_0-9]+)\s*=\s*(.*)$", s)
        if not m:
            continue
        key, value = m.groups()
        dotted = f"{table}.{key}" if table else key
        signal = dotted in ("reference",) or dotted.startswith("uncertainty.")
        if dotted not in FIELD_UNITS and not signal:
            continue
        prev = lines[i - 1] if i else ""
        has_unit = re.search(r'"[-+0-9.eE]+\s+[A-Za-zµ]', value) is not None
        assert has_unit or "#" in s or "#" in prev, f"{path.name}:{i + 1}: {s}"


def test_the_paper_example_is_the_reproduced_scenario():
    """examples/paper_esmo_ocncs.toml is the ESMO-OCNCS of `ehss reproduce` (default settings)."""
    cfg = load_scenario(EXAMPLES / "paper_esmo_ocncs.toml")
    ours = cfg.scenario.to_dict()
    ref = ReproduceSettings().scenario("ESMO-OCNCS").to_dict()
    assert ours == ref
    assert cfg.window == ReproduceSettings().metric_window()


SCRIPTS = sorted(p for p in EXAMPLES.glob("*.py") if "def main(" in p.read_text())


def test_every_script_example_is_listed_and_runs_headless(tmp_path):
    """Every examples/*.py with a ``main(argv)`` (the tutorials) is listed in the README and
    runs in-process into a temporary folder, leaving no open pyplot figure."""
    import importlib.util

    pytest.importorskip("control")  # the tutorial of ehss.interop.control
    import matplotlib.pyplot as plt

    assert SCRIPTS, "no script example found"
    readme = (EXAMPLES / "README.md").read_text()
    before = plt.get_fignums()
    for path in SCRIPTS:
        assert f"`{path.name}`" in readme, path.name
        spec = importlib.util.spec_from_file_location(f"example_{path.stem}", path)
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        out = tmp_path / path.stem
        assert mod.main([str(out)]) == 0
        assert any(out.glob("*.png")), path.name
    assert plt.get_fignums() == before
