"""The post-step check of every loop, written once.

After each step the continuous loop (:func:`ehss.simulation.kernel.run_template`), the lane
kernel (:mod:`ehss.simulation.lanes`, after its vectorised screen of the same predicates) and the
stiff integrator (:mod:`ehss.simulation.radau`) call :func:`check`; the plant-only integration of
a simulated bench (:func:`ehss.simulation.kernel.bench_advance`) calls its first part,
:func:`state_fault`, since a bench reports its plant and leaves the constraint to the target:

1. ``ST_NONFINITE``: a state (of the rows the loop integrates) is NaN or infinite;
2. ``ST_LIMIT``: the plant is past a physical limit (:func:`beyond_limits`);
3. the output constraint: |z_1| >= k_b (:func:`ehss.constraint.at_barrier`) counts a
   violation (``S_NVIOL``, ``S_FIRSTVIOL``) and, for a barrier law in 'raise' mode, ends the run
   with ``ST_BARRIER``; the running max |z_1| (``S_MAXZ1``) is kept.

The stiff integrator watches the constraint as an event between its steps (it locates the
crossing) and so calls :func:`state_fault` and its own event logic, with the same predicate.
"""

from __future__ import annotations

import math

from ehss.constraint import at_barrier
from ehss.controllers.base import COMMON_I, COMMON_P
from ehss.core import layout as L
from ehss.core.jit import inline_law

CI = COMMON_I.at
CP = COMMON_P.at


@inline_law
def beyond_limits(x1, x2, x3, x1lim, x2lim, x3lim):
    """Whether a plant state is past its physical limit (the post-step check's ST_LIMIT).
    ``|`` rather than ``or``: no branches, so the lane kernel's screen vectorises it."""
    return (abs(x1) > x1lim) | (abs(x2) > x2lim) | (abs(x3) > x3lim)


@inline_law
def state_fault(X, n, P):
    """ST_NONFINITE when one of the first ``n`` states of X is not finite, ST_LIMIT when the
    plant is past its limits, else ST_OK."""
    for i in range(n):
        if not math.isfinite(X[i]):
            return L.ST_NONFINITE
    if beyond_limits(X[L.X_X1], X[L.X_X2], X[L.X_X3], P[L.P_X1LIM], P[L.P_X2LIM],
                     P[L.P_X3LIM]):
        return L.ST_LIMIT
    return L.ST_OK


@inline_law
def check(X, t, sv, P, I, stats, nxa):
    """The post-step check (the module docstring) on the first ``nxa`` (active) states at time
    t; returns a status code and updates the violation counters in ``stats``."""
    status = state_fault(X, nxa, P)
    if status != L.ST_OK:
        return status
    z1 = abs(X[L.X_X1] - sv[L.SV_YD])
    if z1 > stats[L.S_MAXZ1]:
        stats[L.S_MAXZ1] = z1
    if at_barrier(z1, P[CP.count_bound]):
        if stats[L.S_NVIOL] == 0.0:
            stats[L.S_FIRSTVIOL] = t
        stats[L.S_NVIOL] += 1.0
        if I[CI.barrier] == 1 and I[CI.on_violation] == 0:
            return L.ST_BARRIER
    return L.ST_OK


__all__ = ["beyond_limits", "check", "state_fault"]
