"""Realistic plant options: valve edges, two chambers, spool, friction and end stops.

Analytic checks first: the two-chamber model reduces to the load-pressure model (2)/(5), its
linearisation has the poles of the linearised (5), and the valve edges reproduce (3)/(4).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from ehss.errors import ParameterError
from ehss.plant import Plant
from ehss.plant import realistic as rp
from ehss.plant.parameters import HydraulicParameters
from ehss.plant.valve import flow_from_voltage

HP = HydraulicParameters.table1()
V0 = HP.V_t / 2.0
P_TR = rp.TwoChamberParameters().transition_pressure


def _vf(u, p1, p2, ps, pr, u_lap=0.0):
    """valve_flows of Table 1's valve (u_max 10 V, the default transition pressure)."""
    return rp.valve_flows(u, p1, p2, rp.Valve(ps, pr, HP.valve_gain, HP.u_max, P_TR, u_lap))


def test_table1_numbers():
    assert (HP.A_p, HP.m, HP.B_p, HP.C_il) == (1.88e-3, 500.0, 7500.0, 6.9e-13)
    assert (HP.V_t, HP.beta_e, HP.p_s, HP.u_max, HP.dp_r) == (0.38e-3, 6.9e8, 8e6, 10.0, 21e6)
    assert HP.Q_r == pytest.approx(30e-3 / 60.0, rel=1e-15)


# ----------------------------------------------------------------------------- valve
def _load_flow_34(u, p_L):
    """(3)/(4): Q_L = Q_r (u/u_max) sqrt((p_s - sign(u) p_L)/dp_r)."""
    return HP.Q_r * (u / HP.u_max) * math.sqrt((HP.p_s - math.copysign(1.0, u) * p_L) / HP.dp_r)


def test_valve_flows_reproduce_load_flow_on_symmetric_split():
    """Exactly (3)/(4) wherever each land's drop exceeds the transition pressure."""
    lim = 1.0 - 2.0 * P_TR / HP.p_s
    for u in np.linspace(-10.0, 10.0, 41):
        for p_L in np.linspace(-lim * HP.p_s, lim * HP.p_s, 41):
            p1, p2 = (HP.p_s + p_L) / 2.0, (HP.p_s - p_L) / 2.0
            Q1, Q2 = _vf(u, p1, p2, HP.p_s, 0.0)
            assert Q1 == pytest.approx(Q2, rel=1e-12, abs=1e-20)  # symmetric split
            QL = 0.5 * (Q1 + Q2)
            assert QL == pytest.approx(_load_flow_34(u, p_L), rel=1e-12, abs=1e-20)
            assert QL == pytest.approx(
                flow_from_voltage(u, p_L, HP.p_s, HP.Q_r, HP.u_max, HP.dp_r), rel=1e-12, abs=1e-20
            )


def test_valve_flow_signs():
    p1 = p2 = HP.p_s / 2.0
    Q1, Q2 = _vf(5.0, p1, p2, HP.p_s, 0.0)
    assert Q1 > 0.0 and Q2 > 0.0  # into chamber 1, out of chamber 2: the rod extends
    Q1, Q2 = _vf(-5.0, p1, p2, HP.p_s, 0.0)
    assert Q1 < 0.0 and Q2 < 0.0
    assert _vf(0.0, p1, p2, HP.p_s, 0.0) == (0.0, 0.0)


def test_valve_flows_never_nan_outside_supply_and_return():
    pr = 0.3e6
    ps = HP.p_s
    for u in np.linspace(-12.0, 12.0, 25):
        for p1 in np.linspace(-2.0 * ps, 3.0 * ps, 31):
            for p2 in np.linspace(-2.0 * ps, 3.0 * ps, 31):
                Q1, Q2 = _vf(u, p1, p2, ps, pr)
                assert math.isfinite(Q1) and math.isfinite(Q2)
    # every land is a bidirectional orifice: a chamber above supply pressure pushes oil back
    # into the supply line, Q1 = -K u sqrt(p1 - p_s)
    K = math.sqrt(2.0) * HP.valve_gain
    Q1 = _vf(5.0, 1.2 * ps, 0.5 * ps, ps, pr)[0]
    assert Q1 == pytest.approx(-K * 5.0 * math.sqrt(0.2 * ps), rel=1e-12)
    # a chamber below return pressure draws oil from the return line (Q2 out of it < 0)
    Q2 = _vf(5.0, 0.5 * ps, pr - 1e6, ps, pr)[1]
    assert Q2 == pytest.approx(-K * 5.0 * math.sqrt(1e6), rel=1e-12)


# ----------------------------------------------------------------------------- chambers
def test_two_chamber_reduces_to_load_pressure_model_2():
    """V1 = V2 = V_t/2, C_el = 0: dp1 - dp2 = (4 beta_e / V_t)(Q_L - A_p x2 - C_il p_L)."""
    rng = np.random.default_rng(20240601)
    for _ in range(500):
        x2 = rng.uniform(-0.5, 0.5)
        p1, p2 = rng.uniform(0.0, HP.p_s, size=2)
        u = rng.uniform(-10.0, 10.0)
        Q1, Q2 = _vf(u, p1, p2, HP.p_s, 0.0)
        dp1, dp2 = rp.two_chamber_deriv(
            0.0, x2, p1, p2, Q1, Q2, rp.Chambers(HP.A_p, HP.beta_e, V0, HP.C_il, 0.0)
        )
        p_L = p1 - p2
        Q_L = 0.5 * (Q1 + Q2)
        rhs = HP.theta5 * (Q_L - HP.A_p * x2 - HP.C_il * p_L)  # (2) solved for dp_L
        scale = HP.theta5 * (abs(Q_L) + HP.A_p * abs(x2) + HP.C_il * abs(p_L))
        assert abs((dp1 - dp2) - rhs) <= 1e-13 * scale
        # the x3 row of (5) with Delta_2 = 0
        row5 = -HP.theta3 * x2 - HP.theta4 * p_L + HP.theta5 * Q_L
        assert abs((dp1 - dp2) - row5) <= 1e-13 * scale


def test_chamber_volumes_and_guard():
    V1, V2 = rp.chamber_volumes(0.02, HP.A_p, V0)
    assert V1 == pytest.approx(V0 + HP.A_p * 0.02)
    assert V2 == pytest.approx(V0 - HP.A_p * 0.02)
    V1, V2 = rp.chamber_volumes(1.0, HP.A_p, V0)  # rod far beyond the head
    assert V2 == rp.V_MIN_FRACTION * V0 and V1 > V0
    dp1, dp2 = rp.two_chamber_deriv(1.0, 0.1, 4e6, 4e6, 0.0, 0.0,
                                    rp.Chambers(HP.A_p, HP.beta_e, V0, 0.0, 0.0))
    assert math.isfinite(dp1) and math.isfinite(dp2)


def test_external_leakage_drains_both_chambers():
    dp1, dp2 = rp.two_chamber_deriv(0.0, 0.0, 4e6, 4e6, 0.0, 0.0,
                                    rp.Chambers(HP.A_p, HP.beta_e, V0, 0.0, 1e-12))
    assert dp1 == pytest.approx(-HP.beta_e / V0 * 1e-12 * 4e6)
    assert dp2 == pytest.approx(dp1)


# ----------------------------------------------------------------------------- linearisation
def _two_chamber_rhs(x, u):
    """Mass + two chambers, x = [x1, x2, p1, p2], no friction, no load (test-only assembly)."""
    x1, x2, p1, p2 = x
    Q1, Q2 = _vf(u, p1, p2, HP.p_s, 0.0)
    dp1, dp2 = rp.two_chamber_deriv(x1, x2, p1, p2, Q1, Q2,
                                    rp.Chambers(HP.A_p, HP.beta_e, V0, HP.C_il, 0.0))
    dx2 = (HP.A_p * (p1 - p2) - HP.B_p * x2) / HP.m  # (1) with F_L = F_F = 0
    return np.array([x2, dx2, dp1, dp2])


def _jacobian(f, x0, u0, steps):
    n = len(x0)
    A = np.empty((n, n))
    for j in range(n):
        e = np.zeros(n)
        e[j] = steps[j]
        A[:, j] = (f(x0 + e, u0) - f(x0 - e, u0)) / (2.0 * steps[j])
    du = 1e-6
    B = (f(x0, u0 + du) - f(x0, u0 - du)) / (2.0 * du)
    return A, B


def _nonzero(eigs, tol):
    return np.sort_complex(eigs[np.abs(eigs) > tol])


def test_linearised_two_chamber_poles_match_linearised_5():
    x0 = np.array([0.0, 0.0, HP.p_s / 2.0, HP.p_s / 2.0])  # centred rod, u = 0
    A4, B4 = _jacobian(_two_chamber_rhs, x0, 0.0, steps=[1e-6, 1e-6, 10.0, 10.0])
    th1, th2, th3, th4, th5 = HP.thetas
    # linearised (5), state [x1, x2, p_L]
    A3 = np.array([[0.0, 1.0, 0.0], [0.0, -th2, th1], [0.0, -th3, -th4]])
    e4 = np.linalg.eigvals(A4)
    e3 = np.linalg.eigvals(A3)
    tol = 1e-6 * np.max(np.abs(e3))
    nz4, nz3 = _nonzero(e4, tol), _nonzero(e3, tol)
    assert len(nz4) == len(nz3) == 2  # the zero poles: position, and the mean pressure (p1+p2)
    np.testing.assert_allclose(nz4, nz3, rtol=1e-6)
    # hydraulic natural frequency: |lambda|^2 = th1 th3 + th2 th4 ~ th1 th3
    wn = abs(nz4[0])
    assert wn**2 == pytest.approx(th1 * th3 + th2 * th4, rel=1e-6)
    assert wn == pytest.approx(math.sqrt(th1 * th3), rel=2e-3)
    assert wn == pytest.approx(HP.natural_frequency, rel=2e-3)
    # input: d(dp_L)/du equals theta_5 times the valve gain of (3) at p_L = 0
    assert B4[2] - B4[3] == pytest.approx(
        th5 * HP.Q_r / HP.u_max * math.sqrt(HP.p_s / HP.dp_r), rel=1e-6
    )


# ----------------------------------------------------------------------------- spool
def _rk4(f, x, dt, n):
    out = [x.copy()]
    for _ in range(n):
        k1 = f(x)
        k2 = f(x + 0.5 * dt * k1)
        k3 = f(x + 0.5 * dt * k2)
        k4 = f(x + dt * k3)
        x = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(x.copy())
    return np.array(out)


def test_spool_first_order_reaches_63_percent_at_tau():
    sp = rp.SpoolDynamics(order=1, bandwidth_hz=50.0)
    tau = sp.tau
    assert tau == pytest.approx(1.0 / (2.0 * math.pi * 50.0))
    u_cmd = 4.0

    def f(x):
        return np.array([rp.spool_first_order_deriv(x[0], u_cmd, tau, sp.u_max)])

    traj = _rk4(f, np.array([0.0]), tau / 1000.0, 1000)
    assert traj[-1, 0] / u_cmd == pytest.approx(1.0 - math.exp(-1.0), rel=1e-9)
    assert traj[-1, 0] / u_cmd > 0.632


def test_spool_first_order_saturates():
    tau, u_max = 1e-3, 10.0

    def f(x):
        return np.array([rp.spool_first_order_deriv(x[0], 50.0, tau, u_max)])

    traj = _rk4(f, np.array([0.0]), tau / 20.0, 400)
    assert traj[:, 0].max() <= u_max
    assert traj[-1, 0] == pytest.approx(u_max, rel=1e-6)
    # a state beyond the limit is brought back, never pushed further
    assert rp.spool_first_order_deriv(12.0, 50.0, tau, u_max) < 0.0
    assert rp.spool_first_order_deriv(10.0, 50.0, tau, u_max) == 0.0
    assert rp.spool_opening(12.0, u_max) == u_max and rp.spool_opening(-12.0, u_max) == -u_max


def test_spool_second_order_step_and_saturation():
    sp = rp.SpoolDynamics(order=2, bandwidth_hz=80.0, zeta=0.2)
    w, z, u_max = sp.omega, sp.zeta, sp.u_max
    dt = 1e-5

    def f_cmd(u_cmd):
        def f(x):
            return np.array(rp.spool_second_order_deriv(x[0], x[1], u_cmd, w, z, u_max))

        return f

    # small step: linear second-order response, overshoot exp(-pi z / sqrt(1 - z^2))
    traj = _rk4(f_cmd(1.0), np.array([0.0, 0.0]), dt, 20000)
    assert traj[:, 0].max() - 1.0 == pytest.approx(
        math.exp(-math.pi * z / math.sqrt(1 - z * z)), rel=1e-3
    )
    assert traj[-1, 0] == pytest.approx(1.0, abs=1e-6)
    # a step that would overshoot the limit stays at or below u_max (up to one step's travel)
    traj = _rk4(f_cmd(9.5), np.array([0.0, 0.0]), dt, 20000)
    vmax = np.abs(traj[:, 1]).max()
    assert traj[:, 0].max() <= u_max + vmax * dt
    assert traj[-1, 0] == pytest.approx(9.5, abs=1e-3)
    # packed form agrees with the direct functions
    assert sp.deriv(1.0, 2.0, 3.0) == rp.spool_second_order_deriv(1.0, 2.0, 3.0, w, z, u_max)
    sp1 = rp.SpoolDynamics(order=1, bandwidth_hz=80.0)
    assert sp1.deriv(1.0, 2.0, 3.0) == (rp.spool_first_order_deriv(1.0, 3.0, sp1.tau, 10.0), 0.0)


# ----------------------------------------------------------------------------- friction
FR = rp.Friction(
    coulomb=200.0, static=300.0, stribeck_velocity=0.01, viscous=50.0, smoothing_velocity=1e-6
)


def _f(v, fr=FR):
    return rp.friction_force(
        v, fr.coulomb, fr.static, fr.stribeck_velocity, fr.viscous, fr.smoothing_velocity
    )


def test_friction_is_odd():
    for v in np.concatenate([np.logspace(-8, 1, 50), [0.0]]):
        assert _f(-v) == -_f(v)


def test_friction_tends_to_coulomb_plus_viscous():
    for v in (0.2, 0.5, 1.0, 3.0):  # |v| >> v_s = 0.01
        assert _f(v) == pytest.approx(FR.coulomb + FR.viscous * v, rel=1e-12)
        assert _f(-v) == pytest.approx(-FR.coulomb - FR.viscous * v, rel=1e-12)


def test_friction_equals_static_near_zero_plus():
    v = 20.0 * FR.smoothing_velocity  # tanh(20) = 1 - 8e-18, exp(-(v/vs)^2) = 1 - 4e-6
    assert _f(v) == pytest.approx(FR.static, rel=1e-5)
    assert _f(0.0) == 0.0
    # plain Coulomb + viscous when F_s = F_c
    plain = rp.Friction(coulomb=200.0, viscous=50.0, smoothing_velocity=1e-6)
    assert plain.static == plain.coulomb
    for v in (2e-5, 1e-3, 0.5):
        assert plain.force(v) == pytest.approx(200.0 + 50.0 * v, rel=1e-12)


# ----------------------------------------------------------------------------- end stops
def test_end_stop_force():
    es = rp.EndStops(x_min=-0.05, x_max=0.05, stiffness=1e8, damping=1e4)
    for x in np.linspace(-0.05, 0.05, 101):
        for v in (-1.0, 0.0, 1.0):
            assert es.force(x, v) == 0.0
    assert es.force(0.051, 0.0) == pytest.approx(1e8 * 0.001)
    assert es.force(0.051, 0.1) == pytest.approx(1e8 * 0.001 + 1e4 * 0.1)
    assert es.force(-0.051, 0.0) == pytest.approx(-1e8 * 0.001)
    # a stop pushes but never pulls: moving away fast, the damper term is clipped
    assert es.force(0.0501, -10.0) == 0.0
    assert es.force(-0.0501, 10.0) == 0.0
    assert rp.end_stop_force(0.06, 0.0, -0.05, 0.05, 1e8, 1e4) == es.force(0.06, 0.0)


# ----------------------------------------------------------------------------- parameters
def test_parameter_packing():
    """Plant.pack writes the two-chamber, spool and friction parameters at their slots."""
    from ehss.core import layout as L

    plant = Plant(input="valve", model="two_chamber", friction=FR,
                  spool=rp.SpoolDynamics(order=2, bandwidth_hz=100.0, zeta=0.5))
    P = np.zeros(L.NP)
    I = np.zeros(L.NI, dtype=np.int64)
    plant.pack(P, I)
    assert P[L.P_V0] == V0 and P[L.P_PR] == 0.0
    assert P[L.P_SP_W] == pytest.approx(2 * math.pi * 100) and P[L.P_SP_Z] == 0.5
    assert P[L.P_SP_TAU] == pytest.approx(1.0 / (2 * math.pi * 100)) and I[L.I_SPOOL] == 2
    assert P[L.P_FS] == 300.0 and P[L.P_FVS] == 1e-6 and I[L.I_FRICTION] == 1
    assert rp.friction_force(0.1, P[L.P_FC], P[L.P_FS], P[L.P_FSV], P[L.P_FV],
                             P[L.P_FVS]) == FR.force(0.1)
    assert I[L.I_PLANT] == L.PLANT_TWO_CHAMBER


@pytest.mark.parametrize(
    ("make", "field"),
    [
        (lambda: rp.TwoChamberParameters(V0=0.0), "V0"),
        (lambda: rp.TwoChamberParameters(p_r=-1.0), "p_r"),
        (lambda: rp.TwoChamberParameters(C_el=math.nan), "C_el"),
        (lambda: rp.TwoChamberParameters().resolved_V0(None), "V0"),
        (lambda: rp.SpoolDynamics(order=3), "order"),
        (lambda: rp.SpoolDynamics(bandwidth_hz=0.0), "bandwidth_hz"),
        (lambda: rp.SpoolDynamics(zeta=-0.1), "zeta"),
        (lambda: rp.Friction(coulomb=-1.0), "coulomb"),
        (lambda: rp.Friction(coulomb=100.0, static=50.0), "static"),
        (lambda: rp.Friction(coulomb=100.0, stribeck_velocity=0.0), "stribeck_velocity"),
        (lambda: rp.Friction(coulomb=100.0, smoothing_velocity=math.inf), "smoothing_velocity"),
        (lambda: rp.Friction(coulomb=100.0, viscous=-1.0), "viscous"),
        (lambda: rp.EndStops(x_min=0.1, x_max=-0.1), "x_min"),
        (lambda: rp.EndStops(x_min=-0.1, x_max=0.1, stiffness=0.0), "stiffness"),
        (lambda: rp.EndStops(x_min=-0.1, x_max=0.1, damping=-1.0), "damping"),
    ],
)
def test_validation_names_the_field(make, field):
    with pytest.raises(ParameterError) as e:
        make()
    assert e.value.field == field
