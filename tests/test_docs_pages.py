"""The hand-written documentation pages hold: every Python object they name by a Sphinx role
exists, every page is in a toctree, every tutorial has a title and reST cells, and the
measured figures the explanation pages quote are what the code computes.

(Building the site, executing the tutorials and checking its links is ``make docs``.)
"""

from __future__ import annotations

import ast
import importlib
import re
from pathlib import Path

import pytest

import ehss

DOCS = Path(__file__).resolve().parents[1] / "docs"
PAGES = sorted([DOCS / "getting_started.rst", *(DOCS / "explanations").glob("*.rst")])
TUTORIALS = sorted((DOCS / "tutorials").glob("plot_*.py"))
ROLE = re.compile(r":(func|class|meth|attr|mod|data):`~?(ehss[\w.]*)`")


def _resolve(dotted: str):
    """The object named ``dotted`` (a module, or an attribute path inside one)."""
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        for name in parts[i:]:
            obj = getattr(obj, name)
        return obj
    raise ImportError(dotted)


def _roles():
    texts = [p.read_text() for p in PAGES] + [t.read_text() for t in TUTORIALS]
    return sorted({m.group(2) for text in texts for m in ROLE.finditer(text)})


def test_the_pages_name_objects_by_role():
    assert len(_roles()) > 40


@pytest.mark.parametrize("name", _roles())
def test_every_named_object_exists(name):
    pytest.importorskip("control") if name.startswith("ehss.interop") else None
    assert _resolve(name) is not None


def test_every_explanation_page_is_in_the_toctree():
    index = (DOCS / "explanations" / "index.rst").read_text()
    listed = set(re.findall(r"^   (\w+)$", index, flags=re.M))
    pages = {p.stem for p in (DOCS / "explanations").glob("*.rst")} - {"index"}
    assert listed == pages


def test_every_equation_of_the_paper_that_the_code_cites_is_mapped():
    page = (DOCS / "explanations" / "equations.rst").read_text()
    for eq in ("(1)", "(2)", "(3)", "(4)", "(5)", "(8)", "(9)", "(29)", "(31)", "(33)", "(49)",
               "(57)", "(58)", "(59)"):
        assert eq in page, eq


@pytest.mark.parametrize("path", TUTORIALS, ids=lambda p: p.name)
def test_tutorial_is_a_gallery_script(path):
    text = path.read_text()
    doc = ast.get_docstring(ast.parse(text))
    lines = doc.splitlines()
    assert lines[0].strip() and set(lines[1]) == {"="} and len(lines[1]) >= len(lines[0])
    assert text.count("# %%") >= 3
    assert "import ehss" in text


def test_the_gallery_header_has_the_label_the_pages_use():
    assert ".. _tutorials:" in (DOCS / "tutorials" / "GALLERY_HEADER.rst").read_text()


def test_the_readme_links_every_tutorial():
    readme = (DOCS.parent / "README.md").read_text()
    for t in TUTORIALS:
        assert f"docs/tutorials/{t.name}" in readme, t.name


# ------------------------------------------------------------- the figures the pages quote
def _table_cells(page: str) -> dict[str, list[str]]:
    """{first cell: the other cells} of every list-table row of ``page``."""
    rows, cur = {}, None
    for line in (DOCS / "explanations" / page).read_text().splitlines():
        m = re.match(r"^   \* - (.*)$", line)
        if m:
            cur = m.group(1).strip()
            rows[cur] = []
        elif cur is not None and re.match(r"^     - ", line):
            rows[cur].append(line.strip()[2:])
        else:
            cur = None if not line.startswith("     ") else cur
    return rows


def _cell(text: str) -> tuple[float, float | None]:
    """'2.827e-4 (0.128)' -> (2.827e-4, 0.128)."""
    m = re.match(r"^([\d.e+-]+)(?: \(([\d.e+-]+)\))?$", text.strip())
    return float(m.group(1)), (float(m.group(2)) if m.group(2) else None)


def _sig(x: float, n: int) -> float:
    return float(f"{x:.{n - 1}e}")


def test_the_derivative_modes_table_is_what_the_code_computes():
    rows = _table_cells("derivative_modes.rst")
    sim = ehss.SimSettings(duration=5.0, dt=1e-6, log_rate=1000.0)
    for name in ehss.CONTROLLERS:
        pe = ehss.simulate(ehss.paper_setup(name, sim=sim, derivative="simulink")) \
            .metrics(window=(3.0, 5.0))["pe"]
        ratio = pe / ehss.PAPER_TABLES[name]["pe"]
        assert _cell(rows[name][0]) == (_sig(pe, 4), _sig(ratio, 3)), name
    pe = ehss.simulate(ehss.paper_setup("ESMO-OCNCS", sim=sim, derivative="analytic")) \
        .metrics(window=(3.0, 5.0))["pe"]
    assert _cell(rows["ESMO-OCNCS"][3])[0] == _sig(pe, 4)
