"""One predicate decides "at the barrier" (|z1| >= k_b, k_b > 0): the kernel's post-step
check, the lane kernel's screen, the stiff integrator's barrier event, the start-up refusal,
the metrics and the real-time safety layer all answer with :func:`ehss.constraint.at_barrier`,
and agree at, just below and just above k_b, for either sign of z1."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit

import ehss.constraint as C
from ehss.controllers.base import COMMON_I, COMMON_P
from ehss.core import layout as L
from ehss.errors import ParameterError
from ehss.metrics import bound_violations
from ehss.realtime import safety, tick
from ehss.simulation import kernel, lanes, radau, simulator, step

KB = 1.0e-3
P_KB = COMMON_P.at.count_bound
I_BARRIER = COMMON_I.at.barrier
BELOW = math.nextafter(KB, 0.0)
ABOVE = math.nextafter(KB, 1.0)
#: (z1, at the barrier?)
CASES = [(0.0, False), (BELOW, False), (KB, True), (ABOVE, True), (-BELOW, False), (-KB, True),
         (-ABOVE, True), (5.0 * KB, True)]


def test_one_definition_everywhere():
    """Every compiled caller imports the one compiled predicate (no local copy)."""
    for mod in (step, lanes, radau, safety, tick):
        assert mod.at_barrier is C.at_barrier, mod.__name__
    assert simulator.at_barrier_array is C.at_barrier_array
    # and one post-step check around it (ehss.simulation.step)
    assert kernel.check is step.check and lanes.check is step.check
    assert kernel.state_fault is step.state_fault and radau.state_fault is step.state_fault


@pytest.mark.parametrize(("z1", "want"), CASES)
def test_predicate_values(z1, want):
    assert bool(C.at_barrier(z1, KB)) is want
    assert bool(C.at_barrier_array(z1, KB)) is want
    assert not C.at_barrier(z1, 0.0)  # k_b = 0: no bound


def test_array_form_is_the_scalar_form():
    z = np.array([z for z, _ in CASES])
    assert C.at_barrier_array(z, KB).tolist() == [w for _, w in CASES]
    assert not C.at_barrier_array(z, 0.0).any()


@njit(cache=False)
def _kernel_check(x1, yd, kb, barrier):
    """The post-step check (every loop's) on a state at x1 against y_d = yd."""
    X = np.zeros(L.NX)
    X[L.X_X1] = x1
    sv = np.zeros(L.NSV)
    sv[L.SV_YD] = yd
    P = np.zeros(L.NP)
    P[L.P_X1LIM] = 1.0
    P[L.P_X2LIM] = 1.0
    P[L.P_X3LIM] = 1.0
    P[P_KB] = kb
    Iv = np.zeros(L.NI, dtype=np.int64)
    Iv[I_BARRIER] = barrier
    stats = np.zeros(L.NS)
    status = step.check(X, 0.5, sv, P, Iv, stats, 3)
    return status, stats[L.S_NVIOL]


@pytest.mark.parametrize(("z1", "want"), CASES)
def test_kernel_check_agrees(z1, want):
    status, nviol = _kernel_check(z1, 0.0, KB, 0)  # a counting bound: counted, runs on
    assert status == L.ST_OK and (nviol == 1.0) is want
    status, nviol = _kernel_check(z1, 0.0, KB, 1)  # a barrier law in 'raise' mode: stops
    assert (nviol == 1.0) is want
    assert (status == L.ST_BARRIER) is want


@pytest.mark.parametrize(("z1", "want"), CASES)
def test_metrics_and_safety_agree(z1, want):
    got = bound_violations(np.array([0.0, 1.0]), np.array([0.0, z1]), KB)
    assert (got["samples"] == 1) is want
    sf = safety.Safety(safety.SafetyLimits(kb=KB, on_barrier="record"), 1e-3)
    sf.check_barrier(0, z1)
    assert (sf.barrier_hits == 1) is want


def test_radau_event_uses_it():
    """The stiff integrator's event and its bisection decide inside/outside by the predicate
    (on |z1| from :func:`ehss.simulation.radau.barrier_z1`), not by a gap of their own."""
    assert "at_barrier" in radau.locate_crossing.py_func.__code__.co_names
    assert "at_barrier" in radau.radau_run.py_func.__code__.co_names


def test_barrier_and_counting_bound_are_two_slots():
    """Every controller has the counting bound (COMMON_P.count_bound); the barrier law
    declares the barrier k_b of (33) as a gain of its own; a config's ``kb`` fills both for the
    OCNCS (as the paper's k_b is both) and the counting bound alone for the others."""
    from ehss.controllers.bc import BC
    from ehss.controllers.ocncs import GAINS, OCNCS

    P = np.zeros(L.NP)
    Iv = np.zeros(L.NI, dtype=np.int64)
    OCNCS(kb=2e-3).pack(P, Iv)
    assert P[GAINS.at.kb] == P[P_KB] == 2e-3 and Iv[I_BARRIER] == 1
    P[:] = 0.0
    BC(kb=3e-3).pack(P, Iv)
    assert P[P_KB] == 3e-3 and Iv[I_BARRIER] == 0
    assert "kb" not in BC.params.names
    with pytest.raises(ParameterError, match="kb must be a finite number > 0 m"):
        C.checked_bound(-1.0)
    assert C.bound_of({"controller": {"kb": 1e-3}}) == 1e-3
    assert C.bound_of({"controller": {}}) is None and C.bound_of({}) is None
