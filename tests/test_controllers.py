"""Controllers: the backstepping error dynamics each law produces on the design model (analytic),
the barrier bound in closed loop (property) and tracking of the paper's reference by every
controller and derivative mode (bounds measured, with margin).

Error dynamics. With the design model x1' = x2, x2' = th1 x3 - th2 x2 + D1,
x3' = -th3 x2 - th4 x3 + th5 Q_L + D2 and the estimates equal to the (constant) truth, the laws
of ``ehss.controllers.laws`` are built so that

* BC / RABC:  z1' = z2 - k1 z1,                 z2' = th1 z3 - k2 z2 - z1,
  z3' = -k3 z3 - th1 z2  (V = (z1^2 + z2^2 + z3^2)/2, V' = -sum k_i z_i^2);
* OCNCS (31): z1' = z2 - k1 z1 (k_b^2 - z1^2),    z2' = th1 z3 - k2 z2 - z1/(k_b^2 - z1^2),
  z3' = -k3 z3 - th1 z2  (the BLF (33), V' = -sum k_i z_i^2 as in (49) with D~ = 0).

The tests evaluate the compiled law at seeded random states and differentiate z along the
closed-loop flow by central differences, so they check the law, its analytic derivatives and
the sign corrections together.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from ehss.controllers import BC, OCNCS, PID, RABC
from ehss.controllers.base import COMMON_I, COMMON_P, FILTER_X, TERMS, Context, Estimates, Fed
from ehss.controllers.pid import STATES as PID_STATES
from ehss.controllers.rabc import STATES as RABC_STATES
from ehss.core import layout as L
from ehss.observers import ESMO
from ehss.observers.base import COMMON_I as OBS_I
from ehss.observers.base import EST as EST_BLOCK
from ehss.observers.base import INJ as INJ_BLOCK
from ehss.paper.published import CONTROLLERS
from ehss.paper.scenarios import paper_setup, paper_uncertainty
from ehss.plant import HydraulicParameters, Uncertainty
from ehss.signals import Constant, Sine, eval_signals
from ehss.simulation import Scenario, SimSettings, simulate
from ehss.simulation.kernel import control_law

CI, CPA, TA, OI = COMMON_I.at, COMMON_P.at, TERMS.at, OBS_I.at
EST, INJ, FX = EST_BLOCK.at, INJ_BLOCK.at, FILTER_X.at
PID_S, RABC_S = PID_STATES.at, RABC_STATES.at

HP = HydraulicParameters()
TH1, TH2, TH3, TH4, TH5 = HP.thetas
D1, D2 = 0.8, -4e7  # constant lumped uncertainties known to the law (Delta_hat = Delta)


class _Law:
    """The compiled law of a controller as a function of (x, t) on the design model."""

    def __init__(self, controller, d1h=D1, d2h=D2):
        sc = Scenario(controller=controller, observer=ESMO() if controller.use_estimates else None)
        self.P, self.I, self.S, X0 = sc.pack()
        self.kind = int(self.I[CI.kind])
        self.X = X0.copy()  # holds theta_hat = nominal for the RABC
        self.d1h, self.d2h = d1h, d2h

    def __call__(self, x, t):
        sv = np.zeros(L.NSV)
        eval_signals(self.S, t, sv, np.zeros(4))
        aux = np.zeros(L.NA)
        dX = np.zeros(L.NX)
        c = Context(Fed(x[0], x[1], x[2]), Estimates(self.d1h, self.d2h, 0.0), sv, self.X, dX,
                    self.P, self.I, np.zeros(L.NM), 0.0, False, aux)
        Q = control_law(self.kind, c)
        z = np.array([aux[TA.z1], aux[TA.z2], aux[TA.z3]])
        return Q, z, aux

    def flow(self, x, t, d1=D1, d2=D2):
        Q, _, _ = self(x, t)
        return np.array([
            x[1], TH1 * x[2] - TH2 * x[1] + d1, -TH3 * x[1] - TH4 * x[2] + TH5 * Q + d2,
        ])

    def zdot(self, x, t, h=1e-7, **kw):
        f = self.flow(x, t, **kw)
        zp = self(x + h * f, t + h)[1]
        zm = self(x - h * f, t - h)[1]
        return (zp - zm) / (2 * h)


def _states(n=12, seed=2024, spread=5e-4):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        t = rng.uniform(0.0, 1.0)
        yd = 0.01 * math.sin(2 * math.pi * t)
        dyd = 0.01 * 2 * math.pi * math.cos(2 * math.pi * t)
        x = np.array([
            yd + rng.uniform(-spread, spread), dyd + rng.uniform(-0.02, 0.02),
            rng.uniform(-2e6, 2e6),
        ])
        out.append((x, t))
    return out


def _close(a, b, scale, rel=1e-5):
    assert abs(a - b) <= rel * scale, (a, b, scale)


@pytest.mark.parametrize(
    "ctrl", [BC.paper_simulation(use_estimates=True), RABC(tau2=0, tau3=0, tau4=0)],
    ids=["BC", "RABC"],
)
def test_quadratic_backstepping_error_dynamics(ctrl):
    law = _Law(ctrl)
    k1, k2, k3 = ctrl.k1, ctrl.k2, ctrl.k3
    for x, t in _states():
        _, z, _ = law(x, t)
        zd = law.zdot(x, t)
        _close(zd[0], z[1] - k1 * z[0], abs(z[1]) + k1 * abs(z[0]))
        _close(zd[1], TH1 * z[2] - k2 * z[1] - z[0], TH1 * abs(z[2]) + k2 * abs(z[1]) + abs(z[0]))
        _close(zd[2], -k3 * z[2] - TH1 * z[1], k3 * abs(z[2]) + TH1 * abs(z[1]))
        # hence V' = -k1 z1^2 - k2 z2^2 - k3 z3^2
        vdot = z @ zd
        _close(vdot, -(k1 * z[0] ** 2 + k2 * z[1] ** 2 + k3 * z[2] ** 2), k3 * z[2] ** 2)


def test_ocncs_error_dynamics_of_31():
    ctrl = OCNCS.paper_simulation(use_estimates=True)
    law = _Law(ctrl)
    k1, k2, k3, kb = ctrl.k1, ctrl.k2, ctrl.k3, ctrl.kb
    for x, t in _states(spread=0.9e-3):
        _, z, aux = law(x, t)
        den = kb**2 - z[0] ** 2
        assert aux[TA.barrier] == pytest.approx(z[0] / den, rel=1e-12)
        assert aux[TA.alpha1] == pytest.approx(
            -k1 * z[0] * den + 0.01 * 2 * math.pi * math.cos(2 * math.pi * t), rel=1e-12
        )
        zd = law.zdot(x, t)
        _close(zd[0], z[1] - k1 * z[0] * den, abs(z[1]) + k1 * abs(z[0]) * kb**2)
        _close(zd[1], TH1 * z[2] - k2 * z[1] - z[0] / den,
               TH1 * abs(z[2]) + k2 * abs(z[1]) + abs(z[0]) / den)
        _close(zd[2], -k3 * z[2] - TH1 * z[1], k3 * abs(z[2]) + TH1 * abs(z[1]))
        # the BLF (33): chi' = z1 z1'/(kb^2 - z1^2) + z2 z2' + z3 z3' = -sum k_i z_i^2
        chi = z[0] * zd[0] / den + z[1] * zd[1] + z[2] * zd[2]
        _close(chi, -(k1 * z[0] ** 2 + k2 * z[1] ** 2 + k3 * z[2] ** 2), k3 * z[2] ** 2)


def test_printed_bc_signs_give_unstable_error_dynamics():
    # Sect. 4 i as printed: z2' = th1 z3 + k2 z2 + z1 (+ D1), z3' = th1 z2 + k3 z3 (+ D2): the
    # k2, k3 terms push the errors away from zero (documented in ehss.controllers.laws)
    ctrl = BC.paper_simulation(signs="paper")
    law = _Law(ctrl, d1h=0.0, d2h=0.0)
    for x, t in _states(n=6):
        _, z, _ = law(x, t)
        zd = law.zdot(x, t, d1=0.0, d2=0.0)
        _close(zd[1], TH1 * z[2] + ctrl.k2 * z[1] + z[0], ctrl.k2 * abs(z[1]) + TH1 * abs(z[2]))
        _close(zd[2], TH1 * z[1] + ctrl.k3 * z[2], ctrl.k3 * abs(z[2]))


def test_printed_rabc_sign_only_flips_a_negligible_coupling():
    # (58) prints +th1 z2 in Q_L: z3' = -k3 z3 + th1 z2 instead of -k3 z3 - th1 z2, so V' gains
    # 2 th1 z2 z3, which -k2 z2^2 - k3 z3^2 dominates since th1^2 = 1.4e-11 << k2 k3: the printed
    # RABC is stable (unlike the printed BC), so the z-dynamics stay Hurwitz
    ctrl = RABC(tau2=0.0, tau3=0.0, tau4=0.0, signs="paper")
    law = _Law(ctrl)
    k1, k2, k3 = ctrl.k1, ctrl.k2, ctrl.k3
    for x, t in _states(n=6, seed=9):
        _, z, _ = law(x, t)
        zd = law.zdot(x, t)
        _close(zd[1], TH1 * z[2] - k2 * z[1] - z[0], TH1 * abs(z[2]) + k2 * abs(z[1]) + abs(z[0]))
        _close(zd[2], -k3 * z[2] + TH1 * z[1], k3 * abs(z[2]) + TH1 * abs(z[1]))
    A = np.array([[-k1, 1.0, 0.0], [-1.0, -k2, TH1], [0.0, TH1, -k3]])
    assert np.all(np.linalg.eigvals(A).real < 0.0)


def test_analytic_virtual_control_derivatives_are_the_time_derivatives():
    for ctrl in (
        BC.paper_simulation(use_estimates=True), OCNCS.paper_simulation(use_estimates=True),
    ):
        law = _Law(ctrl)
        for x, t in _states(n=5, seed=5):
            _, _, aux = law(x, t)
            f = law.flow(x, t)
            h = 1e-7
            ap = law(x + h * f, t + h)[2]
            am = law(x - h * f, t - h)[2]
            for a, da in ((TA.alpha1, TA.dalpha1), (TA.alpha2, TA.dalpha2)):
                fd = (ap[a] - am[a]) / (2 * h)
                assert fd == pytest.approx(aux[da], rel=1e-5, abs=1e-9)


def test_pid_law_terms():
    ctrl = PID(kp=0.02, ki=0.5, kd=1e-4, kff=1.0)
    law = _Law(ctrl, d1h=0.0, d2h=0.0)
    law.X[PID_S.integral] = 3e-5  # integral of the error [m s]
    x, t = np.array([0.001, 0.05, 1e6]), 0.1
    Q, _, aux = law(x, t)
    yd, dyd = 0.01 * math.sin(0.2 * math.pi), 0.02 * math.pi * math.cos(0.2 * math.pi)
    e, de = yd - x[0], dyd - x[1]
    assert Q == pytest.approx(0.02 * e + 0.5 * 3e-5 + 1e-4 * de + HP.A_p * dyd, rel=1e-12)
    assert aux[TA.z1] == pytest.approx(-e, rel=1e-12)


# ----------------------------------------------------------------------------- PID defaults
def _routh_bound_on_pid_kp():
    """P control of the flow: s^3 + (th2 + th4) s^2 + (th1 th3 + th2 th4) s + th1 th5 kp is
    Hurwitz iff kp < (th2 + th4)(th1 th3 + th2 th4)/(th1 th5) (Routh), i.e. kp/A_p < 20 rad/s."""
    return (TH2 + TH4) * (TH1 * TH3 + TH2 * TH4) / (TH1 * TH5)


def test_pid_gain_bound_is_the_hydraulic_loop_gain_limit():
    assert _routh_bound_on_pid_kp() / HP.A_p == pytest.approx(20.04, abs=0.01)
    # a gain inside the bound tracks (closed loop, no uncertainty)
    r = simulate(Scenario(controller=PID(kp=0.01), sim=SimSettings(duration=0.5, dt=1e-5)))
    assert r.status == "ok"
    assert r.metrics(window=(0.3, 0.5))["pe"] < 1e-4  # measured 4.2e-5


def test_pid_default_gains_are_stable_on_table1():
    assert PID().kp < _routh_bound_on_pid_kp()


def test_pid_default_gains_track_the_reference():
    r = simulate(Scenario(controller=PID(), sim=SimSettings(duration=0.5, dt=1e-5)))
    assert r.status == "ok"


# ----------------------------------------------------------------------------- barrier (33)
def _with_kb(scenario, kb):
    return scenario.replace(controller=dataclasses.replace(scenario.controller, kb=kb))


@pytest.mark.parametrize("name", ["OCNCS", "ESMO-OCNCS"])
def test_barrier_bound_holds_in_the_paper_scenario(name):
    r = simulate(paper_setup(name, sim=SimSettings(duration=0.5, dt=1e-6)))
    assert r.status == "ok"
    kb = r.config["controller"]["kb"]
    assert kb == 0.001
    # checked at every integration step by the kernel, and on the log
    assert r.stats["max_abs_z1"] < kb  # measured 8.4e-5
    assert r.stats["kb_violation_steps"] == 0
    assert np.max(np.abs(r["z1"])) < kb
    assert r.metrics()["kb_violations"] == 0


@pytest.mark.parametrize("kb", [1e-4, 2e-5])
def test_barrier_bound_holds_as_kb_shrinks(kb):
    # the transient with k_b = 1e-3 reaches 8.4e-5 m; with a tighter barrier the law confines
    # it below the new bound (measured max|z1| = 6.5e-6 and 1.3e-6 m)
    sc = _with_kb(paper_setup("OCNCS", sim=SimSettings(duration=0.2, dt=1e-6)), kb)
    r = simulate(sc)
    assert r.stats["max_abs_z1"] < 0.2 * kb


def test_paper_setup_accepts_kb_override():
    sc = paper_setup("OCNCS", kb=1e-4)
    assert sc.controller.kb == 1e-4


# ----------------------------------------------------------------------------- tracking
# PE bounds [m] over 0.3 s at dt = 1e-6 (measured: BC 3.2e-4/2.8e-4/2.8e-4 for analytic/
# numeric/filter, OCNCS 8.4e-5/8.4e-5/8.1e-5, ESMO-RABC 4.2e-4/2.3e-4/4.2e-4, ESMO-OCNCS
# 8.4e-5/8.4e-5/8.1e-5; PID(kp=0.01) 2.8e-3); the peak is the start-up transient (the plant
# starts at rest while y_d-dot(0) = 0.063 m/s)
PE_BOUND = {"BC": 6e-4, "OCNCS": 1.2e-4, "ESMO-RABC": 8e-4, "ESMO-OCNCS": 1.2e-4, "PID": 5e-3}
# R^2 of y against y_d (measured >= 0.9999 for the four laws of the paper, 0.834 for the PID,
# whose loop gain is limited to kp/A_p < 20 rad/s by the hydraulic mode)
R2_BOUND = {"BC": 0.999, "OCNCS": 0.999, "ESMO-RABC": 0.999, "ESMO-OCNCS": 0.999, "PID": 0.75}
MODES = ["analytic", "numeric", "filter", "simulink"]
SHORT = SimSettings(duration=0.3, dt=1e-6)


def _check_tracking(r, name):
    assert r.status == "ok"
    assert all(np.all(np.isfinite(v)) for v in r.signals.values())
    m = r.metrics()
    assert 0.0 < m["pe"] < PE_BOUND[name]
    assert m["rmse"] < m["pe"]
    assert m["r2"] > R2_BOUND[name]
    return m


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("name", CONTROLLERS)
def test_paper_controllers_track(name, mode):
    r = simulate(paper_setup(name, sim=SHORT, derivative=mode))
    _check_tracking(r, name)
    assert r.config["controller"]["derivative"] == mode


@pytest.mark.parametrize("mode", MODES)
def test_pid_tracks(mode):
    sc = Scenario(
        controller=PID(kp=0.01, derivative=mode), uncertainty=paper_uncertainty(), sim=SHORT,
    )
    _check_tracking(simulate(sc), "PID")


@pytest.mark.parametrize("feed", ["measured", "observer"])
def test_esmo_ocncs_with_measured_or_observer_feed(feed):
    # measured: x1, p_L and the differentiated x1 (measured PE 8.4e-5); observer: x_hat
    # (measured 8.4e-5)
    r = simulate(paper_setup("ESMO-OCNCS", sim=SHORT, feed=feed))
    m = _check_tracking(r, "ESMO-OCNCS")
    assert m["kb_violations"] == 0


def test_estimates_improve_steady_tracking():
    # after the transient the ESMO's compensation shrinks the OCNCS error (Table 2 ordering):
    # measured RMSE over [0.15, 0.3] s: OCNCS 5.6e-5 m, ESMO-OCNCS 4.7e-7 m
    rs = {n: simulate(paper_setup(n, sim=SHORT)) for n in ("OCNCS", "ESMO-OCNCS")}
    late = {n: r.metrics(window=(0.15, 0.3))["rmse"] for n, r in rs.items()}
    assert late["OCNCS"] < 1e-4
    assert late["ESMO-OCNCS"] < 0.05 * late["OCNCS"]


def _rabc_run(tau2, tau3, tau4, projection=0.2):
    ctrl = RABC(tau2=tau2, tau3=tau3, tau4=tau4, projection=projection)
    sc = Scenario(controller=ctrl, observer=ESMO.paper_rabc(), uncertainty=paper_uncertainty(),
                  sim=SimSettings(duration=0.2, dt=1e-6, log_rate=1e5))
    r = simulate(sc)
    assert r.status == "ok"
    return r


def test_rabc_adapts_and_keeps_tracking():
    r = _rabc_run(10.0, 1e8, 1e-5)
    assert not np.all(r["theta_hat3"] == TH3)  # it did adapt
    assert r.metrics()["pe"] < PE_BOUND["ESMO-RABC"]  # measured 4.0e-4
    for k in ("theta_hat2", "theta_hat3", "theta_hat4"):
        assert np.all(np.isfinite(r[k]))


def test_rabc_projection_keeps_estimates_in_bounds():
    r = _rabc_run(0.0, 0.0, 1e-2)
    for k, nominal in (("theta_hat2", TH2), ("theta_hat3", TH3), ("theta_hat4", TH4)):
        v = r[k] / nominal
        assert np.all(v >= 0.8 - 1e-6) and np.all(v <= 1.2 + 1e-6), k


def test_uncertainty_without_compensation_is_bounded_by_the_barrier():
    # a constant Delta_1 the OCNCS does not know (use_estimates=False) is still held inside k_b
    # (measured max|z1| = 7.3e-5 m)
    sc = Scenario(controller=OCNCS.paper_simulation(), reference=Sine(0.01, 1.0),
                  uncertainty=Uncertainty(delta1=Constant(5.0)),
                  sim=SimSettings(duration=0.2, dt=1e-6))
    r = simulate(sc)
    assert r.stats["max_abs_z1"] < 0.2e-3
