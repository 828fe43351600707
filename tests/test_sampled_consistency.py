"""Sampled mode with T_s = dt converges to continuous mode as dt shrinks (issue 12, 3), for
every observer discretisation and every derivative mode where the two modes share a limit.

Why it can fail. In sampled mode the law runs once per sample on the observer's state and the
observer then takes one step of its own discretisation. With the analytic alpha_2-dot and
``estimate_rate``, (31) needs Delta_hat_1-dot, which (29) gives as r_1 = L_4 v_2. The semi-implicit
ESMO step (:func:`ehss.observers.esmo.esmo_discrete_step`) advances Delta_hat_1 by the *implicit*
injection v_2(e_1^+), e_1^+ = y_1[k] - x_hat_1[k+1]; the explicit r_1 at (y_1[k], x_hat_1[k])
sees an error larger by y_1[k] - y_1[k-1] ~ x_2 T_s, which the gains L_4 (L_2/delta_2)
(L_1/delta_1) = 1.4e12 1/s^3 of the simulation study turn into a rate error of about 1.4e6 x_2
m/s^3 at T_s = 1 us. Before the fix the law was fed that explicit r_1: at dt = 1 us the
ESMO-OCNCS position was 3.5e-4 m away from continuous mode (PE 260 times the continuous PE on
the paper's 1 Hz reference, 600 times on 5 Hz), shrinking with dt only slowly from that
enormous constant. Now the law reads the rate the observer's step applied,
(Delta_hat_1[k] - Delta_hat_1[k-1])/T_s (:func:`ehss.simulation.kernel.control_sample`), and
the difference is 1e-7 m, first order. On the old code three tests here fail: the cases
'ocncs-analytic-implicit' (8.2e-4, 7.2e-4 m at 2, 1 us: ratio 1.14, 700 times ``AT_1US``) and
'rabc-analytic-implicit' (5.4e-6, 3.4e-6 m: ratio 1.58, 3.4 times ``AT_1US``), and
:func:`test_the_law_reads_the_rate_the_semi_implicit_step_applied` (a rate of 6.2e5 m/s^3 where
the step applied 3.9e5); the other cases check that nothing else drifted.

Meaningful combinations (continuous counterpart in brackets):

* ESMO (OCNCS gains of Sect. 4 iv, and the stiff RABC/experiment gains of (57)), either
  discretisation ('implicit': the semi-implicit step; 'euler': forward Euler), derivative
  modes 'analytic' (with and without ``estimate_rate``), 'numeric' and 'filter' [the same mode];
* 'simulink' [continuous 'numeric' with ``numeric_start='zero'``]: with T_s = dt the sampled
  law has no RK4 stages, so the chained Derivative blocks are plain backward differences
  started at zero; the continuous 'simulink' keeps a stage bias that does not shrink with dt by
  design (tests/test_derivatives.py), so it is not the limit;
* ESO [analytic]: it has no discrete step of its own and always steps by forward Euler, whose
  rate is the explicit r_1 the law reads; 'implicit' falls back to it.

Not included: the ESMO with sign functions (8). Its injections are discontinuous, so both modes
chatter at the step size and their difference does not decrease monotonically (measured
1.6e-6, 8.7e-7, 1.5e-6 m at 2, 1, 0.5 us): there is no classical limit to converge to.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import ehss
from ehss import SimSettings

DTS = (2e-6, 1e-6, 5e-7)
DURATION = 0.05  # [s]
REFERENCE = (0.01, 5.0)  # a faster reference than the paper's 1 Hz: larger x_2, larger error
AT_1US = 1e-6  # [m]: bound on max |x1 sampled - x1 continuous| at dt = 1 us

# (controller, sampled derivative mode, continuous derivative mode, discretisation, options,
#  observer): measured max |dx1| at dt = 2, 1, 0.5 us in the comments
CASES = {
    # 2.50e-7, 1.27e-7, 6.3e-8 m (old code: 8.2e-4, 7.2e-4 m at 2, 1 us)
    "ocncs-analytic-implicit": ("ESMO-OCNCS", "analytic", "analytic", "implicit", {}, None),
    "ocncs-analytic-euler": ("ESMO-OCNCS", "analytic", "analytic", "euler", {}, None),
    "ocncs-analytic-implicit-norate": ("ESMO-OCNCS", "analytic", "analytic", "implicit",
                                       {"estimate_rate": False}, None),
    "ocncs-numeric-implicit": ("ESMO-OCNCS", "numeric", "numeric", "implicit", {}, None),
    "ocncs-numeric-euler": ("ESMO-OCNCS", "numeric", "numeric", "euler", {}, None),
    "ocncs-filter-implicit": ("ESMO-OCNCS", "filter", "filter", "implicit", {}, None),
    "ocncs-filter-euler": ("ESMO-OCNCS", "filter", "filter", "euler", {}, None),
    "ocncs-simulink-implicit": ("ESMO-OCNCS", "simulink", "numeric", "implicit",
                                {"numeric_start": "zero"}, None),
    "ocncs-simulink-euler": ("ESMO-OCNCS", "simulink", "numeric", "euler",
                             {"numeric_start": "zero"}, None),
    # 5.8e-7, 2.9e-7, 1.4e-7 m (old code: 5.4e-6, 3.4e-6 m)
    "rabc-analytic-implicit": ("ESMO-RABC", "analytic", "analytic", "implicit", {}, None),
    "rabc-analytic-euler": ("ESMO-RABC", "analytic", "analytic", "euler", {}, None),
    "rabc-analytic-implicit-norate": ("ESMO-RABC", "analytic", "analytic", "implicit",
                                      {"estimate_rate": False}, None),
    "rabc-numeric-implicit": ("ESMO-RABC", "numeric", "numeric", "implicit", {}, None),
    "rabc-numeric-euler": ("ESMO-RABC", "numeric", "numeric", "euler", {}, None),
    # 1.39e-6, 7.8e-7, 4.6e-7 m: the stiff pressure chain (sqrt(L_5 L_3/delta_3) = 1.5e7
    # rad/s) is not yet resolved at these steps, the ratio is 1.7-1.8, not 2
    "rabc-filter-implicit": ("ESMO-RABC", "filter", "filter", "implicit", {}, None),
    "rabc-filter-euler": ("ESMO-RABC", "filter", "filter", "euler", {}, None),
    "rabc-simulink-implicit": ("ESMO-RABC", "simulink", "numeric", "implicit",
                               {"numeric_start": "zero"}, None),
    "eso-analytic": ("ESMO-OCNCS", "analytic", "analytic", "implicit", {}, "ESO"),
}


def _run(case, mode, dt):
    name, sampled_deriv, cont_deriv, disc, opts, obs = case
    sim = SimSettings(duration=DURATION, dt=dt, mode=mode,
                      Ts=dt if mode == "sampled" else None, log_rate=2000.0,
                      observer_discretisation=disc)
    deriv = sampled_deriv if mode == "sampled" else cont_deriv
    if deriv == "simulink":
        opts = {k: v for k, v in opts.items() if k != "numeric_start"}
    sc = ehss.paper_setup(name, sim=sim, derivative=deriv, **opts)
    sc = sc.replace(reference=ehss.Sine(*REFERENCE))
    if obs is not None:
        sc = sc.replace(observer=getattr(ehss, obs)())
    r = ehss.simulate(sc)
    assert r.status == "ok", (mode, dt, r.status)
    return r


@pytest.mark.parametrize("key", list(CASES))
def test_sampled_with_ts_equal_dt_converges_to_continuous(key):
    case = CASES[key]
    diff = []
    for dt in DTS:
        s = _run(case, "sampled", dt)
        c = _run(case, "continuous", dt)
        diff.append(float(np.max(np.abs(s["x1"] - c["x1"]))))
    # first order: halving dt halves the difference (1.7 for the unresolved stiff RABC chain)
    for a, b in zip(diff, diff[1:], strict=False):
        assert 1.6 < a / b < 2.4, (key, diff)
    assert diff[1] < AT_1US, (key, diff)


def test_the_law_reads_the_rate_the_semi_implicit_step_applied():
    """At every instant after the first, the Delta_hat_1 rate in the law's analytic
    alpha_2-dot is the semi-implicit step's own (Delta_hat_1[k] - Delta_hat_1[k-1])/T_s. Read
    off the law: with and without ``estimate_rate`` at the same state, alpha_2-dot differs by
    -rate/theta_1 (31). Run through the real-time controller, which calls the simulator's
    compiled sample step. Fails on the old code (there the rate was the explicit r_1)."""
    from ehss.plugins import DESIGN, EST
    from ehss.realtime import SampledController

    ts = 1e-6
    sim = SimSettings(duration=0.01, dt=ts, mode="sampled", Ts=ts)
    sc = ehss.paper_setup("ESMO-OCNCS", sim=sim, feed="observer")
    on = SampledController(sc)
    off = SampledController(sc.replace(
        controller=dataclasses.replace(sc.controller, estimate_rate=False)))
    th1 = on.P[DESIGN.m_th1]
    rng = np.random.default_rng(1)
    before = []  # Delta_hat_1 at each instant, before that instant's step
    worst = 0.0
    for k in range(300):
        t = k * ts
        x1 = 0.01 * np.sin(2 * np.pi * 5.0 * t) + 1e-6 * rng.standard_normal()
        p_L = 2e5 + 1e4 * rng.standard_normal()
        off.X[:] = on.X  # the same state and memory: only the rate option differs
        off._mem[:] = on._mem
        before.append(float(on.X[EST.Delta_hat1]))
        on.step(t, x1, p_L)
        off.step(t, x1, p_L)
        rate = -th1 * (on.terms["dalpha2"] - off.terms["dalpha2"])
        if k > 0:  # (the first instant has no step behind it: the explicit r_1 of (29))
            applied = (before[k] - before[k - 1]) / ts
            assert rate == pytest.approx(applied, rel=1e-6, abs=1e-3), k
            worst = max(worst, abs(applied))
    assert worst > 1e3  # the rates compared are not all zero
