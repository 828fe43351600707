"""Every layout is read by name: no vector of the compiled core is indexed by a digit, no size
is typed by hand and no enumeration is counted by hand (issue 22, deliverable 3).

The source of src/ehss is scanned with its comments and strings removed (:mod:`tokenize`), so
prose may still say ``io[0..4]``; code may not.
"""

from __future__ import annotations

import io
import re
import tokenize
from pathlib import Path

import numpy as np
import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "ehss"

#: The layout vectors of the compiled core (and of the real-time tick): the loop's I/O block,
#: the memory and stats vectors, the workspace and its rows, the signals, the controller's and
#: observer's terms, the lane buffer, the radau vectors, the real-time readings, truth, safety
#: and tick vectors.
VECTORS = ("io", "mem", "stats", "W", "Wk", "sv", "sv0", "svh", "sv1", "svs", "svc", "aux",
           "inj", "V", "rs", "rstats", "opts", "rd", "truth", "vec", "T", "raw")

INDEX = re.compile(r"\b(?:" + "|".join(VECTORS) + r")\[\s*(?:\w+\s*,\s*)?\d+\s*\]")
#: ``P[o + 5]``: an offset inside a parameter block written by hand
OFFSET = re.compile(r"\bP\[\s*[A-Za-z_]\w*\s*\+\s*\d+\s*\]")
#: ``NM = 17``, ``N_CHANNELS = 5``: a size typed by hand
SIZE = re.compile(r"^\s*N_?[A-Z0-9]+\s*=\s*\d+\s*$", re.MULTILINE)
#: ``A, B, C = range(3)``: an enumeration counted by hand (derive it from its names)
COUNTED = re.compile(r"=\s*range\(\s*\d+\s*\)\s*$", re.MULTILINE)


def code_of(path: Path) -> str:
    """The source of ``path`` with comments and string literals blanked (lines kept)."""
    src = path.read_text(encoding="utf-8")
    lines = [list(line) for line in src.splitlines(keepends=True)]
    prose = {tokenize.COMMENT, tokenize.STRING, getattr(tokenize, "FSTRING_MIDDLE", -1)}
    for tok in tokenize.generate_tokens(io.StringIO(src).readline):
        if tok.type not in prose:
            continue
        (sr, sc), (er, ec) = tok.start, tok.end
        for r in range(sr, er + 1):
            row = lines[r - 1]
            lo = sc if r == sr else 0
            hi = ec if r == er else len(row)
            for c in range(lo, hi):
                if row[c] != "\n":
                    row[c] = " "
    return "".join("".join(line) for line in lines)


def offenders(pattern: re.Pattern) -> list[str]:
    found = []
    for path in sorted(SRC.rglob("*.py")):
        text = code_of(path)
        for m in pattern.finditer(text):
            line = text.count("\n", 0, m.start()) + 1
            found.append(f"{path.relative_to(SRC.parent)}:{line}: {m.group(0).strip()}")
    return found


@pytest.mark.parametrize("pattern", [INDEX, OFFSET, SIZE, COUNTED],
                         ids=["vector[digit]", "P[o + digit]", "N = digit", "= range(digit)"])
def test_no_layout_by_hand(pattern):
    assert offenders(pattern) == []


def test_the_scan_finds_what_it_forbids(tmp_path, monkeypatch):
    """The patterns catch each form (and not the same text in a comment or a string)."""
    bad = tmp_path / "ehss"
    bad.mkdir()
    (bad / "m.py").write_text(
        "io[1] = q\nstats[i, 4] += 1.0\nu = P[o + 5]\nNM = 17\nA, B = range(2)\n"
        "# io[0] in a comment\ns = 'mem[3] in a string'\n", encoding="utf-8")
    monkeypatch.setattr(__import__(__name__), "SRC", bad)
    assert [len(offenders(p)) for p in (INDEX, OFFSET, SIZE, COUNTED)] == [2, 1, 1, 1]


def test_derived_sizes():
    """The sizes are the declarations' lengths."""
    from ehss.core import layout as L
    from ehss.realtime import safety, tick
    from ehss.simulation import lanes

    assert (L.NM, L.NS, L.NIO, L.NRD) == (len(L.MEM), len(L.STATS), len(L.IO), len(L.RD))
    assert safety.NV == len(safety.SAFETY_V) and tick.NT == len(tick.TICK_T)
    assert [getattr(L, "M_" + n.upper()) for n in L.MEM._fields] == list(range(L.NM))
    rows = lanes.ROWS
    sizes = np.diff([*rows, lanes.R_S])
    assert sizes.min() >= 1 and rows.x == 0 and rows.p == lanes.R_P
