"""Packaging metadata a user or an indexer reads: an SPDX license expression (not the
deprecated ``project.license`` table), the LICENSE file it names, and a CITATION.cff that
cites ehss and the paper."""

import re
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_license_is_an_spdx_string_matching_the_license_file():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert project["license"] == "MIT"  # a string: PEP 639, no setuptools deprecation warning
    assert project["license-files"] == ["LICENSE"]
    assert (ROOT / "LICENSE").read_text().startswith("MIT License")
    build = tomllib.loads((ROOT / "pyproject.toml").read_text())["build-system"]
    # setuptools reads license expressions from 77 on
    assert any(re.fullmatch(r"setuptools>=(\d+)", r) and int(r.split(">=")[1]) >= 77
               for r in build["requires"])


def test_citation_cites_the_software_and_the_paper():
    text = (ROOT / "CITATION.cff").read_text()
    assert re.search(r"^cff-version: 1\.2\.0$", text, re.M)
    assert re.search(r"^license: MIT$", text, re.M)
    from ehss import __version__

    assert re.search(rf"^version: {re.escape(__version__)}$", text, re.M)
    assert "preferred-citation:" in text
    assert "Extended Sliding Mode Observer-Based Output Constraint Nonlinear Control" in text


def test_readme_names_the_extras_the_makefile_installs():
    readme = (ROOT / "README.md").read_text()
    make = (ROOT / "Makefile").read_text()
    extra = re.search(r"pip install --quiet -e '\.\[(\w+)\]'", make).group(1)
    assert f"`{extra}` extras" in readme
    assert "test extras" not in readme


def _version(text: str) -> tuple[int, ...]:
    return tuple(int(p) for p in re.match(r"[\d.]+", text).group(0).rstrip(".").split("."))


def test_numba_is_pinned_to_the_range_tested():
    """numba with a lower and an upper bound (ehss builds on private numba names, each behind
    a guard with a fallback: a newer numba than the range is not taken on trust), and the
    installed numba inside it."""
    import numba

    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    spec = next(d for d in deps if re.match(r"numba\b", d))
    m = re.fullmatch(r"numba>=([\d.]+),<([\d.]+)", spec.replace(" ", ""))
    assert m, spec
    low, high = _version(m.group(1)), _version(m.group(2))
    assert low < high
    assert low <= _version(numba.__version__) < high, (numba.__version__, spec)
