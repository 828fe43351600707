"""The closed loop as python-control systems (:mod:`ehss.interop.control`, issue 29): the
interconnection against the kernel's compiled loop, the linearised loop against the closed-form
backstepping error dynamics, the ESMO's linearised error dynamics against the linear part of
(29), input_output_response against ehss.simulate, the linear step against the nonlinear one,
and the margins."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

ct = pytest.importorskip("control")

import ehss  # noqa: E402
from ehss.core import layout as L  # noqa: E402
from ehss.errors import ParameterError  # noqa: E402
from ehss.interop import control as ic  # noqa: E402
from ehss.plant.parameters import HydraulicParameters  # noqa: E402
from ehss.simulation.family import closed_loop_function  # noqa: E402

sys.path.insert(0, str(Path(__file__).parents[1] / "examples"))
from custom_controller import SlidingMode  # noqa: E402

P = HydraulicParameters.table1()
TH1 = P.A_p / P.m  # theta_1 of (5), written out


def _scenarios():
    return {
        "BC": ehss.paper_setup("BC"),
        "ESMO-OCNCS": ehss.paper_setup("ESMO-OCNCS"),
        "ESMO-RABC": ehss.paper_setup("ESMO-RABC"),
        "OCNCS filter valve": ehss.paper_setup("OCNCS", derivative="filter").replace(
            plant=ehss.Plant(input="valve")),
        "SlidingMode ESO": ehss.Scenario(controller=SlidingMode(use_estimates=True),
                                         observer=ehss.ESO()),
        "PID ESMOSign": ehss.Scenario(controller=ehss.PID(), observer=ehss.ESMOSign()),
        "BC fed the ESMO": ehss.Scenario(controller=ehss.BC(feed="observer"),
                                         observer=ehss.ESMO.paper_simulation()),
    }


SCENARIOS = _scenarios()


# ------------------------------------------------------------------------- the interconnection
@pytest.mark.parametrize("label", list(SCENARIOS))
def test_interconnected_rhs_is_the_kernels_closed_loop(label):
    """At perturbed states and random times the interconnection's x-dot equals the kernel's
    compiled closed loop (``ehss.simulation.family.closed_loop_function``, what the stiff
    integrator runs) bit for bit: the same laws, wired the same way."""
    sc = SCENARIOS[label]
    loop = ic.closed_loop(sc)
    f, x0, n = closed_loop_function(sc)
    rng = np.random.default_rng(29)
    rows = ic.loop_state(sc, np.arange(L.NX, dtype=float)).astype(int)
    loop._update_params({})
    for _ in range(4):
        t = float(rng.uniform(0.0, 1.0))
        x = ic.loop_state(sc)
        x = x * (1.0 + 1e-3 * rng.standard_normal(x.size)) + 1e-6 * rng.standard_normal(x.size)
        X = ic.kernel_state(sc, x)
        U = ic.exogenous_inputs(sc, [t], loop)[:, 0]
        full = np.zeros(L.NX)
        full[:n] = f(t, X[:n])
        np.testing.assert_array_equal(loop._rhs(t, x, U), full[rows])


def test_named_inputs_outputs_states_and_params():
    sc = SCENARIOS["ESMO-RABC"]
    c = ic.controller_iosystem(sc)
    assert c.input_labels == ["x1", "x2", "x3", "Delta_hat1", "Delta_hat2", "Delta_hat1_rate",
                              "yd", "dyd", "ddyd", "dddyd"]
    assert c.state_labels == ["theta_hat2", "theta_hat3", "theta_hat4"]
    assert c.output_labels[:3] == ["Q_L", "z1", "z2"] and "barrier" in c.output_labels
    assert c.params["k1"] == 130.0 and c.params["kb"] == 0.001
    o = ic.observer_iosystem(sc)
    assert o.state_labels == ["x_hat1", "x_hat2", "x_hat3", "Delta_hat1", "Delta_hat2"]
    assert o.input_labels == ["y1", "y2", "y3", "Q_L"]
    assert o.params["L5"] == 4e9
    loop = ic.closed_loop(sc)
    assert loop.input_labels == list(ic.REFERENCE) + list(ic.DISTURBANCES)
    smc = ic.controller_iosystem(SCENARIOS["SlidingMode ESO"])
    assert "s" in smc.output_labels and smc.params["lam"] == 300.0
    with pytest.raises(ParameterError, match="not an ODE"):
        ic.closed_loop(ehss.paper_setup("BC", derivative="simulink"))
    with pytest.raises(ParameterError, match="unknown output"):
        ic.closed_loop(sc, outputs=["x9"])


def test_params_override_is_the_controller_with_that_gain():
    """``params={'k1': ...}`` at evaluation time gives the law of the controller built with that
    gain (P repacked from a validated copy), and leaves the default one alone afterwards."""
    sc = SCENARIOS["BC"]
    c = ic.controller_iosystem(sc)
    u = np.array([0.0102, 0.05, 1e6, 0.01, 0.06, 0.0, 0.0])
    other = ic.controller_iosystem(sc.replace(controller=sc.controller.__class__(
        k1=100.0, k2=300.0, k3=300.0)))
    q_other = other.output(0.0, [], u)[0]
    assert c.output(0.0, [], u, params={"k1": 100.0})[0] == q_other
    assert c.output(0.0, [], u)[0] != q_other


# ------------------------------------------------------------------------- linearisation
def _design(k1, k2, k3, b):
    """Backstepping error dynamics in z = (z1, z2, z3), written out: z1' = -k1 z1 + z2,
    z2' = -b z1 - k2 z2 + theta_1 z3, z3' = -theta_1 z2 - k3 z3 (b = 1 for the BC; the OCNCS
    linearised at z1 = 0: k1 -> k1 k_b^2 and b = 1/k_b^2, the barrier's slope)."""
    return np.array([[-k1, 1.0, 0.0], [-b, -k2, TH1], [0.0, -TH1, -k3]])


@pytest.mark.parametrize("name", ["BC", "OCNCS"])
def test_equilibrium_poles_are_the_backstepping_design(name):
    """About the equilibrium the loop (x-coordinates, numerical Jacobian of the compiled laws)
    has the poles of the designed z-dynamics (a similarity away), to 1e-8 of each |pole|; for
    the OCNCS the barrier of (31) sets them: k_1 k_b^2 = 2e-4 1/s and 1/k_b^2 = 1e6 1/s^2."""
    sc = ehss.paper_setup(name)
    c = sc.controller
    kb = c.kb
    Az = (_design(c.k1, c.k2, c.k3, 1.0) if name == "BC"
          else _design(c.k1 * kb**2, c.k2, c.k3, 1.0 / kb**2))
    lin = ic.linearize_loop(sc)
    assert lin.state_labels == ["plant_x1", "plant_x2", "plant_x3"]
    ref = np.sort_complex(np.linalg.eigvals(Az))
    got = np.sort_complex(lin.poles())
    assert np.all(np.abs(got - ref) <= 1e-8 * np.abs(ref)), (got, ref)


@pytest.mark.parametrize("preset", ["paper_simulation", "paper_rabc"])
def test_esmo_linearised_error_dynamics_match_the_linear_part_of_29(preset):
    """The ESMO's error dynamics, linearised numerically through its compiled injections at the
    equilibrium, against the roots of the closed-form characteristic polynomial of the linear
    part of (29) (:func:`esmo_characteristic_polynomial`, checked here against the closed-form
    matrix): each eigenvalue to 1e-7 of its modulus. The eigenvalues span -200 to -1.8e11 1/s
    (simulation gains) and a pair at 1.55e7 rad/s with zeta = 0.002 (the RABC's gains)."""
    esmo = getattr(ehss.ESMO, preset)()
    sc = ehss.paper_setup("ESMO-OCNCS").replace(observer=esmo)
    poly = ic.esmo_characteristic_polynomial(esmo, P)
    ref = np.sort_complex(np.roots(poly))
    mat = np.sort_complex(np.linalg.eigvals(ic.esmo_linear_error_matrix(esmo, P)))
    assert np.all(np.abs(mat - ref) <= 1e-9 * np.abs(ref))
    err = ic.observer_error_dynamics(sc)
    assert err.state_labels[0] == "e_x_hat1"
    got = np.sort_complex(err.poles())
    assert np.all(np.abs(got - ref) <= 1e-7 * np.abs(ref)), (got, ref)
    # separation: the error dynamics are a block of the whole loop (Q_L reaches both the plant
    # and the observer), so the loop's poles contain them (those away from the tracking poles)
    loop_poles = ic.linearize_loop(sc).poles()
    for r in ref:
        if np.min(np.abs(r - np.array([-200.0, -1000.0]))) > 50.0:
            assert np.min(np.abs(loop_poles - r)) <= 1e-6 * abs(r), r


def test_margins_against_python_control_and_the_gain_margin_is_marginal():
    """For the BC's loop (three states, well conditioned) the phase margin and crossover agree
    with control.stability_margins; for the ESMO-OCNCS's loop the gain margin gm < 1 (a lower
    margin: the estimates give the loop integral-like gain) puts a closed-loop pole of
    feedback(gm L) on the imaginary axis at w_pc (to 1e-4 of w_pc: the loop's states span
    eleven decades, and ``control.feedback`` forms the closed loop unbalanced)."""
    Lb = ic.loop_transfer(ehss.paper_setup("BC"))
    m = ic.loop_margins(Lb)
    _, pm, _, _, wgc, _ = ct.stability_margins(Lb)
    assert m.pm == pytest.approx(pm, rel=1e-9) and m.w_gc == pytest.approx(wgc, rel=1e-9)
    assert m.dm == pytest.approx(np.radians(m.pm) / m.w_gc, rel=1e-12)
    Le = ic.loop_transfer(ehss.paper_setup("ESMO-OCNCS"))
    me = ic.loop_margins(Le)
    assert 0.0 < me.gm < 1.0
    cl = ct.feedback(me.gm * Le, 1)
    near = min(cl.poles(), key=lambda p: abs(p - 1j * me.w_pc))
    assert abs(near.real) <= 1e-4 * me.w_pc and abs(near.imag - me.w_pc) <= 1e-4 * me.w_pc


# ------------------------------------------------------------------------- against ehss.simulate
def test_input_output_response_equals_simulate_bc():
    """The BC's interconnection by control.input_output_response (RK45 at rtol 1e-10, the
    exogenous signals sampled every 10 us and interpolated linearly) against ehss.simulate
    (RK4 at 1 us, the law at every stage) over 20 ms: x1 to 1e-9 of its peak deviation
    from y_d's start, x2 and x3 to 1e-7 of their peaks (RK4's error at 1 us and the input
    interpolation, both far below)."""
    sc = ehss.paper_setup("BC", sim=ehss.SimSettings(duration=0.02, dt=1e-6, log_rate=1e5))
    r = ehss.simulate(sc)
    T = np.asarray(r["t"])
    loop = ic.closed_loop(sc, outputs=["x1", "x2", "x3"])
    U = ic.exogenous_inputs(sc, T, loop)
    resp = ct.input_output_response(loop, T, U, ic.loop_state(sc), solve_ivp_kwargs={
        "rtol": 1e-10, "atol": [1e-14, 1e-12, 1e-4]})
    for i, n in enumerate(("x1", "x2", "x3")):
        sim = np.asarray(r[n])
        peak = np.max(np.abs(sim - (sim[0] if n == "x1" else 0.0)))
        err = np.max(np.abs(resp.outputs[i] - sim)) / peak
        assert err < (1e-9 if n == "x1" else 1e-7), (n, err)


def test_input_output_response_equals_simulate_esmo_ocncs():
    """The ESMO-OCNCS (observer eigenvalues down to -1.8e11 1/s: stiff) by
    input_output_response with scipy's Radau against ehss.simulate with its Radau IIA
    (method='radau'), both at rtol 1e-9, over 5 ms: every state within 1e-6 of its peak."""
    sim = ehss.SimSettings(duration=0.005, dt=1e-5, log_rate=2e4, method="radau", rtol=1e-9)
    sc = ehss.paper_setup("ESMO-OCNCS", sim=sim)
    r = ehss.simulate(sc)
    T = np.asarray(r["t"])
    names = ["x1", "x2", "x3", "x_hat1", "x_hat2", "x_hat3", "Delta_hat1", "Delta_hat2"]
    loop = ic.closed_loop(sc, outputs=names)
    U = ic.exogenous_inputs(sc, T, loop)
    scale = np.array([1e-2, 1e-1, 1e6, 1e-2, 1e-1, 1e6, 1.0, 1e9])
    resp = ct.input_output_response(loop, T, U, ic.loop_state(sc), solve_ivp_method="Radau",
                                    solve_ivp_kwargs={"rtol": 1e-9, "atol": 1e-9 * scale})
    for i, n in enumerate(names):
        s = np.asarray(r[n])
        peak = max(np.max(np.abs(s - s[0])), 1e-12 * scale[i])
        err = np.max(np.abs(resp.outputs[i] - s)) / peak
        assert err < 1e-6, (n, err)


# ------------------------------------------------------------------------- linear vs nonlinear
def test_linear_step_matches_the_nonlinear_step_ocncs():
    """A step of y_d by a about the equilibrium (derivatives zero), the OCNCS loop nonlinear
    (input_output_response) against its linearisation (forced_response): the difference is the
    barrier's cubic term, (z_1/k_b)^2 relative, so within 2 % of the peak response at a = k_b/10
    and a hundredfold (70x-130x) smaller at a = k_b/100."""
    sc = ehss.paper_setup("OCNCS")
    kb = sc.controller.kb
    loop = ic.closed_loop(sc, outputs=["x1"])
    lin = ic.linearize_loop(sc, outputs=["x1"])
    pt = ic.loop_operating_point(sc)
    T = np.linspace(0.0, 0.04, 801)

    def rel(a):
        U = np.tile(pt.u[:, None], (1, T.size))
        U[0] += a
        rn = ct.input_output_response(loop, T, U, pt.x,
                                      solve_ivp_kwargs={"rtol": 1e-11, "atol": [1e-15, 1e-13,
                                                                                 1e-5]})
        du = np.zeros((lin.ninputs, T.size))
        du[0] = a
        rl = ct.forced_response(lin, T, du)
        dn = rn.outputs[0] - pt.x[0]
        return np.max(np.abs(dn - rl.outputs[0])) / np.max(np.abs(rl.outputs[0]))

    big, small = rel(0.1 * kb), rel(0.01 * kb)
    assert big < 2e-2, big
    assert 70.0 < big / small < 130.0, big / small


def test_frozen_point_is_the_converged_trajectory():
    """``linearize_loop(scenario, t)`` linearises at the state the scenario's loop reaches at t
    (ehss's Radau IIA): the point's plant and observer states equal those ehss.simulate logs at
    t with method='radau' at the same rtol (to 1e-7 of each state's unit scale), its inputs
    are the scenario's signals at t, and the point is not an equilibrium (the reference moves)."""
    sc = ehss.paper_setup("ESMO-OCNCS")
    t = 0.05
    pt = ic.loop_operating_point(sc, t)
    r = ehss.simulate(sc.replace(sim=ehss.SimSettings(duration=t, dt=1e-5, log_rate=100.0,
                                                      method="radau", rtol=1e-9)))
    names = ["x1", "x2", "x3", "x_hat1", "x_hat2", "x_hat3", "Delta_hat1", "Delta_hat2"]
    scale = np.array([1e-2, 1e-1, 1e6, 1e-2, 1e-1, 1e6, 1.0, 1e9])
    logged = np.array([np.asarray(r[n])[-1] for n in names])
    assert np.all(np.abs(pt.x - logged) <= 1e-7 * scale), (pt.x, logged)
    np.testing.assert_array_equal(pt.u, ic.exogenous_inputs(sc, [t])[:, 0])
    assert pt.residual > 1e-3
    lin = ic.linearize_loop(sc, t, point=pt)
    assert lin.nstates == 8 and np.all(np.isfinite(lin.A))


def test_bare_eso_iosystem_is_the_design_model_plus_its_injections():
    """An Observer given alone (design model: Table 1) is a system whose x-dot is the design
    model (5) plus the ESO's bandwidth injections, written out here: v1 = 3 w e1, v2 = 3 w^2 e1,
    r1 = w^3 e1, v3 = 2 w_p e3, r2 = w_p^2 e3."""
    w, wp = 800.0, 1500.0
    o = ic.observer_iosystem(ehss.ESO(omega=w, omega_p=wp))
    assert o.params == {"omega": w, "omega_p": wp}
    x = np.array([0.011, 0.02, 2e5, 0.5, 3e7])
    y1, y2, y3, q = 0.0112, 0.0, 2.1e5, 1e-5
    e1, e3 = y1 - x[0], y3 - x[2]
    th1, th2, th3, th4, th5 = P.thetas
    ref = np.array([x[1] + 3 * w * e1,
                    th1 * x[2] - th2 * x[1] + 3 * w * w * e1 + x[3],
                    -th3 * x[1] - th4 * x[2] + th5 * q + 2 * wp * e3 + x[4],
                    w**3 * e1, wp**2 * e3])
    got = o.dynamics(0.0, x, [y1, y2, y3, q])
    np.testing.assert_allclose(got, ref, rtol=1e-13)
    out = o.output(0.0, x, [y1, y2, y3, q])
    assert out[8] == pytest.approx(w**3 * e1, rel=1e-13)  # inj_rate1
    faster = o.dynamics(0.0, x, [y1, y2, y3, q], params={"omega": 2 * w})
    assert faster[3] == pytest.approx(8 * w**3 * e1, rel=1e-13)


def test_bc_reference_channel_and_bandwidth_in_closed_form():
    """The BC's linearised channel y_d -> x_1 (the other reference inputs held) in closed form:
    x_1 = y_d + z_1 with z-dynamics z' = A_z z started by the jump dz/dy_d = g = (-1, -k_1,
    -(k_1 k_2 + 1)/theta_1) of the error coordinates, so T(s) = 1 + s e_1' (sI - A_z)^{-1} g.
    The frequency response agrees to 1e-8 and :func:`bandwidth` is T's -3 dB frequency."""
    from scipy.optimize import brentq

    sc = ehss.paper_setup("BC")
    c = sc.controller
    Az = _design(c.k1, c.k2, c.k3, 1.0)
    g = np.array([-1.0, -c.k1, -(c.k1 * c.k2 + 1.0) / TH1])

    def T(w):
        s = 1j * w
        return 1.0 + s * np.linalg.solve(s * np.eye(3) - Az, g)[0]

    lin = ic.linearize_loop(sc, outputs=["x1"])
    w = np.logspace(0, 5, 11)
    got = ct.frequency_response(lin[0, 0], w).complex.ravel()
    ref = np.array([T(x) for x in w])
    assert np.max(np.abs(got - ref) / np.abs(ref)) < 1e-8
    w3 = brentq(lambda x: abs(T(x)) - 10 ** (-3 / 20), 1.0, 1e4, xtol=1e-12)
    assert ic.bandwidth(lin) == pytest.approx(w3, rel=1e-8)
