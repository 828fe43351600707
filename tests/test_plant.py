"""The plant: Table 1 parameters and the derived constants of (5), the valve pair (3)-(4), the
linearised load-pressure model (5) and the lumped uncertainties logged as the truth.

Analytic results first (Table 1 arithmetic, the characteristic polynomial of the linearised (5)),
then properties of the valve pair over grids, then packing of the true/nominal model.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from ehss.core import layout as L
from ehss.plant import HydraulicParameters, Mismatch, Plant, Uncertainty
from ehss.plant.dynamics import lumped_uncertainty, plant_deriv
from ehss.plant.valve import flow_from_voltage, valve_flow, valve_voltage, voltage_from_flow
from ehss.signals import Constant
from ehss.simulation import Scenario

# Table 1, typed in again here so that the package's defaults are checked, not reused
A_P = 1.88e-3  # m^2
MASS = 500.0  # kg
B_P = 7500.0  # N s/m
C_IL = 6.9e-13  # m^3/(s Pa)
V_T = 0.38e-3  # m^3
BETA_E = 6.9e8  # Pa
P_S = 8e6  # Pa
U_MAX = 10.0  # V
DP_R = 21e6  # Pa
Q_R = 30.0 / 1000.0 / 60.0  # 30 L/min in m^3/s

TH1 = A_P / MASS
TH2 = B_P / MASS
TH3 = 4.0 * A_P * BETA_E / V_T
TH4 = 4.0 * C_IL * BETA_E / V_T
TH5 = 4.0 * BETA_E / V_T

HP = HydraulicParameters()


# ----------------------------------------------------------------------------- Table 1, (5)
def test_table1_defaults():
    assert (HP.A_p, HP.m, HP.B_p, HP.C_il, HP.V_t, HP.beta_e) == (
        A_P, MASS, B_P, C_IL, V_T, BETA_E,
    )
    assert (HP.p_s, HP.u_max, HP.dp_r) == (P_S, U_MAX, DP_R)
    assert HP.Q_r == pytest.approx(Q_R, rel=1e-15)
    assert HydraulicParameters.table1() == HP


def test_thetas_of_table1():
    # hand arithmetic: theta1 = 1.88e-3/500, theta2 = 7500/500, ...
    assert HP.theta1 == pytest.approx(3.76e-6, rel=1e-14)
    assert HP.theta2 == pytest.approx(15.0, rel=1e-14)
    assert HP.theta3 == pytest.approx(1.3654736842105263e10, rel=1e-12)
    assert HP.theta4 == pytest.approx(5.011578947368421, rel=1e-12)
    assert HP.theta5 == pytest.approx(7.263157894736842e12, rel=1e-12)
    assert HP.thetas == pytest.approx((TH1, TH2, TH3, TH4, TH5), rel=1e-14)
    # theta3 = A_p theta5: the same physics, not two drifting constants
    assert HP.theta3 == pytest.approx(HP.A_p * HP.theta5, rel=1e-14)


def test_natural_frequency():
    w = math.sqrt(TH1 * TH3)
    assert HP.natural_frequency == pytest.approx(w, rel=1e-14)
    assert HP.natural_frequency == pytest.approx(
        math.sqrt(4.0 * BETA_E * A_P**2 / (V_T * MASS)), rel=1e-14
    )
    assert HP.natural_frequency == pytest.approx(226.587, abs=1e-3)


def test_derived_constants_follow_the_parameters():
    # computed properties, never a stored copy: replacing a parameter changes them
    p = dataclasses.replace(HP, m=250.0, V_t=0.19e-3)
    assert p.theta1 == pytest.approx(2.0 * TH1, rel=1e-14)
    assert p.theta2 == pytest.approx(2.0 * TH2, rel=1e-14)
    assert p.theta5 == pytest.approx(2.0 * TH5, rel=1e-14)
    assert p.natural_frequency == pytest.approx(2.0 * HP.natural_frequency, rel=1e-14)
    s = HP.scaled(beta_e=0.8, B_p=1.2)
    assert s.theta3 == pytest.approx(0.8 * TH3, rel=1e-14)
    assert s.theta2 == pytest.approx(1.2 * TH2, rel=1e-14)
    assert s.theta1 == pytest.approx(TH1, rel=1e-14)


def test_valve_gain_equals_rated_flow_relation():
    # (4) at the rated point: u = u_max, drop = dp_r gives Q_r
    assert HP.valve_gain * U_MAX * math.sqrt(DP_R) == pytest.approx(Q_R, rel=1e-14)


# ----------------------------------------------------------------------------- valve (3)-(4)
def _flow(u, p_L):
    return flow_from_voltage(u, p_L, P_S, Q_R, U_MAX, DP_R)


def _volt(Q, p_L):
    return voltage_from_flow(Q, p_L, P_S, Q_R, U_MAX, DP_R)


def _capacity(p_L, sign):
    """Largest |Q_L| the valve delivers at p_L in direction sign, (3) at u = +-u_max."""
    return Q_R * math.sqrt((P_S - sign * p_L) / DP_R)


def test_valve_rated_point():
    # p_s - p_L = dp_r  <=>  p_L = p_s - dp_r = -13 MPa for u > 0: Q = Q_r exactly
    assert _flow(U_MAX, P_S - DP_R) == pytest.approx(Q_R, rel=1e-14)
    assert _flow(-U_MAX, DP_R - P_S) == pytest.approx(-Q_R, rel=1e-14)
    # half voltage, no load: Q = Q_r/2 sqrt(p_s/dp_r)
    assert _flow(5.0, 0.0) == pytest.approx(0.5 * Q_R * math.sqrt(P_S / DP_R), rel=1e-14)
    assert _volt(0.0, 1e6) == 0.0
    assert _flow(0.0, 1e6) == 0.0


def test_valve_round_trip_over_capacity_grid():
    worst = 0.0
    for p_L in np.linspace(-0.95 * P_S, 0.95 * P_S, 39):
        for frac in np.linspace(-0.999, 0.999, 41):
            sign = 1.0 if frac >= 0 else -1.0
            Q = frac * _capacity(p_L, sign)
            u = _volt(Q, p_L)
            assert abs(u) <= U_MAX
            back = _flow(u, p_L)
            worst = max(worst, abs(back - Q) / Q_R)
    assert worst < 1e-14


def test_voltage_round_trip_over_voltage_grid():
    for p_L in np.linspace(-0.95 * P_S, 0.95 * P_S, 21):
        for u in np.linspace(-U_MAX, U_MAX, 41):
            Q = _flow(u, p_L)
            assert _volt(Q, p_L) == pytest.approx(u, rel=1e-12, abs=1e-12)


def test_valve_clamps_at_u_max():
    for p_L in (-4e6, 0.0, 3e6):
        assert _flow(3.0 * U_MAX, p_L) == _flow(U_MAX, p_L)
        assert _flow(-3.0 * U_MAX, p_L) == _flow(-U_MAX, p_L)
        # a flow beyond the capacity asks for the saturated voltage
        assert _volt(2.0 * _capacity(p_L, 1.0), p_L) == U_MAX
        assert _volt(-2.0 * _capacity(p_L, -1.0), p_L) == -U_MAX


@pytest.mark.parametrize("u, p_L", [(5.0, P_S), (5.0, 2.0 * P_S), (-5.0, -P_S), (-1.0, -3 * P_S)])
def test_valve_without_pressure_drop_gives_zero_flow_not_nan(u, p_L):
    # p_s - sign(u) p_L <= 0: the square root of (3) is undefined; the valve delivers nothing
    Q = _flow(u, p_L)
    assert Q == 0.0
    # ... and the voltage that would be needed is saturated in the requested direction
    v = _volt(math.copysign(1e-5, u), p_L)
    assert v == math.copysign(U_MAX, u)
    assert not math.isnan(v)


def test_flow_sign_follows_voltage():
    for p_L in np.linspace(-0.99 * P_S, 0.99 * P_S, 15):
        for u in np.linspace(-U_MAX, U_MAX, 21):
            Q = _flow(u, p_L)
            assert np.sign(Q) == np.sign(u)
    # and the flow is monotone in u at fixed p_L
    us = np.linspace(-U_MAX, U_MAX, 201)
    qs = valve_flow(us, 2e6, HP)
    assert np.all(np.diff(qs) > 0.0)


def test_vectorised_valve_matches_scalar_and_broadcasts():
    rng = np.random.default_rng(7)
    u = rng.uniform(-12.0, 12.0, size=(4, 5))
    p = rng.uniform(-1.2 * P_S, 1.2 * P_S, size=(4, 5))
    Q = valve_flow(u, p, HP)
    assert Q.shape == (4, 5)
    for i in range(4):
        for j in range(5):
            assert Q[i, j] == _flow(u[i, j], p[i, j])
    assert not np.isnan(Q).any()
    U = valve_voltage(Q, p, HP)
    assert U.shape == (4, 5) and np.all(np.abs(U) <= U_MAX)
    # scalar in, float out; p_L broadcast against an array of flows
    assert isinstance(valve_flow(2.0, 1e6, HP), float)
    assert isinstance(valve_voltage(1e-4, 1e6, HP), float)
    qs = np.array([-2e-4, 0.0, 1e-4])
    assert valve_voltage(qs, 1e6, HP) == pytest.approx([_volt(q, 1e6) for q in qs], rel=1e-15)


# ----------------------------------------------------------------------------- (5) linearised
def _packed(scenario=None):
    P, I, S, X = (scenario or Scenario()).pack()
    return P, I


def _deriv(P, I, x, Q=0.0, u=0.0, sv=None):
    X = np.zeros(L.NX)
    X[: len(x)] = x
    dX = np.zeros(L.NX)
    Qa = plant_deriv(X, float(Q), float(u), np.zeros(L.NSV) if sv is None else sv, P, I, dX)
    return dX[:3].copy(), Qa


def _jacobian(P, I):
    h = np.array([1e-6, 1e-6, 1.0])  # m, m/s, Pa
    J = np.zeros((3, 3))
    for j in range(3):
        e = np.zeros(3)
        e[j] = h[j]
        J[:, j] = (_deriv(P, I, e)[0] - _deriv(P, I, -e)[0]) / (2.0 * h[j])
    return J


def test_every_rest_position_is_an_equilibrium():
    P, I = _packed()
    for x1 in (-0.3, 0.0, 0.02):
        d, _ = _deriv(P, I, [x1, 0.0, 0.0])
        assert np.array_equal(d, np.zeros(3))


def test_jacobian_of_5_about_rest():
    P, I = _packed()
    J = _jacobian(P, I)
    expected = np.array([[0.0, 1.0, 0.0], [0.0, -TH2, TH1], [0.0, -TH3, -TH4]])
    assert J == pytest.approx(expected, rel=1e-9, abs=1e-12)
    # the load flow enters x3-dot with theta5 only
    dq = (_deriv(P, I, [0, 0, 0], Q=1e-5)[0] - _deriv(P, I, [0, 0, 0], Q=-1e-5)[0]) / 2e-5
    assert dq == pytest.approx([0.0, 0.0, TH5], rel=1e-12)


def test_linearised_poles_are_the_hydraulic_mode():
    P, I = _packed()
    lam = np.linalg.eigvals(_jacobian(P, I))
    lam = lam[np.argsort(np.abs(lam))]
    # s (s^2 + (th2 + th4) s + th1 th3 + th2 th4)
    assert abs(lam[0]) < 1e-9  # the position integrator
    pair = lam[1:]
    assert np.all(np.abs(pair.imag) > 0) and pair[0] == pytest.approx(np.conj(pair[1]))
    assert abs(pair[0]) ** 2 == pytest.approx(TH1 * TH3 + TH2 * TH4, rel=1e-9)
    assert pair[0].real == pytest.approx(-(TH2 + TH4) / 2.0, rel=1e-9)
    # i.e. the hydraulic natural frequency (theta2 theta4 = 75 shifts it by 0.07 %), lightly
    # damped: zeta = (theta2 + theta4) / (2 |lambda|) = 0.0441
    assert abs(pair[0]) == pytest.approx(HP.natural_frequency, rel=1e-3)
    assert abs(pair[0]) == pytest.approx(226.753, abs=1e-3)
    assert -pair[0].real / abs(pair[0]) == pytest.approx(0.04413, abs=1e-5)


def test_valve_input_delivers_3_on_true_pressure():
    P, I = _packed(Scenario(plant=Plant(input="valve")))
    for u, p_L in ((4.0, 2e6), (-7.0, -1e6), (10.0, 9e6)):
        d, Qa = _deriv(P, I, [0.0, 0.0, p_L], Q=123.0, u=u)  # Q_cmd is ignored in 'valve'
        assert Qa == _flow(u, p_L)
        assert d[2] == pytest.approx(-TH4 * p_L + TH5 * Qa, rel=1e-12)


def test_true_and_nominal_models_are_packed_separately():
    mis = Mismatch(beta_e=0.8, B_p=1.3, m=1.1)
    P, I = _packed(Scenario(plant=Plant(mismatch=mis)))
    true = HP.scaled(beta_e=0.8, B_p=1.3, m=1.1)
    assert P[L.P_TH1 : L.P_TH5 + 1] == pytest.approx(true.thetas, rel=1e-15)
    assert P[L.P_M_TH1 : L.P_M_TH5 + 1] == pytest.approx(HP.thetas, rel=1e-15)
    assert P[L.P_MASS] == pytest.approx(550.0, rel=1e-15)


def test_lumped_uncertainty_is_what_the_nominal_model_misses():
    # true plant with B_p * 1.3 and beta_e * 0.8; injected Delta1 = 0.7 m/s^2, Delta2 = -3e7 Pa/s
    sc = Scenario(
        plant=Plant(mismatch=Mismatch(B_p=1.3, beta_e=0.8)),
        uncertainty=Uncertainty(delta1=Constant(0.7), delta2=Constant(-3e7)),
    )
    P, I, S, _ = sc.pack()
    sv = np.zeros(L.NSV)
    sv[L.SV_DELTA1] = 0.7
    sv[L.SV_DELTA2] = -3e7
    X = np.zeros(L.NX)
    X[:3] = (0.004, 0.05, 2.5e6)
    dX = np.zeros(L.NX)
    Q = 1.5e-4
    Qa = plant_deriv(X, Q, 0.0, sv, P, I, dX)
    assert Qa == Q
    d1, d2 = lumped_uncertainty(X, dX, Q, P)
    true = HP.scaled(B_p=1.3, beta_e=0.8)
    x2, x3 = 0.05, 2.5e6
    # Delta_1 = Delta th1 x3 - Delta th2 x2 + injected; Delta_2 = -Delta th3 x2 - Delta th4 x3
    #           + Delta th5 Q_L + injected (the sign of Delta_2 as in (9)/(47))
    e1 = (true.theta1 - TH1) * x3 - (true.theta2 - TH2) * x2 + 0.7
    e2 = -(true.theta3 - TH3) * x2 - (true.theta4 - TH4) * x3 + (true.theta5 - TH5) * Q - 3e7
    assert d1 == pytest.approx(e1, rel=1e-9)
    assert d2 == pytest.approx(e2, rel=1e-9)


def test_load_force_and_mu_enter_1_with_their_signs():
    # (1): m x'' = A_p p_L - B_p x' - F_L - F_F, and mu adds to x2-dot in (5)
    P, I = _packed()
    for F_L, mu in ((500.0, 0.0), (0.0, 0.3), (-250.0, -0.1)):
        sv = np.zeros(L.NSV)
        sv[L.SV_FL] = F_L
        sv[L.SV_MU] = mu
        d, _ = _deriv(P, I, [0.0, 0.02, 1e6], sv=sv)
        assert d[1] == pytest.approx(TH1 * 1e6 - TH2 * 0.02 - F_L / MASS + mu, rel=1e-12)
