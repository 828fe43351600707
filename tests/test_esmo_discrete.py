"""The sampled ESMO at T_s = dt converges to the continuous loop over a family of scenarios
(issue 28, 1): ESMO-OCNCS and ESMO-RABC, every derivative mode, PE and RMSE within 1 %.

The family: reference y_d = A sin(2 pi f t), A 2-20 mm, f 0.5-5 Hz; Delta_1 = D_1 sin(2 pi f_d
t), D_1 0-40 m/s^2; Delta_2 = D_2 sin(2 pi f_d t), D_2 0.5e9-4e10 Pa/s, f_d 0.5-3 Hz; k_b
0.4-3 mm. By default the eight corners of a two-level orthogonal array (:data:`L8`, strength
2: each axis at both ends, each pair of axes in all four combinations), 0.25 s runs (the PE
is the start transient, the RMSE the first 0.25 s); ``EHSS_FULL_GRID=1`` runs all 64 corners
for 1 s.

What "the continuous loop" is. For the derivative modes whose loop is an ODE ('analytic',
'filter') it is the converged solution: mode 'continuous' with method 'radau' at rtol 1e-8
(against rtol 1e-10: 1e-10 in PE, 2e-7 in RMSE on the worst corner). Not continuous mode
with RK4 at dt = 1 us: with the ESMO-OCNCS gains (L_3/delta_3 = 1.8e11 1/s, L_3 dt = 9e3 Pa
against delta_3 = 0.05 Pa) RK4 does not resolve the observer's sliding layer, the injection
chatters at the step, and that run is itself up to 4.7 % in RMSE away from the converged loop
(measured on A = 2 mm, f = 0.5 Hz, D_1 = 0, D_2 = 5e8 Pa/s, f_d = 3 Hz, k_b = 3 mm, 1 s:
-4.7 %, -3.2 %, -3.1 % at dt = 1, 0.5, 0.25 us; the sampled ESMO -0.07 %, -0.04 %, -0.02 %).
So a 'sampled against continuous RK4' comparison there (+4.9 % in RMSE) measures the
continuous RK4 run's error, not the sampled step's. For 'numeric' and 'simulink' the loop
differences each virtual control over the fixed step, so their limit depends on the step by
design (method 'radau' refuses them): the reference is continuous mode with RK4 at the same
dt, 'simulink' against continuous 'numeric' from zero (tests/test_sampled_consistency.py says why).

The observer's discretisation is the semi-implicit step of
:func:`ehss.observers.esmo.esmo_discrete_step` (the injections (29) by backward Euler: each
correction a monotone projection onto the measurement, exact in the sliding layer whatever
L_3 T/delta_3, so it needs neither sub-steps nor an exponential update at T_s = dt; measured
against 10 sub-steps on the worst RABC corner: -0.53 % against -0.40 % in PE). Mode 'filter'
runs the command filters by their exact ramp step (``filter_discretisation='exact_ramp'``):
the default backward Euler lags one extra period, which alone moved the RMSE by +3.8 %
(ESMO-OCNCS, A = 20 mm, f = 5 Hz, D_1 = 0, D_2 = 4e10 Pa/s, f_d = 0.5 Hz, k_b = 0.4 mm; +0.87 %
for the OCNCS without observer, +3.7 % with the forward-Euler observer: the filter's, not the
observer's error).

Open: over 1 s one corner is not within 1 % (ESMO-RABC, 'analytic', RMSE +13.4 % where the
loop has lost the reference, PE ten times k_b); :func:`test_rabc_corner_over_one_second` keeps
it as a strict expected failure with what was ruled out.
"""

from __future__ import annotations

import functools
import itertools
import os
import warnings

import numpy as np
import pytest

import ehss
from ehss import SimSettings
from ehss.plant import Uncertainty

#: Both ends of each axis of the family.
LEVELS = {"A": (0.002, 0.02), "f": (0.5, 5.0), "D1": (0.0, 40.0), "D2": (5e8, 4e10),
          "fd": (0.5, 3.0), "kb": (0.0004, 0.003)}
#: A two-level orthogonal array of strength 2 over the six axes (columns 1-6 of L8).
L8 = ((0, 0, 0, 0, 0, 0), (0, 0, 0, 1, 1, 1), (0, 1, 1, 0, 0, 1), (0, 1, 1, 1, 1, 0),
      (1, 0, 1, 0, 1, 0), (1, 0, 1, 1, 0, 1), (1, 1, 0, 0, 1, 1), (1, 1, 0, 1, 0, 0))
FULL = os.environ.get("EHSS_FULL_GRID") == "1"
CORNERS = tuple(itertools.product((0, 1), repeat=6)) if FULL else L8
DURATION = 1.0 if FULL else 0.25  # [s]
DT = 1e-6  # [s], = T_s
TOL = 0.01  # relative, PE and RMSE
CONTROLLERS = ("ESMO-OCNCS", "ESMO-RABC")
MODES = ("analytic", "filter", "numeric", "simulink")


def corner_values(c) -> dict:
    return {k: LEVELS[k][i] for k, i in zip(LEVELS, c, strict=True)}


def scenario(name, derivative, c, sim, **opts):
    v = corner_values(c)
    sc = ehss.paper_setup(name, sim=sim, derivative=derivative, kb=v["kb"], **opts)
    return sc.replace(reference=ehss.Sine(v["A"], v["f"]),
                      uncertainty=Uncertainty(delta1=ehss.Sine(v["D1"], v["fd"]),
                                              delta2=ehss.Sine(v["D2"], v["fd"])))


def pe_rmse(r) -> tuple[float, float]:
    assert r.status == "ok", r.status
    e = np.asarray(r["x1"]) - np.asarray(r["y_d"])
    return float(np.max(np.abs(e))), float(np.sqrt(np.mean(e * e)))


def reference(name, mode, c) -> tuple[float, float]:
    """PE, RMSE of the continuous loop the sampled run of ``mode`` converges to (over
    :data:`DURATION`)."""
    return _reference(name, mode, c, DURATION)


@functools.cache
def _reference(name, mode, c, duration) -> tuple[float, float]:
    if mode in ("analytic", "filter"):
        sim = SimSettings(duration=duration, method="radau", rtol=1e-8, log_rate=1e4)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the RABC layer's tolerance hint (rtol 1e-8 holds)
            return pe_rmse(ehss.simulate(scenario(name, mode, c, sim)))
    sim = SimSettings(duration=duration, dt=DT, log_rate=1e4)
    opts = {"numeric_start": "zero"} if mode == "simulink" else {}
    return pe_rmse(ehss.simulate(scenario(name, "numeric", c, sim, **opts)))


def sampled(name, mode, c, **sim_opts) -> tuple[float, float]:
    if mode == "filter":
        sim_opts.setdefault("filter_discretisation", "exact_ramp")
    sim = SimSettings(duration=DURATION, dt=DT, mode="sampled", Ts=DT, log_rate=1e4, **sim_opts)
    return pe_rmse(ehss.simulate(scenario(name, mode, c, sim)))


def relative_errors(name, mode, c) -> tuple[float, float]:
    (ps, qs), (pr, qr) = sampled(name, mode, c), reference(name, mode, c)
    return ps / pr - 1.0, qs / qr - 1.0


def test_the_default_corners_cover_every_axis_and_pair():
    for i, j in itertools.combinations(range(6), 2):
        assert {(c[i], c[j]) for c in L8} == {(0, 0), (0, 1), (1, 0), (1, 1)}
    assert len(set(L8)) == 8


@pytest.mark.slow
@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("name", CONTROLLERS)
def test_sampled_at_ts_equal_dt_within_1_percent_of_continuous(name, mode):
    worst = []
    for c in CORNERS:
        dp, dq = relative_errors(name, mode, c)
        worst.append((max(abs(dp), abs(dq)), dp, dq, corner_values(c)))
    worst.sort(key=lambda w: -w[0])
    assert worst[0][0] <= TOL, worst[:3]


def test_backward_euler_command_filter_is_the_filter_mode_error():
    """The one corner where the default command filter (backward Euler) is 3.8 % off in RMSE:
    the exact ramp step brings it within 1 %; so the test above would fail without it."""
    c = (1, 1, 0, 1, 0, 0)
    _pr, qr = reference("ESMO-OCNCS", "filter", c)
    _p, q_be = sampled("ESMO-OCNCS", "filter", c, filter_discretisation="backward_euler")
    _p, q_ex = sampled("ESMO-OCNCS", "filter", c, filter_discretisation="exact_ramp")
    assert q_be / qr - 1.0 > 0.02
    assert abs(q_ex / qr - 1.0) < TOL


@pytest.mark.parametrize("zeta", [0.3, 0.9, 1.0, 1.7])
@pytest.mark.parametrize("wT", [1e-3, 0.5, 10.0, 300.0])
def test_exact_ramp_command_filter_step_is_the_matrix_exponential(zeta, wT):
    """:func:`ehss.simulation.kernel.command_filter_exact` against expm of the filter driven
    by the ramp alpha + rate t (the augmented linear system), under-, critically and
    over-damped, from omega_f T = 1e-3 to 300 (no overflow where cosh and sinh would)."""
    from scipy.linalg import expm

    from ehss.controllers.base import COMMON_P
    from ehss.core import layout as L
    from ehss.simulation.kernel import command_filter_exact

    w, T = 1e4, wT / 1e4
    P = np.zeros(L.NP)
    P[COMMON_P.at.filter_omega] = w
    P[COMMON_P.at.filter_zeta] = zeta
    a0, d0, alpha, rate = 0.3, -40.0, 0.1, 25.0
    X = np.zeros(4)
    X[0], X[1] = a0, d0
    command_filter_exact(X, 0, 1, alpha, rate, T, P)
    M = np.array([[0.0, 1.0, 0.0, 0.0], [-w * w, -2 * zeta * w, w * w, 0.0],
                  [0.0, 0.0, 0.0, rate], [0.0, 0.0, 0.0, 0.0]])
    want = expm(M * T) @ np.array([a0, d0, alpha, 1.0])
    assert X[0] == pytest.approx(want[0], rel=1e-9, abs=1e-12)
    assert X[1] == pytest.approx(want[1], rel=1e-9, abs=1e-9 * abs(d0))


def test_filter_discretisation_validated():
    with pytest.raises(ehss.ParameterError, match="filter_discretisation"):
        SimSettings(mode="sampled", Ts=1e-3, dt=1e-4, filter_discretisation="exact")
    from ehss.core import layout as L

    sim = SimSettings(mode="sampled", Ts=1e-3, dt=1e-4, filter_discretisation="exact_ramp")
    assert ehss.paper_setup("BC", sim=sim).pack()[1][L.I_FILT_DISC] == 1
    assert ehss.paper_setup("BC").pack()[1][L.I_FILT_DISC] == 0


@pytest.mark.slow
@pytest.mark.xfail(strict=True, raises=AssertionError,
                   reason="open (issue 28): on this corner over 1 s the semi-implicit "
                   "ESMO-RABC drifts from the converged loop")
def test_rabc_corner_over_one_second():
    """Known open case, kept so that it cannot be forgotten: ESMO-RABC, 'analytic', A = 20 mm,
    f = 5 Hz, D_1 = 0, D_2 = 4e10 Pa/s, f_d = 0.5 Hz, k_b = 0.4 mm, over 1 s (the default grid
    runs 0.25 s, where it is within 0.53 %). Measured: sampled semi-implicit RMSE +13.4 %
    (PE -0.53 %), max |dx1| 8.4e-4 m at dt = 1 us and 6.5e-4 m at 0.5 us (slow convergence);
    the same without ``estimate_rate`` (+13.4 %: not the law's Delta_hat_1 rate) and with the
    Delta_hat_2 -> x_hat_3 coupling of the step halved (+13.3 %); the forward-Euler observer
    -0.16 % (2.4e-5 m), continuous RK4 +0.02 % (1.3e-6 m). There the RABC loses the
    reference (PE 4.2 mm, ten times k_b), so the loop is far outside its design envelope."""
    global DURATION
    saved = DURATION
    DURATION = 1.0
    try:
        c = (1, 1, 0, 1, 0, 0)
        dp, dq = relative_errors("ESMO-RABC", "analytic", c)
    finally:
        DURATION = saved
    assert abs(dp) < 0.02  # the PE agrees; the RMSE is what drifts
    assert max(abs(dp), abs(dq)) <= TOL, (dp, dq)
