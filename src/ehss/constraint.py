"""The output constraint |z_1| < k_b of the paper's barrier design (Sect. 3, (31)-(33)): the one
definition of "at the barrier".

The tracking error z_1 = x_1 - y_d is *at the barrier* when |z_1| >= k_b, for a configured bound
k_b > 0 (k_b = 0: no bound). The barrier Lyapunov function (33) is undefined there; for a law
without a barrier it is where a violation of the bound is counted. Every place that asks the
question answers it with :func:`at_barrier`:

* the kernel's post-step check (``ST_BARRIER`` and the violation counters,
  :func:`ehss.simulation.step.check`), the lane kernel's vectorised screen and the stiff
  integrator's barrier event (:mod:`ehss.simulation.radau`), compiled and inlined;
* the start-up refusal of a barrier law
  (:func:`ehss.simulation.simulator.check_initial_constraint`) and the metrics' violation
  counts (:func:`ehss.metrics.bound_violations`), on Python floats or numpy arrays
  (:func:`at_barrier_array`, the same expression: ``abs`` and ``&`` are numpy's element-wise
  operations on arrays);
* the real-time safety layer's ``barrier`` fault (:mod:`ehss.realtime.safety`).

``>=`` and not ``>``: a run that reaches the bound exactly is at the barrier (what the kernel
has always counted). The comparison is taken on |z_1|, so a caller may pass z_1 or |z_1|.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from ehss.core.jit import inline_law
from ehss.errors import ParameterError


def _at_barrier(z1, kb):
    # ``&``, not ``and``: no short-circuit branch (the lane kernel's screen vectorises it) and
    # the element-wise "and" of numpy arrays
    return (kb > 0.0) & (abs(z1) >= kb)


at_barrier = inline_law(_at_barrier)
"""``at_barrier(z1, kb)``: whether |z1| >= kb with a bound configured (kb > 0); compiled,
inlined into the compiled callers (callable from Python too, on floats)."""


def at_barrier_array(z1, kb) -> np.ndarray:
    """:func:`at_barrier` element-wise over an array of z_1 (the same expression; a 0-d array
    for a scalar z_1, which ``if`` reads as a bool), in numpy, compiling nothing."""
    return np.asarray(_at_barrier(np.asarray(z1, dtype=float), kb), dtype=bool)


def checked_bound(value, field: str = "kb") -> float:
    """The bound k_b [m] as a float, finite and > 0: the one validation of a configured bound
    (a controller's ``kb``, the metrics' ``kb``, a stored configuration's). Raises
    :class:`~ehss.errors.ParameterError` naming ``field``."""
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"{field} must be a finite number > 0 m, got {value!r}",
                             field=field, value=value) from exc
    if not (math.isfinite(v) and v > 0.0):
        raise ParameterError(f"{field} must be a finite number > 0 m, got {value!r}",
                             field=field, value=value)
    return v


def bound_of(config) -> float | None:
    """The counting bound of a stored scenario configuration (a result's ``config``, read back
    from JSON): its controller's ``kb``, validated (:func:`checked_bound`), or None when the
    configuration names none. The one place a stored bound is read."""
    ctrl = config.get("controller") if isinstance(config, Mapping) else None
    if not isinstance(ctrl, Mapping) or ctrl.get("kb") is None:
        return None
    return checked_bound(ctrl["kb"], "controller.kb")


__all__ = ["at_barrier", "at_barrier_array", "bound_of", "checked_bound"]
