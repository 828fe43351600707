"""The two-chamber bench plant against physics, open loop (issue 15).

Every case drives the compiled plant the simulator integrates (``ehss.realtime.SimulatedBench``:
the kernel's own plant step under a held voltage) and checks it against a closed form, a
linearisation or a conservation law: steady velocity under a constant voltage with leakage,
the hydraulic natural frequency at mid-stroke and off-centre, the pressure range in a reversal
and an end-stop case, the oil's mass over a cycle (cavitation included), and the paper's model
(5) recovered for small motions at mid-stroke.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import fsolve

from ehss import BC
from ehss.core import layout as L
from ehss.errors import ParameterError
from ehss.plant import Fluid, Limits, Plant, SpoolDynamics, TwoChamberParameters
from ehss.plant import realistic as rp
from ehss.plant.dynamics import plant_deriv_call
from ehss.plant.parameters import HydraulicParameters
from ehss.realtime import SimulatedBench
from ehss.signals import Constant
from ehss.simulation.scenario import InitialState, Scenario, SimSettings

HP = HydraulicParameters.table1()
V0 = HP.V_t / 2.0
K = math.sqrt(2.0) * HP.valve_gain
AIR = Fluid(bulk_modulus="entrained_air", air_fraction=0.005)


def _plant(**chambers) -> Plant:
    return Plant(model="two_chamber", input="valve", chambers=TwoChamberParameters(**chambers))


def _bench(plant: Plant, dt: float = 1e-4, x1: float = 0.0) -> SimulatedBench:
    sc = Scenario(controller=BC(), plant=plant, reference=Constant(x1),
                  initial=InitialState(x1=x1),
                  sim=SimSettings(duration=1.0, dt=dt, mode="sampled", Ts=dt))
    return SimulatedBench(sc)


def _run(b: SimulatedBench, u_of_t, T: float) -> dict:
    """Hold u_of_t(t) over each step for T seconds; the states at every step."""
    n = int(round(T / b.dt))
    rows = np.empty((n + 1, 6))
    for k in range(n + 1):
        X = b.X
        rows[k] = (b.t, X[L.X_X1], X[L.X_X2], X[L.X_P1], X[L.X_P2], X[L.X_VC1] + X[L.X_VC2])
        if k < n:
            b.write(u_of_t(b.t), 0.0)
            b.advance(b.dt)
    return dict(zip(("t", "x1", "x2", "p1", "p2", "vc"), rows.T, strict=True))


def _deriv(b: SimulatedBench, X, u):
    dX = np.zeros(L.NX)
    plant_deriv_call(np.asarray(X, dtype=float), 0.0, u, np.zeros(L.NSV), b.P, b.I, dX)
    return dX


# ----------------------------------------------------------------------------- configuration
def test_defaults_follow_the_cylinder_geometry():
    p = _plant()
    assert p.stroke == pytest.approx(V0 / HP.A_p)  # half of each chamber is dead volume
    es = p.resolved_end_stops
    assert (es.x_min, es.x_max) == (-p.stroke / 2, p.stroke / 2)
    assert p.resolved_stroke_limit == p.stroke
    assert Plant().resolved_end_stops is None and Plant().resolved_stroke_limit == 1.0
    assert _plant(end_stops=False).resolved_end_stops is None
    assert Plant(model="two_chamber", input="valve", limits=Limits(stroke=0.3)
                 ).resolved_stroke_limit == 0.3
    with pytest.raises(ParameterError, match="empties a chamber"):
        _ = _plant(stroke=2.0 * V0 / HP.A_p).stroke
    # the spool's own saturation is packed and honoured
    b = _bench(Plant(model="two_chamber", input="valve",
                     spool=SpoolDynamics(order=1, bandwidth_hz=200.0, u_max=4.0)))
    assert b.P[L.P_SP_UMAX] == 4.0
    _run(b, lambda t: 10.0, 0.05)
    assert b.X[L.X_SP] == pytest.approx(4.0, rel=1e-6)


def test_command_is_clamped_to_the_valve_range():
    """12 V through a bench without a spool gives the rated 10 V flow, not 1.2 times it."""
    b = _bench(_plant())
    X = b.X.copy()
    assert _deriv(b, X, 12.0)[L.X_P1] == _deriv(b, X, 10.0)[L.X_P1]
    assert _deriv(b, X, -12.0)[L.X_P1] == _deriv(b, X, -10.0)[L.X_P1]
    # a spool that travels past the valve's range (its own u_max 12 V) meters as 10 V: the
    # opening is clamped in valve_flows whatever feeds it
    b = _bench(Plant(model="two_chamber", input="valve",
                     spool=SpoolDynamics(order=1, bandwidth_hz=200.0, u_max=12.0)))
    _run(b, lambda t: 12.0, 0.05)
    assert b.X[L.X_SP] == pytest.approx(12.0, rel=1e-6)
    X10, X12 = b.X.copy(), b.X.copy()
    X10[L.X_SP] = 10.0
    assert _deriv(b, X12, 12.0)[L.X_P1] == _deriv(b, X10, 12.0)[L.X_P1]


def test_orifice_root_is_c1_and_exact_outside_the_transition():
    p_tr = 1e4
    for dp in (p_tr, 2 * p_tr, 1e6):
        assert rp.orifice_root(dp, p_tr) == math.sqrt(dp)
        assert rp.orifice_root(-dp, p_tr) == -math.sqrt(dp)
    h = 1e-3
    for x in (1.0 - 1e-9, 1.0 + 1e-9):  # slope continuous at the transition: 1/(2 sqrt p_tr)
        s = (rp.orifice_root(x * p_tr + h, p_tr) - rp.orifice_root(x * p_tr - h, p_tr)) / (2 * h)
        assert s == pytest.approx(0.5 / math.sqrt(p_tr), rel=1e-6)
    s0 = (rp.orifice_root(h, p_tr) - rp.orifice_root(-h, p_tr)) / (2 * h)
    assert s0 == pytest.approx(1.25 / math.sqrt(p_tr), rel=1e-9)  # finite at dp = 0
    xs = np.linspace(-3 * p_tr, 3 * p_tr, 2001)
    assert np.all(np.diff([rp.orifice_root(x, p_tr) for x in xs]) > 0)  # monotone


def test_underlap_leaks_at_null_and_zero_lap_does_not():
    ps, p = HP.p_s, HP.p_s / 2
    args = (ps, 0.0, HP.valve_gain, HP.u_max, 1e4)
    assert rp.valve_flows(0.0, p, p, rp.Valve(*args, 0.0)) == (0.0, 0.0)
    Q1, Q2 = rp.valve_flows(0.0, p, p, rp.Valve(*args, 0.2))
    assert Q1 == 0.0 and Q2 == 0.0  # balanced: supply in = tank out for each chamber
    # a blocked chamber 1 at 3 MPa: leakage from supply in, to tank out, net by the drops
    Q1, _ = rp.valve_flows(0.0, 3e6, p, rp.Valve(*args, 0.2))
    assert Q1 == pytest.approx(K * 0.2 * (math.sqrt(ps - 3e6) - math.sqrt(3e6)), rel=1e-12)
    # flow gain about null doubles with underlap (both lands of a path meter)
    d = 1e-4
    zero, under = rp.Valve(*args, 0.0), rp.Valve(*args, 0.2)
    g0 = (rp.valve_flows(0.01 + d, p, p, zero)[0] - rp.valve_flows(0.01, p, p, zero)[0]) / d
    g1 = (rp.valve_flows(d, p, p, under)[0] - rp.valve_flows(-d, p, p, under)[0]) / (2 * d)
    assert g1 == pytest.approx(2.0 * g0, rel=1e-9)


def test_bulk_modulus_of_entrained_air():
    beta = HP.beta_e
    pv = AIR.floor_gauge
    assert rp.bulk_modulus(4e6, beta, 0.0, rp.P_ATM, pv) == beta
    # closed form at 4 MPa gauge, and monotone rise towards beta at high pressure
    pa = 4e6 + rp.P_ATM
    r = 0.005 * rp.P_ATM / pa
    assert AIR.modulus(4e6, beta) == pytest.approx(beta * (1 + r) / (1 + r * beta / pa),
                                                   rel=1e-14)
    ps = np.linspace(pv, 3e7, 500)
    bs = [AIR.modulus(p, beta) for p in ps]
    assert np.all(np.diff(bs) > 0) and bs[-1] < beta and bs[-1] > 0.99 * beta
    assert bs[0] < 1e-3 * beta and bs[0] > 0.0  # soft near vacuum, never zero or negative
    assert AIR.modulus(-5e6, beta) == bs[0]  # below the floor: the floor's modulus


# ----------------------------------------------------------------------------- steady velocity
@pytest.mark.parametrize("C_el", [0.0, 2e-13])
def test_steady_velocity_under_constant_voltage(C_el):
    """No load, no friction: A_p p_L = B_p v, and each chamber's flow balance with internal
    and external leakage. With C_el = 0 the closed form: p1 + p2 = p_s and
    K u sqrt((p_s - B v/A)/2) = v (A + C_il B/A); with C_el a scalar root of the balances."""
    u, Cil = 1.0, 3 * HP.C_il
    A, B, ps = HP.A_p, HP.B_p, HP.p_s

    def balances(y):  # chamber 1, chamber 2, force; y = (v [m/s], p1 [MPa], p2 [MPa])
        v, p1, p2 = y[0], y[1] * 1e6, y[2] * 1e6
        return [(K * u * math.sqrt(ps - p1) - A * v - Cil * (p1 - p2) - C_el * p1) / 1e-5,
                (-K * u * math.sqrt(p2) + A * v + Cil * (p1 - p2) - C_el * p2) / 1e-5,
                (A * (p1 - p2) - B * v) / 1e3]

    # C_el = 0: p1 + p2 = p_s, and (K u)^2 (p_s - B v/A)/2 = (A + C_il B/A)^2 v^2
    a = A + Cil * B / A
    c2, c1, c0 = a * a, (K * u) ** 2 * B / (2 * A), -(K * u) ** 2 * ps / 2
    v0 = (-c1 + math.sqrt(c1 * c1 - 4 * c2 * c0)) / (2 * c2)
    y0 = [v0, (ps + B * v0 / A) / 2e6, (ps - B * v0 / A) / 2e6]
    if C_el == 0.0:
        assert np.abs(balances(y0)).max() < 1e-9
        y = y0
    else:  # with external leakage: the three balances solved numerically
        y = fsolve(balances, y0, xtol=1e-14)
        assert np.abs(balances(y)).max() < 1e-9
        assert y[0] < v0  # external leakage costs speed
    v_ss, p1_ss, p2_ss = y[0], y[1] * 1e6, y[2] * 1e6
    plant = Plant(model="two_chamber", input="valve", params=HP.scaled(C_il=3.0),
                  chambers=TwoChamberParameters(C_el=C_el))
    b = _bench(plant, dt=2e-4, x1=-0.03)
    b.X[L.X_P1], b.X[L.X_P2] = p1_ss * 0.9, p2_ss * 1.1  # start off the steady state
    b.X[L.X_X3] = b.X[L.X_P1] - b.X[L.X_P2]
    o = _run(b, lambda t: u, 2.0)
    assert o["x1"].max() < 0.04  # the rod stayed off the stops
    assert o["x2"][-1] == pytest.approx(v_ss, rel=2e-4)
    assert o["p1"][-1] == pytest.approx(p1_ss, rel=2e-4)
    assert o["p2"][-1] == pytest.approx(p2_ss, rel=2e-4)
    # the algebraic steady state is an equilibrium of the compiled plant (dv = dp1 = dp2 = 0)
    X = b.X.copy()
    X[L.X_X2], X[L.X_P1], X[L.X_P2] = v_ss, p1_ss, p2_ss
    X[L.X_X3] = p1_ss - p2_ss
    dX = _deriv(b, X, u)
    assert abs(dX[L.X_X2]) < 1e-9 and abs(dX[L.X_P1]) < 1e-2 and abs(dX[L.X_P2]) < 1e-2


# ----------------------------------------------------------------------------- natural frequency
@pytest.mark.parametrize(("x1", "fluid"), [(0.0, Fluid()), (0.03, Fluid()), (-0.035, AIR)])
def test_hydraulic_natural_frequency(x1, fluid):
    """Closed valve: the linearisation's frequency omega_h^2 = (A^2/m)(beta1/V1 + beta2/V2)
    (Merritt, Sect. 6.4), with beta at the operating pressure (entrained air), against the
    Jacobian of the compiled plant and the period of a free oscillation."""
    plant = _plant(fluid=fluid)
    b = _bench(plant, dt=1e-5, x1=x1)
    V1, V2 = V0 + HP.A_p * x1, V0 - HP.A_p * x1
    p0 = HP.p_s / 2
    beta = fluid.modulus(p0, HP.beta_e)
    # the Jacobian of (x1, x2, p1, p2) by central differences
    rows = (L.X_X1, L.X_X2, L.X_P1, L.X_P2)
    X0 = b.X.copy()
    J = np.empty((4, 4))
    for j, (r, h) in enumerate(zip(rows, (1e-7, 1e-6, 10.0, 10.0), strict=True)):
        Xp, Xm = X0.copy(), X0.copy()
        Xp[r] += h
        Xm[r] -= h
        for Xs in (Xp, Xm):  # the state x3 is p1 - p2
            Xs[L.X_X3] = Xs[L.X_P1] - Xs[L.X_P2]
        J[:, j] = (_deriv(b, Xp, 0.0)[list(rows)] - _deriv(b, Xm, 0.0)[list(rows)]) / (2 * h)
    # the linearisation by hand (Merritt): x2' = (A(p1 - p2) - B x2)/m,
    # p1' = beta/V1 (-A x2 - Cil (p1 - p2)), p2' = beta/V2 (A x2 + Cil (p1 - p2))
    A, m, B, C = HP.A_p, HP.m, HP.B_p, HP.C_il
    J_lin = np.array([[0, 1, 0, 0], [0, -B / m, A / m, -A / m],
                      [0, -beta * A / V1, -beta * C / V1, beta * C / V1],
                      [0, beta * A / V2, beta * C / V2, -beta * C / V2]])
    np.testing.assert_allclose(J, J_lin, rtol=1e-6, atol=1e-15)
    eig = np.linalg.eigvals(J)
    lam = eig[np.argmax(eig.imag)]
    wh2 = A * A / m * (beta / V1 + beta / V2)
    assert abs(lam) ** 2 == pytest.approx(wh2, rel=2e-3)  # + the small B, C_il terms
    # a free oscillation from a small pressure step has the damped frequency Im(lambda)
    b.X[L.X_P1] += 2e4
    b.X[L.X_X3] = b.X[L.X_P1] - b.X[L.X_P2]
    o = _run(b, lambda t: 0.0, 0.15)
    v = o["x2"]
    up = np.nonzero((v[:-1] < 0) & (v[1:] >= 0))[0]
    tz = o["t"][up] - v[up] * (o["t"][up + 1] - o["t"][up]) / (v[up + 1] - v[up])
    period = np.diff(tz).mean()
    assert 2 * math.pi / period == pytest.approx(lam.imag, rel=2e-3)
    if x1 != 0.0:  # off-centre is stiffer than mid-stroke (1/V1 + 1/V2 is least at V1 = V2)
        assert wh2 > A * A / m * beta * 2 / V0


# ----------------------------------------------------------------------------- pressure range
def _range_case(case, fluid):
    plant = _plant(fluid=fluid)
    b = _bench(plant, dt=1e-5)
    if case == "reversal":  # +8 V, then -8 V at full speed: one chamber sealed by the rod
        return _run(b, lambda t: 8.0 if t < 0.15 else -8.0, 0.4)
    return _run(b, lambda t: 8.0, 0.6)  # into the end stop and the rebound


@pytest.mark.parametrize("fluid", [Fluid(), AIR], ids=["constant", "entrained_air"])
@pytest.mark.parametrize("case", ["reversal", "end_stop"])
def test_pressures_stay_between_vapour_pressure_and_supply(case, fluid):
    """The check-valve-like edge of the old model gave 8.73 MPa (1.09 p_s) in this reversal
    and -1.62 MPa gauge (below vacuum) after the end-stop rebound. With bidirectional lands a
    chamber above supply relieves into it; the floor keeps every chamber at or above the
    vapour pressure, up to one step's overshoot (measured: 700 Pa, bound 2 kPa)."""
    o = _range_case(case, fluid)
    floor = fluid.floor_gauge
    for p in (o["p1"], o["p2"]):
        assert p.min() >= floor - 2e3
        assert p.max() <= 1.06 * HP.p_s
    if case == "end_stop":
        stroke = _plant().stroke
        assert o["x1"].max() > stroke / 2  # it reached the stop ...
        assert o["x1"].max() < stroke / 2 + 1e-3  # ... and the stop held it
        if not fluid.air_fraction:
            assert o["vc"].max() > 0.0  # the constant-modulus oil cavitated on the rebound
            assert abs(o["vc"][-1]) < 1e-10  # and the cavity collapsed again (to RK4's step)


# ----------------------------------------------------------------------------- mass balance
def test_oil_mass_balance_over_a_cycle_with_cavitation():
    """Constant beta: the oil of chamber i has the mass rho0 exp(p_i/beta)(V_i - V_cav,i);
    its rate is rho0 exp(p_i/beta) times the chamber's port flow (valve and leakage). The
    integral of the port flows over a cycle (by the same RK4 stages) equals the change of
    mass, a cavity included: the floor neither creates nor destroys oil."""
    plant = Plant(model="two_chamber", input="valve", chambers=TwoChamberParameters(C_el=1e-13))
    b = _bench(plant, dt=2e-5)
    beta, A = HP.beta_e, HP.A_p
    P = b.P

    def mass(X):
        V1, V2 = V0 + A * X[L.X_X1], V0 - A * X[L.X_X1]
        return (math.exp(X[L.X_P1] / beta) * (V1 - X[L.X_VC1]),
                math.exp(X[L.X_P2] / beta) * (V2 - X[L.X_VC2]))

    def port(X, u):
        p1, p2 = X[L.X_P1], X[L.X_P2]
        Q1, Q2 = rp.valve_flows(u, p1, p2, rp.Valve(P[L.P_PS], P[L.P_PR], P[L.P_KQ],
                                                     P[L.P_UMAX], P[L.P_PTR], P[L.P_ULAP]))
        leak = P[L.P_CIL] * (p1 - p2)
        return np.array([math.exp(p1 / beta) * (Q1 - leak - P[L.P_CEL] * p1),
                         math.exp(p2 / beta) * (-Q2 + leak - P[L.P_CEL] * p2)])

    X = b.X.copy()
    m0 = np.array(mass(X))
    moved = np.zeros(2)
    dt = b.dt
    sv = np.zeros(L.NSV)
    vc_max = 0.0
    for k in range(25000):  # 0.5 s: +8 V into the stop (it cavitates on the rebound at
        u = 8.0 if k < 22500 else -8.0  # 0.41-0.44 s), then -8 V
        ks, qs = [], []
        Xs = X
        for c in (0.0, 0.5, 0.5, 1.0):
            if ks:
                Xs = X + c * dt * ks[-1]
            d = np.zeros(L.NX)
            plant_deriv_call(Xs, 0.0, u, sv, P, b.I, d)
            ks.append(d)
            qs.append(port(Xs, u))
        X = X + dt / 6 * (ks[0] + 2 * ks[1] + 2 * ks[2] + ks[3])
        moved += dt / 6 * (qs[0] + 2 * qs[1] + 2 * qs[2] + qs[3])
        vc_max = max(vc_max, X[L.X_VC1] + X[L.X_VC2])
    assert vc_max > 1e-8  # the cycle did cavitate
    m1 = np.array(mass(X))
    np.testing.assert_allclose(m1 - m0, moved, rtol=0, atol=1e-6 * abs(moved).max() + 1e-12)
    assert abs(moved).max() > 1e-5  # (a cycle that moves oil)


def test_cavity_rates_conserve_oil_and_are_continuous_in_the_cavity_volume():
    """Every branch of the floor moves the oil it is given: (V - vc) dp/beta - dvc = net; and
    the rates are continuous in vc at vc = 0, where every chamber without a cavity sits (a
    jump there gave a finite-difference Jacobian entries of 5.7e18 Pa/(s m^3))."""
    beta, V, pf = HP.beta_e, V0, AIR.floor_gauge
    band = rp.CAVITY_BAND_FRACTION * V0
    for p in (pf, pf + 10.0, 4e6):
        for vc in (0.0, 1e-14, 0.3 * band, band, 1e-6):
            for net in (-2e-5, 3e-5):
                dp, dvc = rp.cavity_rates(p, vc, net, beta, V, pf, band)
                assert (V - vc) * dp / beta - dvc == pytest.approx(net, rel=1e-12)
                if p > pf and vc < band:  # above the floor the pressure moves
                    assert dp != 0.0
    for net in (-2e-5, 3e-5):  # continuous at vc = 0 (above the floor)
        a = np.array(rp.cavity_rates(4e6, 0.0, net, beta, V, pf, band))
        b = np.array(rp.cavity_rates(4e6, 1e-15, net, beta, V, pf, band))
        assert np.abs(a - b).max() <= 1e-5 * abs(a).max()
    # at the floor a chamber that loses oil holds its pressure and grows the cavity; a cavity
    # wider than the band holds it while it refills
    assert rp.cavity_rates(pf, 0.0, -2e-5, beta, V, pf, band) == (0.0, 2e-5)
    assert rp.cavity_rates(pf, 2 * band, 3e-5, beta, V, pf, band) == (0.0, -3e-5)


def test_stiff_integrator_runs_the_two_chamber_plant_with_its_cavitation_floor():
    """method='radau' on the two-chamber plant with a second-order spool (cavitation floor on,
    the default) equals fixed-step RK4 at 1 us. Before the floor was continuous in the cavity
    volume this run stopped at t = 1.5 ms (the step fell below its floor), and without a spool
    it took 1416 steps against 201 with the floor off. No cavity forms: the cavity volumes
    stay at roundoff, below eps V0 (the implicit stages' linear solves couple them to the
    pressures; with the adaptive Jacobian increments they read up to 3e-22 m^3, 1.4e-18 of V0,
    since the error norm counts the 14 rows integrated and not all 30 of X: 3e-23 then)."""
    from ehss import simulate
    from ehss.signals import Sine

    def run(method, dt):
        return simulate(Scenario(
            controller=BC.paper_experiment(feed="true"),
            plant=Plant(model="two_chamber", input="valve",
                        spool=SpoolDynamics(order=2, bandwidth_hz=1000.0)),
            reference=Sine(0.01, 1.0),
            sim=SimSettings(duration=0.05, dt=dt, method=method, rtol=1e-9)))

    ra, rk = run("radau", 1e-5), run("rk4", 1e-6)
    v0 = HP.V_t / 2.0
    assert ra.status == "ok"
    assert np.abs(ra["V_cav1"]).max() < 1e-17 * v0 and np.abs(ra["V_cav2"]).max() < 1e-17 * v0
    assert np.abs(ra["x1"] - rk["x1"]).max() < 1e-9 * np.abs(rk["x1"]).max()
    assert np.abs(ra["p1"] - rk["p1"]).max() < 1e-6 * HP.p_s
    assert ra.stats["accepted_steps"] < 2000


# ----------------------------------------------------------------------------- model (5)
def test_model_5_recovered_for_small_motions_at_mid_stroke():
    """The same voltage through the two-chamber plant (constant beta, no external leakage)
    and through the load-pressure model (5) with the valve (3): the relative position
    difference vanishes with the motion, as its square: the chamber volumes V0 +- A x1 enter
    the load pressure symmetrically, 1/V1 + 1/V2 = (2/V0)(1 + (A x1/V0)^2 + ...), so the
    first-order volume change moves only the mean pressure."""
    errs = []
    for U in (0.2, 0.02):
        def u_of_t(t, U=U):
            return U * math.sin(2 * math.pi * 5.0 * t)

        tc = _run(_bench(_plant()), u_of_t, 0.2)
        b5 = _bench(Plant(input="valve"))
        n = len(tc["t"])
        x5 = np.empty(n)
        for k in range(n):
            x5[k] = b5.X[L.X_X1]
            if k < n - 1:
                b5.write(u_of_t(b5.t), 0.0)
                b5.advance(b5.dt)
        amp = np.abs(x5).max()
        errs.append(np.abs(tc["x1"] - x5).max() / amp)
    assert errs[0] < 2e-3
    assert errs[1] < 2e-5
    assert 0.005 < errs[1] / errs[0] < 0.02  # second order in the amplitude (ratio 0.1^2)


# ----------------------------------------------------------------------------- signals
def test_two_chamber_runs_log_chamber_pressures_and_spool():
    from ehss import simulate
    from ehss.paper.bench_setup import bench_signal_chain, experiment_setup
    from ehss.realtime import RealtimeLoop, SampledController

    # (no computation delay: the simulated bench applies a command for the whole sample)
    sc = experiment_setup("BC", duration=0.05, bench=bench_signal_chain(delay=0.0))
    r = simulate(sc)
    for name, unit in (("p1", "Pa"), ("p2", "Pa"), ("spool", "V"), ("V_cav1", "m^3")):
        assert name in r.signals and r.units[name] == unit
    assert np.allclose(r["p1"] - r["p2"], r["x3"], rtol=0, atol=1e-6 * HP.p_s)
    loop = RealtimeLoop(SampledController(sc), SimulatedBench(sc), paced=False)
    rt = loop.run(0.05)
    assert rt.units["p1"] == "Pa" and rt.units["spool"] == "V"
    np.testing.assert_array_equal(rt["p1"], r["p1"][:: int(round(sc.sim.Ts * 1000))][: len(rt)])
    # the load-pressure model has no chamber states to log
    from ehss.paper.scenarios import paper_setup

    assert "p1" not in simulate(paper_setup("BC", sim=SimSettings(duration=0.01))).signals


def test_a_computation_delay_of_one_whole_period_applies_the_previous_command():
    """bench.delay = T_s is allowed; the command of instant n reaches the valve at instant
    n + 1 (before, j never reached m steps and the valve stayed at 0 V for the whole run)."""
    from ehss import simulate
    from ehss.paper.bench_setup import TS, bench_signal_chain, experiment_setup

    def u(delay):
        return simulate(experiment_setup("BC", duration=0.03,
                                         bench=bench_signal_chain(delay=delay)))["u"]

    late, at_once = u(TS), u(0.0)
    assert late[0] == 0.0 and np.count_nonzero(late) >= len(late) - 2
    assert np.max(np.abs(late)) > 0.1  # volts: the law acts
    assert not np.array_equal(late, at_once)
