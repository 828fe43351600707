"""ehss._jit's faster IR inlining: numba's inliner skips the two redundant deep copies of a
callee IR it has just built. The golden test holds the real kernels bit-identical; here: the
patched path is the one taken (on the audited numba sources only), each inlined call site
gets its own fresh IR, and nested inlines with loops, branches and a callee inlined at several
sites compute what the Python functions compute."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
from numba import njit
from numba.core import inline_closurecall as ic

from ehss import _jit


def _leaf(x, n):
    s = 0.0
    for i in range(n):
        if x > i:
            s += math.sin(x - i)
        else:
            s -= x * i
    return s


leaf = njit(inline="always")(_leaf)


def _middle(x, n):
    return leaf(x, n) + leaf(-x, n + 1)


middle = njit(inline="always")(_middle)


def _outer(x, n):
    a = middle(x, n)
    b = middle(x + 1.0, n)
    return a * b + leaf(a, 2)


def _py_outer(x, n):
    def mid(x, n):
        return _leaf(x, n) + _leaf(-x, n + 1)

    a, b = mid(x, n), mid(x + 1.0, n)
    return a * b + _leaf(a, 2)


@pytest.mark.skipif(not _jit.FAST_INLINING, reason="numba's inliner is not the audited one")
def test_the_patched_inliner_is_taken_and_copies_nothing(monkeypatch):
    assert getattr(ic.InlineWorker.inline_function, "_ehss", False)
    copied, built = [], []
    monkeypatch.setattr(_jit._IdentityCopy, "deepcopy",
                        staticmethod(lambda x, memo=None: copied.append(type(x).__name__) or x))
    run = ic.InlineWorker.run_untyped_passes
    monkeypatch.setattr(ic.InlineWorker, "run_untyped_passes",
                        lambda self, func, enable_ssa=False: built.append(func.__name__)
                        or run(self, func, enable_ssa))
    f = njit(_outer)  # a fresh function, compiled (and so inlined) here
    assert f(2.5, 5) == pytest.approx(_py_outer(2.5, 5), rel=1e-12)
    # every inlined call site built its callee's IR afresh; the copies were identities
    assert built.count("_middle") == 2 and built.count("_leaf") >= 3
    assert copied and set(copied) == {"Block"}
    assert ic.copy is copy  # the module's own copy is back after each inline


def test_nested_inlines_compute_what_python_computes():
    f = njit(_outer)
    xs = np.linspace(-3.0, 3.0, 13)
    for n in (0, 1, 4):
        np.testing.assert_allclose([f(x, n) for x in xs], [_py_outer(x, n) for x in xs],
                                   rtol=1e-12, atol=1e-15)


def test_the_guard_takes_only_the_audited_inliner(monkeypatch):
    class Other:  # another numba's inliner: other sources
        def inline_function(self, caller_ir, block, i, function, arg_typs=None):
            return None

        def inline_ir(self, caller_ir, block, i, callee_ir, callee_freevars, arg_typs=None):
            return None

    assert _jit._inliner_hash(Other) not in _jit._AUDITED_INLINER
    monkeypatch.setenv("EHSS_FAST_INLINE", "0")
    assert _jit._fast_inlining() is False
