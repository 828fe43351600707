"""The straight-line sin/cos every kernel evaluates its signals with
(``ehss.signals.sincos_cycles``): about 1 ulp against an extended-precision reference, exact at
the quarter turns, periodic in whole cycles to the bit, and the signal terms built on it agree
with their closed forms."""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit

from ehss import Chirp, Sine
from ehss.signals import sincos_cycles


@njit(cache=True)
def _many(u, s, c):
    for i in range(u.size):
        s[i], c[i] = sincos_cycles(u[i])


def _eval(u):
    u = np.asarray(u, dtype=np.float64)
    s = np.empty_like(u)
    c = np.empty_like(u)
    _many(u, s, c)
    return s, c


def _ulps(x, ref):
    """|x - ref| in units of the spacing of float64 at ref (reference in long double)."""
    spacing = np.spacing(np.abs(ref).astype(np.float64))
    return np.abs(x.astype(np.longdouble) - ref) / np.maximum(spacing, 1e-300)


@pytest.mark.skipif(np.finfo(np.longdouble).nmant < 60, reason="needs an 80-bit long double")
def test_within_two_ulp_of_an_extended_precision_reference():
    rng = np.random.default_rng(0)
    u = np.concatenate([rng.uniform(-1.0, 1.0, 100_000), rng.uniform(-1e3, 1e3, 20_000)])
    s, c = _eval(u)
    # reference: reduce exactly in long double (d = r - q/4 in [-1/8, 1/8]), so the reference
    # keeps its ~1e-19 relative accuracy near the zeros too, then rotate by the quarter turns
    r = u.astype(np.longdouble)
    r = r - np.round(r)
    q = np.round(4 * r)
    d = r - q / 4
    two_pi = np.longdouble(2) * np.arccos(np.longdouble(-1))
    sd, cd = np.sin(two_pi * d), np.cos(two_pi * d)
    k = q.astype(int) % 4
    rs = np.choose(k, [sd, cd, -sd, -cd])
    rc = np.choose(k, [cd, -sd, -cd, sd])
    assert _ulps(s, rs).max() <= 2.0
    assert _ulps(c, rc).max() <= 2.0


def test_exact_at_quarter_turns_and_periodic_in_whole_cycles():
    q = np.arange(-16, 17) / 4.0
    s, c = _eval(q)
    k = np.round(q * 4).astype(int) % 4
    assert np.array_equal(s, np.array([0.0, 1.0, 0.0, -1.0])[k])  # -0.0 == 0.0
    assert np.array_equal(c, np.array([1.0, 0.0, -1.0, 0.0])[k])
    # reduction in cycles is exact: u and u + n give the same bits (u on a 2^-20 grid)
    u = np.random.default_rng(1).integers(-2**20, 2**20, 5000) / 2.0**20
    for n in (1.0, 7.0, 1024.0, 2.0**30):
        s0, c0 = _eval(u)
        s1, c1 = _eval(u + n)
        assert np.array_equal(s0, s1) and np.array_equal(c0, c1)


def test_sine_and_chirp_terms_match_their_closed_forms():
    t = np.linspace(0.0, 3.0, 2001)
    sig = Sine(0.01, 1.3, 0.4)
    d = sig.derivatives(t)
    w = 2 * np.pi * 1.3
    ph = w * t + 0.4
    tol = 1e-14  # the reference's own phase rounding, |ph| * eps, at |ph| = 25 rad
    assert np.allclose(d[0], 0.01 * np.sin(ph), rtol=0, atol=0.01 * tol)
    assert np.allclose(d[1], 0.01 * w * np.cos(ph), rtol=0, atol=0.01 * w * tol)
    assert np.allclose(d[2], -0.01 * w**2 * np.sin(ph), rtol=0, atol=0.01 * w**2 * tol)
    assert np.allclose(d[3], -0.01 * w**3 * np.cos(ph), rtol=0, atol=0.01 * w**3 * tol)
    ch = Chirp(2.0, 1.0, 20.0, 2.0, start=0.5)
    tau = t - 0.5
    on = (tau >= 0) & (tau <= 2.0)
    psi = 2 * np.pi * (1.0 * tau + 0.5 * (19.0 / 2.0) * tau**2)
    assert np.allclose(ch(t), np.where(on, 2.0 * np.sin(psi), 0.0), rtol=0, atol=2.0 * 1e-13)


def test_one_pass_for_two_times_equals_two_evaluations():
    """The kernel's eval_signals_pair gives eval_signals' bits at both times, for every kind
    (shared and unshared sines included) on every channel."""
    from ehss import BandLimitedNoise, Constant, Ramp, Step, Uncertainty
    from ehss.core import layout as L
    from ehss.signals import eval_signals, eval_signals_pair

    unc = Uncertainty(delta1=Sine(2.0, 1.0) + Step(0.5, 0.3),
                      delta2=Sine(2e9, 1.0) + BandLimitedNoise(1e8, 50.0, seed=2, components=5),
                      load_force=Ramp(10.0, 0.2) + Constant(3.0), mu=Chirp(1e-3, 1.0, 9.0, 1.0))
    tables = [unc.delta1.table(L.SIG_DELTA1), unc.delta2.table(L.SIG_DELTA2),
              unc.load_force.table(L.SIG_FL), unc.mu.table(L.SIG_MU),
              (Sine(0.01, 1.0) + Sine(1e-4, 3.0, 0.2)).table(L.SIG_REF)]
    S = np.vstack(tables)
    tmp = np.zeros(4)
    for ta in np.linspace(0.0, 2.0, 97):
        tb = ta + 1.3e-3
        a, b, ra, rb = (np.zeros(L.NSV) for _ in range(4))
        eval_signals_pair(S, ta, tb, a, b)
        eval_signals(S, ta, ra, tmp)
        eval_signals(S, tb, rb, tmp)
        assert np.array_equal(a, ra) and np.array_equal(b, rb)
