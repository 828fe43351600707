"""Observers: the injections of the ESMO (29)/(57), the sign ESMO (8) and the linear ESO, the
ESO's error polynomial, and convergence of every observer to constant lumped uncertainties in
closed loop (the observer only watches: ``use_estimates=False``).

Tolerances of the convergence tests come from runs at dt = 1e-6 s (measured values in the
comments) with a margin of about 3-10x.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ehss.controllers import BC
from ehss.controllers.base import COMMON_I, COMMON_P, FILTER_X, TERMS
from ehss.controllers.pid import STATES as PID_STATES
from ehss.controllers.rabc import STATES as RABC_STATES
from ehss.core import layout as L
from ehss.observers import ESMO, ESO, ESMOSign
from ehss.observers.base import COMMON_I as OBS_I
from ehss.observers.base import EST as EST_BLOCK
from ehss.observers.base import INJ as INJ_BLOCK
from ehss.observers.base import ObserverContext, Readings, observer_deriv
from ehss.plant import Uncertainty
from ehss.signals import Constant
from ehss.simulation import Scenario, SimSettings, simulate
from ehss.simulation.kernel import observer_injections

CI, CPA, TA, OI = COMMON_I.at, COMMON_P.at, TERMS.at, OBS_I.at
EST, INJ, FX = EST_BLOCK.at, INJ_BLOCK.at, FILTER_X.at
PID_S, RABC_S = PID_STATES.at, RABC_STATES.at

DELTA1, DELTA2 = 1.0, 1e8  # constant lumped uncertainties [m/s^2], [Pa/s]


# ----------------------------------------------------------------------------- injections
def _inj(observer, e1, e2, e3, xhat=(0.0, 0.0, 0.0)):
    P, I, _, _ = Scenario(controller=BC(), observer=observer).pack()
    X = np.zeros(L.NX)
    X[EST.x_hat1 : EST.x_hat3 + 1] = xhat
    inj = np.zeros(L.NO)
    y1, y2, y3 = xhat[0] + e1, xhat[1] + e2, xhat[2] + e3
    observer_injections(int(I[OI.kind]), ObserverContext(X, Readings(y1, y2, y3), P, I, inj))
    return inj, (y1 - xhat[0], y2 - xhat[1], y3 - xhat[2])  # the errors as the law sees them


def test_esmo_injections_are_29():
    o = ESMO.paper_simulation()
    for e1, e3 in ((1e-4, 2e3), (-3e-3, -0.01), (0.0, 5e5)):
        inj, (e1, _, e3) = _inj(o, e1, 123.0, e3, xhat=(0.01, 0.02, 1e6))
        v2eq = o.L1 * e1 / (abs(e1) + o.delta1)
        v2 = o.L2 * v2eq / (abs(v2eq) + o.delta2)
        v3 = o.L3 * e3 / (abs(e3) + o.delta3)
        assert inj[INJ.inj1] == pytest.approx(v2eq, rel=1e-12, abs=0)
        assert inj[INJ.inj2] == pytest.approx(v2, rel=1e-12, abs=0)
        assert inj[INJ.inj3] == pytest.approx(v3, rel=1e-12, abs=0)
        assert inj[INJ.inj_rate1] == pytest.approx(o.L4 * v2, rel=1e-12, abs=0)  # L4 L2 sat(v2eq)
        assert inj[INJ.inj_rate2] == pytest.approx(o.L5 * v3, rel=1e-12, abs=0)  # L5 L3 sat(e3)
    # the injections saturate at the gains: |v2| < L2, |v3| < L3
    big, _ = _inj(o, 1.0, 0.0, 1e12)
    assert abs(big[INJ.inj2]) < o.L2 and abs(big[INJ.inj3]) < o.L3


def test_sign_esmo_injections_and_the_printed_signs():
    c, p = ESMOSign(), ESMOSign(signs="paper")
    ic, _ = _inj(c, 1e-5, -2e-4, 3.0)
    ip, _ = _inj(p, 1e-5, -2e-4, 3.0)
    # corrected: + L_i sign(e_i), as the error dynamics (9) require
    assert ic[INJ.inj1] == c.L1 and ic[INJ.inj2] == -c.L2 and ic[INJ.inj3] == c.L3
    # printed (8): - L_i sign(e_i) in the state equations ...
    assert np.array_equal(ip[: INJ.inj3 + 1], -ic[: INJ.inj3 + 1])
    # ... but the estimate rates L4 L2 sign(e2), L5 L3 sign(e3) as printed in both
    assert ic[INJ.inj_rate1] == ip[INJ.inj_rate1] == -c.L4 * c.L2
    assert ic[INJ.inj_rate2] == ip[INJ.inj_rate2] == c.L5 * c.L3
    assert np.array_equal(_inj(c, 0.0, 0.0, 0.0)[0], np.zeros(L.NO))


def _observer_jacobian(P, I):
    """d(observer block)/d(observer block) at x = 0, Q_L = 0 (the error dynamics matrix)."""
    n0, n = EST.x_hat1, 5
    J = np.zeros((n, n))
    h = np.array([1e-6, 1e-4, 1.0, 1e-2, 1e2])
    for j in range(n):
        cols = []
        for s in (1.0, -1.0):
            X = np.zeros(L.NX)
            X[n0 + j] = s * h[j]
            inj = np.zeros(L.NO)
            dX = np.zeros(L.NX)
            o = ObserverContext(X, Readings(0.0, 0.0, 0.0), P, I, inj)
            observer_injections(int(I[OI.kind]), o)
            observer_deriv(o, 0.0, dX)
            cols.append(dX[n0 : n0 + n].copy())
        J[:, j] = (cols[0] - cols[1]) / (2 * h[j])
    return J


def test_eso_is_the_linear_observer_with_bandwidth_gains():
    w, wp = 800.0, 1500.0
    P, I, _, _ = Scenario(controller=BC(), observer=ESO(omega=w, omega_p=wp)).pack()
    th1, th2, th3, th4, _ = P[L.P_M_TH1 : L.P_M_TH5 + 1]
    J = _observer_jacobian(P, I)
    expected = np.array([
        [-3 * w, 1.0, 0.0, 0.0, 0.0],
        [-3 * w**2, -th2, th1, 1.0, 0.0],
        [0.0, -th3, -th4 - 2 * wp, 0.0, 1.0],
        [-(w**3), 0.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, -(wp**2), 0.0, 0.0],
    ])
    assert J == pytest.approx(expected, rel=1e-9, abs=1e-9)
    # without the model coupling the error polynomial is (s + w)^3 (s + wp)^2
    P[L.P_M_TH1 : L.P_M_TH5 + 1] = 0.0
    J0 = _observer_jacobian(P, I)
    assert np.poly(J0) == pytest.approx(np.poly([-w] * 3 + [-wp] * 2), rel=1e-9)
    # with it (Table 1) the ESO is still stable
    assert np.all(np.linalg.eigvals(J).real < 0.0)


# ----------------------------------------------------------------------------- convergence
def _watch(observer, delta1=DELTA1, delta2=DELTA2, duration=0.4, dt=1e-6):
    sc = Scenario(
        controller=BC.paper_simulation(use_estimates=False),
        observer=observer,
        uncertainty=Uncertainty(delta1=Constant(delta1), delta2=Constant(delta2)),
        sim=SimSettings(duration=duration, dt=dt, log_rate=10000.0),
    )
    r = simulate(sc)
    assert r.status == "ok"
    return r, r.t >= 0.3  # the last 0.1 s


# (observer, tol on max|Dh1/D1 - 1|, on |mean(Dh2)/D2 - 1|, on max|Dh2/D2 - 1|, on
# max|x_hat1 - x1| [m]); measured at dt = 1e-6 s: ESMO sim 1.1e-3, 3.0e-3, 3.0e-3, 2e-15;
# ESMO rabc 5.5e-5, 6.5e-3, 0.45 (L5 = 4e9 makes Delta_hat2 chatter around Delta2), 1.6e-9;
# ESMOSign 0, 1e-3, 1e-3, 8.4e-6 (the sign injection L1 = 70 m/s chatters by ~L1 dt);
# ESO 1e-12, 3e-13, 3e-13, 2e-18
CASES = {
    "ESMO-29-simulation": (ESMO.paper_simulation(), 0.01, 0.02, 0.02, 1e-8),
    "ESMO-57-rabc": (ESMO.paper_rabc(), 1e-3, 0.03, 1.0, 1e-8),
    "ESMOSign": (ESMOSign(), 0.01, 0.01, 0.01, 7e-5),
    "ESO": (ESO(), 1e-8, 1e-8, 1e-8, 1e-12),
}


@pytest.mark.parametrize("name", list(CASES))
def test_observer_converges_to_constant_uncertainties(name):
    obs, tol1, tol2_mean, tol2_max, tol_x1 = CASES[name]
    r, w = _watch(obs)
    # the logged truth is the lumped uncertainty relative to the nominal model: here exactly
    # the injected constants (no mismatch)
    assert r["Delta1"][w] == pytest.approx(DELTA1, rel=1e-9)
    assert r["Delta2"][w] == pytest.approx(DELTA2, rel=1e-9)
    d1 = r["Delta_hat1"][w] / DELTA1
    d2 = r["Delta_hat2"][w] / DELTA2
    assert np.max(np.abs(d1 - 1.0)) < tol1
    assert abs(np.mean(d2) - 1.0) < tol2_mean
    assert np.max(np.abs(d2 - 1.0)) < tol2_max
    # the states are estimated too
    assert np.max(np.abs(r["x_hat1"] - r["x1"])[w]) < tol_x1
    # and the estimates started from zero, so this is convergence, not the initial condition
    assert r["Delta_hat1"][0] == 0.0 and r["Delta_hat2"][0] == 0.0


@pytest.mark.parametrize("L4", [400.0, 40.0])
def test_sign_esmo_resolution_is_one_rk4_increment(L4):
    # Delta_hat1 of (8) moves by L4 L2 sign(.) dt/6 per RK4 stage, so in discrete time it can
    # only settle on that lattice: Delta1 = 1.25 is off the lattice for L4 = 400 (quantum
    # 0.333 m/s^2; measured error 0.25) and for L4 = 40 (quantum 0.0333; measured 0.0167)
    obs = ESMOSign(L4=L4)
    quantum = obs.L4 * obs.L2 * 1e-6 / 6.0
    r, w = _watch(obs, delta1=1.25, delta2=1.3e8)
    err = np.abs(r["Delta_hat1"][w] - 1.25)
    assert np.max(err) <= 1.01 * quantum
    assert abs(np.mean(r["Delta_hat2"][w]) / 1.3e8 - 1.0) < 0.15  # measured 0.068, 0.059


def test_esmo_sign_with_printed_signs_does_not_converge():
    # (8) as printed pushes the estimation error away from zero (see ehss.observers.laws)
    r, w = _watch(ESMOSign(signs="paper"))
    assert np.all(np.isfinite(r["Delta_hat1"]))
    assert np.mean(np.abs(r["Delta_hat1"][w] - DELTA1)) > 10.0  # measured ~250
    assert np.max(np.abs(r["x_hat3"] - r["x3"])[w]) > 1e9  # measured 1.9e10 Pa
    # whereas the corrected observer is within 1 % (test above)


def test_observer_only_watches_when_estimates_are_not_used():
    # use_estimates=False: the plant trajectory does not depend on the observer
    base = Scenario(
        controller=BC.paper_simulation(),
        uncertainty=Uncertainty(delta1=Constant(DELTA1), delta2=Constant(DELTA2)),
        sim=SimSettings(duration=0.05, dt=1e-6),
    )
    r0 = simulate(base)
    r1 = simulate(base.replace(observer=ESMO.paper_simulation()))
    for k in ("x1", "x2", "x3", "Q_L"):
        assert np.array_equal(r0[k], r1[k])
    assert not np.array_equal(r0["Delta_hat1"], r1["Delta_hat1"])
    assert math.isfinite(float(r1["Delta_hat2"][-1]))
