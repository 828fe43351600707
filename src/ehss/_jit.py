"""The one decorator every compiled law uses, and where compiled code is cached.

Laws are compiled with numba's ``njit(cache=True)`` and without its reference-counting runtime
(``_nrt=False``): they never allocate, and the closed-loop kernel calls them at every RK4 stage
with a dozen array arguments, where the atomic reference counts numba would otherwise emit cost
about ten times the arithmetic (measured: 334 ns against 16 ns per closed-loop evaluation).

Compiled code is cached on disk, so a second process does not compile again. Numba keys its cache
on the defining file only, so a kernel that inlines a law from another file would keep a stale
copy after that file changed. Unless ``NUMBA_CACHE_DIR`` is set, ehss therefore caches under
``$XDG_CACHE_HOME/ehss/numba/<hash of the compiled sources>``: any change to a file holding
compiled code gives a fresh cache, and an unchanged installation reuses its compiled code.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numba
from numba import njit


def _source_hash() -> str:
    root = Path(__file__).resolve().parent
    h = hashlib.sha256(numba.__version__.encode())
    for p in sorted(root.rglob("*.py")):
        text = p.read_bytes()
        # only the files that hold compiled code (or the layout it is compiled against)
        if b"@law" in text or b"@inline_law" in text or b"@njit" in text or p.name == "_layout.py":
            h.update(str(p.relative_to(root)).encode())
            h.update(text)
    return h.hexdigest()[:16]


def _configure_cache() -> None:
    if numba.config.CACHE_DIR:  # the user chose a cache directory
        return
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    target = base / "ehss" / "numba" / _source_hash()
    try:
        target.mkdir(parents=True, exist_ok=True)
    except OSError:  # not writable: keep numba's default (next to the sources)
        return
    numba.config.CACHE_DIR = str(target)


_configure_cache()

law = njit(cache=True, _nrt=False)
"""Decorator for a compiled, non-allocating law."""

inline_law = njit(cache=True, _nrt=False, inline="always")
"""Decorator for a tiny helper that is inlined into its callers at numba IR level."""
