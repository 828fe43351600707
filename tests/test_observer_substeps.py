"""``SimSettings(observer_substeps=N)``: the observer steps N times at T_s/N inside the
sampled controller (issue 28, 2), on the readings and the observer's Q_L of the sample.

Checked against the definition, written out here: one control instant of the real-time
controller (the simulator's compiled :func:`ehss.simulation.kernel.control_sample`) with N
sub-steps leaves the observer exactly where N calls of the observer's own discrete step at
T_s/N (the semi-implicit ESMO) or N forward-Euler steps of its injections and derivative (the
ESO, and the ESMO under 'euler') take it from the same state; N = 1 is the plain step
(the golden cases, all at N = 1, stay bit-identical: tests/test_golden.py).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from numba import njit

import ehss
from ehss import SimSettings
from ehss.core import layout as L
from ehss.observers.base import EST, ObserverContext, Readings
from ehss.observers.esmo import esmo_discrete_step
from ehss.simulation.kernel import observer_derivative, observer_injections

ROWS = list(EST.offsets)


@njit(cache=False)
def _esmo_steps(X, y, P, I, inj, Q, T, n):
    o = ObserverContext(X, Readings(y[0], y[1], y[2]), P, I, inj)
    for _ in range(n):
        esmo_discrete_step(o, Q, T / n)


@njit(cache=False)
def _euler_steps(kind, X, y, P, I, inj, Q, T, n, dX, rows):
    o = ObserverContext(X, Readings(y[0], y[1], y[2]), P, I, inj)
    for _ in range(n):
        observer_injections(kind, o)
        observer_derivative(kind, o, Q, dX)
        for i in rows:
            X[i] += (T / n) * dX[i]


def _controller(n, disc="implicit", observer=None):
    from ehss.realtime import SampledController

    sim = SimSettings(duration=0.01, dt=1e-4, mode="sampled", Ts=1e-3, observer_substeps=n,
                      observer_discretisation=disc)
    sc = ehss.paper_setup("ESMO-OCNCS", sim=sim, feed="observer")
    sc = sc.replace(observer=observer or ehss.ESMO.paper_experiment())
    return SampledController(sc)


@pytest.mark.parametrize("disc,obs", [("implicit", None), ("euler", None), ("euler", "ESO")])
@pytest.mark.parametrize("n", [1, 7])
def test_one_instant_is_n_observer_steps_at_ts_over_n(n, disc, obs):
    c = _controller(n, disc, getattr(ehss, obs)() if obs else None)
    rng = np.random.default_rng(28)
    ts = c.Ts
    for k in range(5):  # a few instants, so that the estimates are off their start
        x1 = 0.01 * np.sin(2 * np.pi * k * ts) + 1e-5 * rng.standard_normal()
        p_L = 2e5 + 1e5 * rng.standard_normal()
        X0 = c.X.copy()
        inj = np.zeros_like(c._inj)
        c.step(k * ts, x1, p_L)
        Q = c._io[L.IO_Q_OBSERVER]
        y = np.array([x1, c._io[L.IO_V_MEASURED], p_L])
        X = X0.copy()
        if disc == "implicit":
            _esmo_steps(X, y, c.P, c.I, inj, Q, ts, n)
        else:
            _euler_steps(int(c.I[ehss.observers.base.COMMON_I.at.kind]), X, y, c.P, c.I, inj,
                         Q, ts, n, np.zeros_like(X), np.array(ROWS))
        np.testing.assert_array_equal(c.X[ROWS], X[ROWS])
        assert np.all(c.X[ROWS] != X0[ROWS]) or k == 0  # the observer moved


@pytest.mark.parametrize("name", ["ESMO-OCNCS", "ESMO-RABC"])
def test_substeps_change_the_loop_and_converge(name):
    """The sub-stepped observer changes the closed loop, and the change from N to 2N sub-steps
    shrinks with N (measured max |dx1| N -> 2N at T_s = 10 us: 5.5e-6, 1.1e-6, 2.9e-7,
    8.1e-8 m for ESMO-OCNCS; 4.0e-7, 9.3e-8, 2.1e-8, 2.0e-8 m for ESMO-RABC: the stiff
    sliding chains make the order irregular, so only the overall decrease is asserted)."""
    runs = {}
    for n in (1, 2, 8, 16):
        sim = SimSettings(duration=0.02, dt=1e-6, mode="sampled", Ts=1e-5, observer_substeps=n,
                          log_rate=None)
        runs[n] = ehss.simulate(ehss.paper_setup(name, sim=sim))
        assert runs[n].status == "ok"
    first = float(np.max(np.abs(runs[1]["x1"] - runs[2]["x1"])))
    last = float(np.max(np.abs(runs[8]["x1"] - runs[16]["x1"])))
    assert first > 1e-7
    assert last < 0.1 * first, (first, last)


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "2", 2_000_000])
def test_substeps_validated(bad):
    with pytest.raises(ehss.ParameterError, match="observer_substeps"):
        SimSettings(mode="sampled", Ts=1e-3, dt=1e-4, observer_substeps=bad)


def test_substeps_refused_in_continuous_mode():
    with pytest.raises(ehss.ParameterError, match="observer_substeps"):
        SimSettings(observer_substeps=2)
    assert SimSettings(observer_substeps=1).observer_substeps == 1
    sim = dataclasses.replace(SimSettings(mode="sampled", Ts=1e-3, dt=1e-4), observer_substeps=3)
    assert ehss.paper_setup("BC", sim=sim).pack()[1][L.I_OBS_SUB] == 3
