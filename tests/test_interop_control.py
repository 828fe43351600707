"""The python-control bridge (:mod:`ehss.interop.control`): the valve's small-signal
coefficients, the linearised plant (5) against its closed form, the nonlinear IOSystem against
the linear model and against ``ehss.simulate``, the P loop's margins, the Bode helper, and the
optional import."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

ct = pytest.importorskip("control")

import ehss  # noqa: E402
from ehss.errors import ParameterError  # noqa: E402
from ehss.interop import control as ic  # noqa: E402
from ehss.plant.parameters import HydraulicParameters  # noqa: E402
from ehss.plant.valve import flow_from_voltage  # noqa: E402

P = HydraulicParameters.table1()
#: absolute tolerances of solve_ivp per state (x1 [m], x2 [m/s], x3 [Pa]): the states differ
#: by ten orders of magnitude, so scipy's scalar default would be meaningless.
ATOL = [1e-13, 1e-11, 1e-5]
IVP = {"rtol": 1e-10, "atol": ATOL}


def _thetas(p, K_c=0.0):
    """theta_1..theta_4' of (5) from the physical fields, written out independently of
    HydraulicParameters.theta*."""
    th1 = p.A_p / p.m
    th2 = p.B_p / p.m
    th3 = 4.0 * p.A_p * p.beta_e / p.V_t
    th4 = 4.0 * p.C_il * p.beta_e / p.V_t + 4.0 * p.beta_e / p.V_t * K_c
    return th1, th2, th3, th4


# ------------------------------------------------------------------------- optional import
@pytest.fixture(scope="module")
def import_probe():
    code = (
        "import json, sys\n"
        "import ehss, ehss.interop\n"
        "out = {'after_import_ehss': 'control' in sys.modules}\n"
        "sys.modules['control'] = None  # python-control not installed\n"
        "try:\n"
        "    import ehss.interop.control\n"
        "    out['error'] = None\n"
        "except ImportError as e:\n"
        "    out['error'] = str(e)\n"
        "print(json.dumps(out))\n"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, check=True)
    return json.loads(run.stdout.strip().splitlines()[-1])


def test_import_ehss_does_not_import_control(import_probe):
    assert import_probe["after_import_ehss"] is False


def test_missing_control_raises_one_line_install_hint(import_probe):
    msg = import_probe["error"]
    assert msg is not None, "importing the bridge without python-control must fail"
    assert "pip install ehss[control]" in msg and "dev" in msg
    assert "\n" not in msg


# ------------------------------------------------------------------------- the valve (3)-(4)
@pytest.mark.parametrize("u0, p_L0", [
    (0.0, 0.0), (0.0, 2e6), (0.0, -3e6), (3.0, 2e5), (-3.0, 2e5), (-7.5, -4e6), (9.0, 5e6),
])
def test_valve_coefficients_match_central_differences_of_the_compiled_valve(u0, p_L0):
    K_q, K_c = ic.valve_coefficients(P, u0, p_L0)

    def Q(u, pl):
        return flow_from_voltage(u, pl, P.p_s, P.Q_r, P.u_max, P.dp_r)

    hu, hp = 1e-4, 1e3  # [V], [Pa]
    fd_q = (Q(u0 + hu, p_L0) - Q(u0 - hu, p_L0)) / (2 * hu)
    fd_c = -(Q(u0, p_L0 + hp) - Q(u0, p_L0 - hp)) / (2 * hp)
    assert K_q == pytest.approx(fd_q, rel=1e-6)
    if u0 == 0.0:  # null of the critically lapped valve (3): no flow, whatever p_L
        assert K_c == 0.0 and fd_c == 0.0
    else:
        assert K_c > 0.0
        assert K_c == pytest.approx(fd_c, rel=1e-6)


def test_valve_coefficients_refuse_saturation_and_a_blocked_edge():
    with pytest.raises(ParameterError, match="saturation"):
        ic.valve_coefficients(P, P.u_max, 0.0)
    with pytest.raises(ParameterError, match="supply pressure"):
        ic.valve_coefficients(P, 1.0, P.p_s)


# ------------------------------------------------------------------------- poles, closed form
def _cases():
    op = ic.operating_point(P, x2_0=0.05)
    op2 = ic.operating_point(P, x2_0=-0.1, F_L=2000.0)
    return [
        ("null", {}, 0.0),
        ("moving 0.05 m/s", {"u0": op.u0, "p_L0": op.p_L0, "x2_0": op.x2_0},
         ic.valve_coefficients(P, op.u0, op.p_L0)[1]),
        ("-0.1 m/s, 2 kN", {"u0": op2.u0, "p_L0": op2.p_L0, "x2_0": op2.x2_0},
         ic.valve_coefficients(P, op2.u0, op2.p_L0)[1]),
        ("null, leakage K_c", {"K_c": 2e-11}, 2e-11),
    ]


CASES = _cases()


@pytest.mark.parametrize("label, kwargs, K_c", CASES, ids=[c[0] for c in CASES])
def test_poles_match_roots_of_the_characteristic_polynomial(label, kwargs, K_c):
    """Poles of the linearised (5) against numpy.roots of s (s^2 + (theta_2 + theta_4') s +
    theta_1 theta_3 + theta_2 theta_4'), each error relative to max(|pole|, omega_n)."""
    sys_ = ic.linearize(P, **kwargs)
    th1, th2, th3, th4 = _thetas(P, K_c)
    ref = np.roots([1.0, th2 + th4, th1 * th3 + th2 * th4, 0.0])
    got = sys_.poles()
    key = lambda z: (round(z.imag, 6), z.real)  # noqa: E731
    ref, got = sorted(ref, key=key), sorted(got, key=key)
    wn = math.sqrt(th1 * th3 + th2 * th4)
    err = max(abs(g - r) / max(abs(r), wn) for g, r in zip(got, ref, strict=True))
    assert err <= 1e-9, (label, err)
    if K_c:  # the valve's K_c term is in the model (and matters: theta_5 K_c vs theta_4)
        assert sys_.A[2, 2] == pytest.approx(-th4, rel=1e-12)


def test_undamped_pair_is_the_closed_form_hydraulic_natural_frequency():
    """B_p = C_il = K_c = 0 (B_p = 1e-30 N s/m: HydraulicParameters requires B_p > 0; its
    effect on the imaginary part is (theta_2/(2 omega_h))^2 ~ 1e-71): the complex pair is
    +-j sqrt(4 beta_e A_p^2/(V_t m))."""
    p = HydraulicParameters(B_p=1e-30, C_il=0.0)
    closed = math.sqrt(4.0 * p.beta_e * p.A_p**2 / (p.V_t * p.m))
    poles = ic.linearize(p).poles()
    pair = [z for z in poles if abs(z.imag) > 0]
    assert len(pair) == 2
    for z in pair:
        assert abs(abs(z.imag) - closed) <= 1e-9 * closed
        assert abs(z.real) <= 1e-9 * closed
    mode = ic.hydraulic_natural_frequency(p)
    assert mode.omega_h == pytest.approx(closed, rel=1e-14)
    assert mode.omega_n == pytest.approx(closed, rel=1e-9)
    assert abs(mode.zeta) <= 1e-9


def test_damping_ratio_of_the_linearised_pair():
    th1, th2, th3, th4 = _thetas(P)
    mode = ic.hydraulic_natural_frequency(P)
    closed = math.sqrt(4.0 * P.beta_e * P.A_p**2 / (P.V_t * P.m))
    assert mode.omega_h == pytest.approx(closed, rel=1e-14)
    assert P.natural_frequency == pytest.approx(closed, rel=1e-14)
    wn = math.sqrt(th1 * th3 + th2 * th4)
    assert mode.omega_n == pytest.approx(wn, rel=1e-9)
    assert mode.zeta == pytest.approx((th2 + th4) / (2.0 * wn), rel=1e-9)
    assert 0.04 < mode.zeta < 0.05  # Table 1's lightly damped cylinder
    # the valve's K_c at a moving operating point adds damping
    op = ic.operating_point(P, x2_0=0.05)
    moving = ic.hydraulic_natural_frequency(P, u0=op.u0, p_L0=op.p_L0, x2_0=op.x2_0)
    assert moving.zeta > 2.0 * mode.zeta


# ------------------------------------------------------------------------- named signals, checks
def test_named_states_inputs_and_outputs():
    lin = ic.linearize(P, outputs=("x3", "x1", "Q_L"))
    assert lin.state_labels == ["x1", "x2", "x3"]
    assert lin.input_labels == ["u"]
    assert lin.output_labels == ["x3", "x1", "Q_L"]
    assert lin.name == "ehss_plant_lin"
    K_q, _ = ic.valve_coefficients(P)
    np.testing.assert_array_equal(lin.C, [[0, 0, 1], [1, 0, 0], [0, 0, 0]])
    np.testing.assert_array_equal(lin.D, [[0], [0], [K_q]])
    flow = ic.linearize(P, input="flow", load_force=True, outputs="x2")
    assert flow.input_labels == ["Q_L", "F_L"]
    assert flow.output_labels == ["x2"]
    np.testing.assert_allclose(flow.B, [[0, 0], [0, -1 / P.m], [P.theta5, 0]], rtol=1e-15)
    nl = ic.plant_iosystem(P, outputs=("x1", "Q_L"), load_force=True)
    assert isinstance(nl, ct.NonlinearIOSystem)
    assert nl.state_labels == ["x1", "x2", "x3"]
    assert nl.input_labels == ["u", "F_L"]
    assert nl.output_labels == ["x1", "Q_L"]
    for bad in ({"outputs": ("x4",)}, {"outputs": ()}, {"outputs": ("x1", "x1")},
                {"input": "pressure"}):
        with pytest.raises(ParameterError):
            ic.linearize(P, **bad)
        with pytest.raises(ParameterError):
            ic.plant_iosystem(P, **bad)


def test_operating_point_and_equilibrium_check():
    with pytest.raises(ParameterError, match="not stationary"):
        ic.linearize(P, u0=1.0)  # the piston would accelerate: Q_L > 0 at rest
    with pytest.raises(ParameterError, match="not stationary"):
        ic.linearize(P, p_L0=1e6)  # the leakage C_il p_L0 would bleed the pressure at u0 = 0
    ic.linearize(P, u0=1.0, check_equilibrium=False)
    op = ic.operating_point(P, x2_0=0.0, F_L=1880.0)  # a load held at rest by 1 MPa
    assert op.p_L0 == pytest.approx(1e6, rel=1e-12)
    assert op.Q_L0 == pytest.approx(P.C_il * 1e6, rel=1e-12) and op.u0 > 0.0
    ic.linearize(P, u0=op.u0, p_L0=op.p_L0, x2_0=op.x2_0)
    moving = ic.operating_point(P, x2_0=0.05)
    assert moving.p_L0 == pytest.approx(P.B_p * 0.05 / P.A_p, rel=1e-12)
    assert flow_from_voltage(moving.u0, moving.p_L0, P.p_s, P.Q_r, P.u_max, P.dp_r) == (
        pytest.approx(P.A_p * 0.05 + P.C_il * moving.p_L0, rel=1e-12))
    with pytest.raises(ParameterError, match="saturation"):
        ic.operating_point(P, x2_0=1.0)  # 1.9e-3 m^3/s: beyond the 30 L/min valve
    with pytest.raises(ParameterError, match="input='flow'"):
        ic.linearize(P, input="flow", u0=1.0)
    with pytest.raises(ParameterError, match="input='flow'"):
        ic.linearize(P, input="flow", K_c=1e-12)


# ------------------------------------------------------------------------- nonlinear vs linear
@pytest.mark.parametrize("x2_0", [0.0, 0.05], ids=["null", "moving"])
def test_nonlinear_small_step_matches_the_linear_step(x2_0):
    """A valve-voltage step du on the NonlinearIOSystem (at a stationary point) against the
    StateSpace's response to du: the error is the valve's second-order term, so it is within
    1 % of each state's peak deviation at du = 0.02 V (p_L moves by <= 20 kPa, 0.25 % of p_s)
    and shrinks tenfold (8x-12x) with du (the linear model is exact to first order). With
    K_c = 0 instead of the valve's K_c at the moving point the error stays at ~40 %."""
    op = ic.operating_point(P, x2_0=x2_0)
    T = np.linspace(0.0, 0.2, 2001)
    nl = ic.plant_iosystem(P, outputs=("x1", "x2", "x3"))
    x0 = np.array([0.0, x2_0, op.p_L0])

    def rel_error(du, K_c=None):
        lin = ic.linearize(P, u0=op.u0, p_L0=op.p_L0, x2_0=x2_0, outputs=("x1", "x2", "x3"),
                           K_c=K_c)
        rn = ct.input_output_response(nl, T, np.full(T.shape, op.u0 + du), x0,
                                      solve_ivp_kwargs=IVP)
        rl = ct.forced_response(lin, T, np.full(T.shape, du))
        dev = rn.outputs - (x0[:, None] + np.outer([x2_0, 0.0, 0.0], T))
        return np.max(np.abs(dev - rl.outputs), axis=1) / np.max(np.abs(rl.outputs), axis=1)

    big, small = rel_error(0.02), rel_error(0.002)
    assert np.all(big < 1e-2), big
    assert np.all((big / small > 8.0) & (big / small < 12.0)), big / small
    if x2_0:
        wrong = rel_error(0.002, K_c=0.0)
        assert np.all(wrong > 10 * small) and wrong[2] > 0.1, wrong


# ------------------------------------------------------------------------- against ehss.simulate
def _open_loop_run(amplitude):
    """ehss.simulate, open loop through the valve: PID with only the velocity feed-forward,
    Q_L = A_p y_d-dot, y_d = amplitude sin(2 pi 5 t); (4) turns it into the voltage u the
    logged run records (every RK4 step, dt = 10 us), (3) delivers the flow."""
    scenario = ehss.Scenario(
        plant=ehss.Plant(params=P, input="valve"), reference=ehss.Sine(amplitude, 5.0),
        controller=ehss.PID(kp=0.0, ki=0.0, kd=0.0, kff=1.0),
        sim=ehss.SimSettings(duration=0.2, dt=1e-5, log_rate=None))
    r = ehss.simulate(scenario)
    assert r.status == "ok"
    return r["t"], r["u"], np.array([r["x1"], r["x2"], r["x3"]])


def test_small_signal_simulate_against_the_linear_and_the_nonlinear_model():
    """The logged valve voltage of an open-loop ehss.simulate run drives (a) the StateSpace by
    control.forced_response and (b) the NonlinearIOSystem by control.input_output_response.
    (b) is the same nonlinear model: it agrees to 1e-6 of each state's peak (RK4 at 10 us
    against RK45 at rtol 1e-10, input interpolated linearly between steps). (a) differs by the
    valve's nonlinearity, |dQ/Q| ~ |p_L|/(2 p_s), amplified by the lightly damped resonance
    (zeta = 0.044) over the run: within 3 max|p_L|/p_s of each peak (1e-5 m at 5 Hz: p_L <=
    19 kPa, tolerance 0.7 %), and tenfold smaller at a tenth of the amplitude."""
    lin = ic.linearize(P, outputs=("x1", "x2", "x3"))
    nl = ic.plant_iosystem(P, outputs=("x1", "x2", "x3"))
    errors = []
    for amplitude in (1e-5, 1e-6):
        t, u, X = _open_loop_run(amplitude)
        peak = np.max(np.abs(X), axis=1)
        rl = ct.forced_response(lin, t, u)
        err_lin = np.max(np.abs(rl.outputs - X), axis=1) / peak
        tol = 3.0 * peak[2] / P.p_s
        assert np.all(err_lin < tol), (amplitude, err_lin, tol)
        errors.append(err_lin)
        if amplitude == 1e-5:
            assert peak[2] > 1e4  # the run does move the pressure (not a trivial comparison)
            rn = ct.input_output_response(nl, t, u, [0.0, 0.0, 0.0], solve_ivp_kwargs=IVP)
            err_nl = np.max(np.abs(rn.outputs - X), axis=1) / peak
            assert np.all(err_nl < 1e-6), err_nl
    ratio = errors[0] / errors[1]
    assert np.all((ratio > 8.0) & (ratio < 12.0)), ratio


def test_p_loop_margins_and_closed_loop_against_simulate():
    """A P controller on the load flow, Q_L = k_p (y_d - x1), k_p = A_p * 10 rad/s (the PID's
    default): the gain margin of k_p G(s), G = x1/Q_L of the flow-input model, is the Routh
    bound (theta_2 + theta_4)(theta_1 theta_3 + theta_2 theta_4)/(k_p theta_1 theta_5) at
    w_pc = sqrt(theta_1 theta_3 + theta_2 theta_4); control.feedback(k_p G, 1) driven by y_d
    matches ehss.simulate of the same loop to 1e-7 of the peak (both are the linear (5))."""
    kp = P.A_p * 10.0
    G = ic.linearize(P, input="flow")
    m = ic.margins(kp * G)
    th1, th2, th3, th4 = _thetas(P)
    assert m.gm == pytest.approx((th2 + th4) * (th1 * th3 + th2 * th4) / (kp * th1 * P.theta5),
                                 rel=1e-9)
    assert m.w_pc == pytest.approx(math.sqrt(th1 * th3 + th2 * th4), rel=1e-9)
    assert 0.0 < m.pm < 180.0 and m.w_gc > 0.0
    scenario = ehss.Scenario(
        plant=ehss.Plant(params=P, input="flow"), reference=ehss.Sine(1e-3, 2.0),
        controller=ehss.PID(kp=kp, ki=0.0, kd=0.0, kff=0.0),
        sim=ehss.SimSettings(duration=0.3, dt=1e-5, log_rate=None))
    r = ehss.simulate(scenario)
    closed = ct.feedback(kp * G, 1)
    resp = ct.forced_response(closed, r["t"], r["y_d"])
    x1 = np.asarray(r["x1"])
    err = np.max(np.abs(resp.outputs - x1)) / np.max(np.abs(x1))
    assert err < 1e-7, err


# ------------------------------------------------------------------------- Bode helper, docs
def test_bode_figure_is_headless_and_saved(tmp_path):
    import matplotlib.pyplot as plt

    before = plt.get_fignums()
    G = ic.linearize(P, input="flow")
    omega = np.logspace(0, 4, 200)
    fig = ic.bode(P.A_p * 10.0 * G, tmp_path / "bode.png", omega=omega, display_margins=True)
    assert plt.get_fignums() == before  # no pyplot figure left open
    assert (tmp_path / "bode.png").stat().st_size > 10_000
    mag_ax = fig.axes[0]
    w, mag = mag_ax.lines[0].get_data()
    expected = np.abs(ct.frequency_response(P.A_p * 10.0 * G, omega).complex).ravel()
    np.testing.assert_allclose(w, omega)
    np.testing.assert_allclose(mag, expected, rtol=1e-12)


def test_module_docstring_example_runs():
    import doctest

    result = doctest.testmod(ic)
    assert result.attempted > 0 and result.failed == 0
