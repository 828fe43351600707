"""The package installs from a wheel: built from this checkout (no build isolation, no
network), checked by twine, installed into a fresh virtual environment (its dependencies are
the ones already installed here, reached through a .pth file: nothing is downloaded), where
``ehss --version``, ``python -m ehss --help`` and ``ehss simulate`` on an example run from the
installed files, package data included. Also: the extras are consistent (one specifier per
dependency everywhere, ``all`` the union of the user-facing extras)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import sysconfig
import tomllib
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
USER_EXTRAS = ("control", "frames", "study", "dask", "host")


def _name(spec: str) -> str:
    return re.match(r"[A-Za-z0-9_.-]+", spec).group(0).lower().replace("_", "-")


def test_one_specifier_per_dependency_across_the_extras():
    seen: dict[str, set[str]] = {}
    for spec in PROJECT["dependencies"] + [s for v in PROJECT["optional-dependencies"].values()
                                           for s in v]:
        seen.setdefault(_name(spec), set()).add(spec.replace(" ", ""))
    assert {n: s for n, s in seen.items() if len(s) > 1} == {}
    assert seen["pandas"] == {"pandas>=3"}


def test_the_extras_a_user_installs():
    extras = PROJECT["optional-dependencies"]
    assert set(USER_EXTRAS) | {"all", "dev", "test"} <= set(extras)
    union = {s for e in USER_EXTRAS for s in extras[e]}
    assert set(extras["all"]) == union
    # the test and dev extras hold what the suite needs (every user-facing extra but host for
    # test, whose tests skip without it; dev all of them)
    assert union <= set(extras["dev"])
    deps = {_name(d): d for d in PROJECT["dependencies"]}
    assert re.fullmatch(r"numba>=[\d.]+,<[\d.]+", deps["numba"])
    assert re.fullmatch(r"llvmlite>=[\d.]+,<[\d.]+", deps["llvmlite"])
    assert "pint" in deps


def _run(cmd, **kw):
    p = subprocess.run(cmd, capture_output=True, text=True, check=False, timeout=300, **kw)
    assert p.returncode == 0, (cmd, p.stdout[-2000:], p.stderr[-4000:])
    return p


@pytest.mark.slow
def test_the_wheel_installs_and_runs_in_a_fresh_venv(tmp_path):
    pytest.importorskip("setuptools", minversion="77")
    dist = tmp_path / "dist"
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
          "--no-index", "-q", "-w", str(dist), str(ROOT)], cwd=tmp_path)
    wheel = next(dist.glob("ehss-*.whl"))
    names = set(zipfile.ZipFile(wheel).namelist())
    for data in ("ehss/py.typed", "ehss/host/static/index.html", "ehss/host/static/host.js",
                 "ehss/host/static/uPlot.iife.min.js"):
        assert data in names, data
    assert not any("tests/" in n or n.startswith("examples/") for n in names)
    try:
        import twine  # noqa: F401
    except ImportError:
        pass
    else:
        _run([sys.executable, "-m", "twine", "check", "--strict", str(wheel)])

    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)])
    py = venv / "bin" / "python"
    purelib = Path(_run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()"
                                        "['purelib'])"]).stdout.strip())
    # the dependencies installed here, behind the fresh venv's own site-packages (a path in a
    # .pth is appended to sys.path; the .pth files of that folder, such as this checkout's
    # editable install, are not read)
    here = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}
    (purelib / "zz_deps.pth").write_text("\n".join(sorted(here)) + "\n")
    _run([sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps",
          "--no-index", "-q", str(wheel)])

    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba"),
           "XDG_CACHE_HOME": str(tmp_path / "cache")}
    env.pop("PYTHONPATH", None)
    where = _run([str(py), "-c", "import ehss; print(ehss.__file__, ehss.__version__)"],
                 env=env, cwd=tmp_path).stdout
    assert where.startswith(str(purelib / "ehss")), where
    from ehss import __version__

    got = _run([str(venv / "bin" / "ehss"), "--version"], env=env, cwd=tmp_path).stdout
    assert got.strip() == f"ehss {__version__}"
    helptext = _run([str(py), "-m", "ehss", "--help"], env=env, cwd=tmp_path).stdout
    assert "simulate" in helptext and "usage: ehss" in helptext
    out = tmp_path / "out"
    p = _run([str(venv / "bin" / "ehss"), "simulate", str(ROOT / "examples" /
              "paper_esmo_ocncs.toml"), "--duration", "0.002", "--no-figures",
              "--out", str(out), "--json"], env=env, cwd=tmp_path)
    assert '"ESMO-OCNCS"' in p.stdout or "ESMO-OCNCS" in p.stdout
    assert (out / "metrics.json").is_file() and (out / "manifest.json").is_file()
