"""Servo-valve flow (3) and control-voltage relation (4) as an inverse pair.

With the valve gain :math:`K_q = Q_r/(u_{max}\\sqrt{\\Delta p_r})` (which equals
:math:`C_d w k_{sv}/\\sqrt{\\rho}` of (3) for a spool opening :math:`x_v = k_{sv} u`),

.. math::

    Q_L = Q_r \\frac{u}{u_{max}} \\sqrt{\\frac{p_s - \\mathrm{sign}(u) p_L}{\\Delta p_r}}
    \\qquad (3)

    u = u_{max} \\sqrt{\\frac{\\Delta p_r}{p_s - \\mathrm{sign}(Q_L) p_L}} \\frac{Q_L}{Q_r}
    \\qquad (4)

Both clamp the voltage to :math:`\\pm u_{max}`. Neither returns NaN when the pressure drop across
the metering edge, :math:`p_s - \\mathrm{sign}(u) p_L`, is zero or negative: the flow is then zero
(the edge cannot push oil against a higher load pressure; a check-valve-like choice, stated here
because the square root of (3) is undefined there) and the voltage that would be needed is the
saturated :math:`\\mathrm{sign}(Q_L) u_{max}`.
"""

from __future__ import annotations

import math

import numpy as np

from ehss.core.jit import inline_law, law


@inline_law
def clamp(v, lo, hi):
    if v < lo:
        return lo
    if v > hi:
        return hi
    return v


@inline_law
def _sgn(v):
    if v > 0.0:
        return 1.0
    if v < 0.0:
        return -1.0
    return 0.0


@law
def flow_from_voltage(u, p_L, p_s, Q_r, u_max, dp_r):
    """Load flow Q_L [m^3/s] delivered by the valve at voltage u [V] against p_L [Pa], (3)."""
    uc = clamp(u, -u_max, u_max)
    drop = p_s - _sgn(uc) * p_L
    if drop <= 0.0:
        return 0.0
    return Q_r * (uc / u_max) * math.sqrt(drop / dp_r)


@law
def voltage_from_flow(Q_L, p_L, p_s, Q_r, u_max, dp_r):
    """Control voltage u [V] that demands the load flow Q_L [m^3/s] at p_L [Pa], (4), clamped to
    +-u_max."""
    if Q_L == 0.0:
        return 0.0
    drop = p_s - _sgn(Q_L) * p_L
    if drop <= 0.0:
        return _sgn(Q_L) * u_max
    u = u_max * math.sqrt(dp_r / drop) * Q_L / Q_r
    return clamp(u, -u_max, u_max)


def valve_flow(u, p_L, params):
    """Vectorised (3) for :class:`~ehss.plant.parameters.HydraulicParameters` ``params``."""
    u = np.asarray(u, dtype=float)
    p_L = np.broadcast_to(np.asarray(p_L, dtype=float), u.shape)
    out = np.empty(u.shape)
    for i, (ui, pi) in enumerate(zip(u.ravel(), p_L.ravel(), strict=True)):
        out.flat[i] = flow_from_voltage(ui, pi, params.p_s, params.Q_r, params.u_max, params.dp_r)
    return out if out.ndim else float(out)


def valve_voltage(Q_L, p_L, params):
    """Vectorised (4) for :class:`~ehss.plant.parameters.HydraulicParameters` ``params``."""
    Q = np.asarray(Q_L, dtype=float)
    p_L = np.broadcast_to(np.asarray(p_L, dtype=float), Q.shape)
    out = np.empty(Q.shape)
    for i, (qi, pi) in enumerate(zip(Q.ravel(), p_L.ravel(), strict=True)):
        out.flat[i] = voltage_from_flow(qi, pi, params.p_s, params.Q_r, params.u_max, params.dp_r)
    return out if out.ndim else float(out)
