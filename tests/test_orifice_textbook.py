"""The two-chamber plant against the textbook two-chamber model (issue 28, 4): relative
pressure error <= 1e-6 with the default orifice band (1 Pa), on a large-signal run whose land
drops cross zero (valve reversals at full opening: chamber pressures overshoot supply and
fall below tank) and on an end-stop run (the rod driven into its stop: one chamber settles at
supply, the other at tank, every active drop goes to zero).

The textbook model is written out here: every land the pure turbulent orifice
:math:`\\mathrm{sign}(\\Delta p)\\sqrt{|\\Delta p|}` (Merritt, Sect. 5), the chambers' flow
continuity with constant bulk modulus, the rod's force balance with the same spring-damper
stop; both models by scipy's Radau at rtol 1e-12, so the difference is the models'. The
library side is the simulator's own compiled plant derivative
(:func:`ehss.plant.dynamics.plant_deriv`) on the parameters a scenario packs. The plant runs
without cavitation floor here (the textbook has none; the floor is tested in
tests/test_bench_physics.py). The old 1e4 Pa band is 4e-4 off on the end-stop run, so the
test can fail.
"""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit
from scipy.integrate import solve_ivp

import ehss
from ehss.core import layout as L
from ehss.plant import PLANT_P, Plant
from ehss.plant.dynamics import plant_deriv
from ehss.plant.realistic import Fluid, TwoChamberParameters

ROWS = np.array([L.X_X1, L.X_X2, L.X_X3, L.X_P1, L.X_P2])
CASES = {  # voltage u(t) [V], duration [s]
    "large_signal": (lambda t: 10.0 * np.tanh(20.0 * np.sin(2 * np.pi * 5.0 * t)), 0.25),
    "end_stop": (lambda t: 10.0, 0.45),
}


@njit(cache=False)
def _library_rhs(y, u, P, I, X, dX, sv, rows):
    for k in range(5):
        X[rows[k]] = y[k]
    plant_deriv(X, 0.0, u, sv, P, I, dX)
    out = np.empty(5)
    for k in range(5):
        out[k] = dX[rows[k]]
    return out


def _packed(p_tr):
    plant = Plant(model="two_chamber", input="valve", chambers=TwoChamberParameters(
        transition_pressure=p_tr, fluid=Fluid(cavitation=False)))
    return ehss.paper_setup("BC").replace(plant=plant).pack()


def _textbook(P):
    g = {n: P[o] for n, o in zip(PLANT_P.names, PLANT_P.offsets, strict=True)}
    ps, pr, umax, ap, v0, beta = g["ps"], g["pr"], g["umax"], g["ap"], g["v0"], g["beta"]
    K = np.sqrt(2.0) * g["kq"]
    cil, cel, mass, B = g["cil"], g["cel"], g["mass"], g["th2"] * g["mass"]
    xmin, xmax, ks, cs = g["xmin"], g["xmax"], g["kstop"], g["cstop"]

    def root(d):
        return np.sign(d) * np.sqrt(abs(d))

    def rhs(t, y, uf):
        x1, x2, _x3, p1, p2 = y
        u = min(max(uf(t), -umax), umax)
        a_p, a_m = max(u, 0.0), max(-u, 0.0)
        Q1 = K * (a_p * root(ps - p1) - a_m * root(p1 - pr))
        Q2 = K * (a_p * root(p2 - pr) - a_m * root(ps - p2))
        V1, V2 = v0 + ap * x1, v0 - ap * x1
        F = 0.0
        if x1 > xmax:
            F = max(ks * (x1 - xmax) + cs * x2, 0.0)
        elif x1 < xmin:
            F = min(ks * (x1 - xmin) + cs * x2, 0.0)
        dp1 = beta / V1 * (Q1 - ap * x2 - cil * (p1 - p2) - cel * p1)
        dp2 = beta / V2 * (-Q2 + ap * x2 + cil * (p1 - p2) - cel * p2)
        return [x2, (ap * (p1 - p2) - B * x2 - F) / mass, dp1 - dp2, dp1, dp2]

    return rhs, xmax


def _solve(rhs, y0, T):
    t = np.linspace(0.0, T, 1001)
    sol = solve_ivp(rhs, (0.0, T), y0, method="Radau", rtol=1e-12,
                    atol=[1e-14, 1e-12, 1e-5, 1e-5, 1e-5], t_eval=t)
    assert sol.status == 0, sol.message
    return sol.y


def _relative_pressure_error(case, p_tr):
    uf, T = CASES[case]
    P, I, _S, X0 = _packed(p_tr)
    X, dX, sv = X0.copy(), np.zeros_like(X0), np.zeros(L.NSV)
    y0 = X0[ROWS].copy()
    lib = _solve(lambda t, y: _library_rhs(y, uf(t), P, I, X, dX, sv, ROWS), y0, T)
    text_rhs, xmax = _textbook(P)
    ref = _solve(lambda t, y: text_rhs(t, y, uf), y0, T)
    if case == "end_stop":
        assert ref[0].max() > xmax  # the rod reached its stop
    else:  # the land drops crossed zero: above supply and below tank
        ps = P[PLANT_P.offsets[PLANT_P.names.index("ps")]]
        assert ref[3].max() > ps and ref[4].min() < 0.0
    return max(np.max(np.abs(lib[k] - ref[k])) / np.max(np.abs(ref[k])) for k in (3, 4))


@pytest.mark.slow
@pytest.mark.parametrize("case", list(CASES))
def test_two_chamber_plant_is_the_textbook_model_to_1e_6(case):
    assert TwoChamberParameters().transition_pressure == 1.0
    err = _relative_pressure_error(case, 1.0)
    assert err <= 1e-6, err


@pytest.mark.slow
def test_the_old_band_is_off_by_far_more():
    assert _relative_pressure_error("end_stop", 1e4) > 1e-4
