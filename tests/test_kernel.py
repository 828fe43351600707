"""The compiled kernel: integrator order against the exact solution of the linear model (5), the
status codes and the log layout, and the time signals it evaluates (``ehss.signals``).

The open-loop runs use the kernel directly with ``I[I_CTRL] = CTRL_NONE`` (Q_L = 0): the plant is
then the linear system (5) driven by Delta_1(t), Delta_2(t), whose exact solution is a matrix
exponential of the system augmented with the sine generator.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg

from ehss.controllers import OCNCS, PID
from ehss.controllers.base import COMMON_I, COMMON_P, FILTER_X, TERMS
from ehss.controllers.pid import STATES as PID_STATES
from ehss.controllers.rabc import STATES as RABC_STATES
from ehss.core import layout as L
from ehss.observers.base import COMMON_I as OBS_I
from ehss.observers.base import EST as EST_BLOCK
from ehss.observers.base import INJ as INJ_BLOCK
from ehss.plant import HydraulicParameters, Uncertainty
from ehss.signals import (
    BandLimitedNoise,
    Chirp,
    Constant,
    Ramp,
    Signal,
    Sine,
    Step,
    as_signal,
    eval_signals,
)
from ehss.simulation import InitialState, Scenario, SimSettings
from ehss.simulation.kernel import simulate_into, workspace

CI, CPA, TA, OI = COMMON_I.at, COMMON_P.at, TERMS.at, OBS_I.at
EST, INJ, FX = EST_BLOCK.at, INJ_BLOCK.at, FILTER_X.at
PID_S, RABC_S = PID_STATES.at, RABC_STATES.at

HP = HydraulicParameters()
TH1, TH2, TH3, TH4, TH5 = HP.thetas

# open-loop test case: Delta_1 = A1 sin(2 pi F t), Delta_2 = A2 sin(2 pi F t), x(0) = X0
A1, A2, F = 2.0, 2e9, 20.0
X0 = np.array([0.0, 0.05, 1e5])
T_END = 0.05


def _exact(t):
    """x(t) of (5) with Q_L = 0: expm of [x; sin; cos] with d(sin) = w cos, d(cos) = -w sin."""
    w = 2.0 * math.pi * F
    M = np.zeros((5, 5))
    M[0, 1] = 1.0
    M[1, 1], M[1, 2], M[1, 3] = -TH2, TH1, A1
    M[2, 1], M[2, 2], M[2, 3] = -TH3, -TH4, A2
    M[3, 4], M[4, 3] = w, -w
    return (scipy.linalg.expm(M * t) @ np.r_[X0, 0.0, 1.0])[:3]


def _open_loop(dt, mode="continuous", Ts=None):
    sim = SimSettings(duration=T_END, dt=dt, mode=mode, Ts=Ts, log_rate=None)
    sc = Scenario(
        controller=PID(kp=0.0, ki=0.0, kd=0.0, kff=0.0),
        uncertainty=Uncertainty(delta1=Sine(A1, F), delta2=Sine(A2, F)),
        initial=InitialState(x1=X0[0], x2=X0[1], x3=X0[2]),
        sim=sim,
    )
    P, I, S, X = sc.pack()
    I[CI.kind] = 0  # no control law at all: Q_L = 0
    n = int(I[L.I_NSTEPS])
    I[L.I_LOG_EVERY] = n  # rows at t = 0 and at t = T_END only
    log = np.zeros((4, L.NL))
    stats = np.zeros(L.NS)
    simulate_into(0.0, X, S, P, I, log, stats, workspace())
    assert stats[L.S_STATUS] == L.ST_OK
    assert stats[L.S_STEP] == n
    return X[:3].copy(), log[: int(stats[L.S_NLOG])], stats


def _rel_err(x):
    xe = _exact(T_END)
    return float(np.linalg.norm((x - xe) / np.abs(xe)))


@pytest.mark.parametrize("mode", ["continuous", "sampled"])
def test_rk4_is_fourth_order(mode):
    dts = (1e-4, 5e-5, 2.5e-5)
    errs = []
    for dt in dts:
        Ts = 10 * dt if mode == "sampled" else None  # zero held command: the same ODE
        x, log, _ = _open_loop(dt, mode, Ts)
        assert log[-1, L.L_T] == pytest.approx(T_END, abs=1e-15)
        errs.append(_rel_err(x))
    ratios = [errs[i] / errs[i + 1] for i in range(2)]
    # classical RK4: halving dt divides the global error by 2^4 = 16 (measured 16.0, 15.9)
    assert all(13.0 < r < 19.0 for r in ratios), (errs, ratios)
    # golden: relative error at dt = 1e-4 (measured 2.4e-8)
    assert 1e-9 < errs[0] < 1e-7


def test_exact_solution_is_not_trivial():
    # the comparison above means something: the state moved far from x(0)
    xe = _exact(T_END)
    assert abs(xe[0]) > 1e-4 and abs(xe[2]) > 10 * X0[2]


def test_continuous_and_sampled_agree_without_control():
    xc, _, _ = _open_loop(5e-5)
    xs, _, _ = _open_loop(5e-5, "sampled", 1e-3)
    assert xs == pytest.approx(xc, rel=1e-12)


def test_log_rows_and_stats_layout():
    sc = Scenario(sim=SimSettings(duration=0.01, dt=1e-5, log_rate=1000.0))
    P, I, S, X = sc.pack()
    assert I[L.I_NSTEPS] == 1000 and I[L.I_LOG_EVERY] == 100
    log = np.zeros((20, L.NL))
    stats = np.zeros(L.NS)
    simulate_into(0.0, X, S, P, I, log, stats, workspace())
    n = int(stats[L.S_NLOG])
    assert n == 11
    assert log[:n, L.L_T] == pytest.approx(np.arange(11) * 1e-3, abs=1e-15)
    assert np.all(log[n:] == 0.0)  # nothing written beyond the rows reported
    assert stats[L.S_STATUS] == L.ST_OK and stats[L.S_STEP] == 1000
    assert stats[L.S_FIRSTVIOL] == -1.0 and stats[L.S_NVIOL] == 0.0
    # the logged reference is the reference
    assert log[:n, L.L_YD] == pytest.approx(0.01 * np.sin(2 * np.pi * log[:n, L.L_T]), abs=1e-15)


def test_nonfinite_state_stops_at_the_first_step():
    sc = Scenario(sim=SimSettings(duration=0.01, dt=1e-5))
    P, I, S, X = sc.pack()
    X[EST.x_hat2] = np.nan
    log = np.zeros((20, L.NL))
    stats = np.zeros(L.NS)
    simulate_into(0.0, X, S, P, I, log, stats, workspace())
    assert stats[L.S_STATUS] == L.ST_NONFINITE
    assert stats[L.S_STEP] == 1
    assert stats[L.S_NLOG] == 1  # the row at t = 0 is kept


def test_command_filter_starts_on_the_analytic_derivatives():
    # mode 'filter' initialises alpha_c, alpha_c-dot at the analytic values of t0, so the first
    # logged alpha-dots equal those of mode 'analytic'
    rows = {}
    for mode in ("analytic", "filter"):
        sc = Scenario(
            controller=OCNCS(derivative=mode),
            initial=InitialState(x1=2e-4, x2=0.01),
            sim=SimSettings(duration=1e-4, dt=1e-6, log_rate=None),
        )
        P, I, S, X = sc.pack()
        log = np.zeros((200, L.NL))
        stats = np.zeros(L.NS)
        simulate_into(0.0, X, S, P, I, log, stats, workspace())
        rows[mode] = log[0]
    cols = {name: c for name, _u, c in sc.log_columns()}
    for name in ("alpha1", "alpha2", "dalpha1", "dalpha2"):
        col = cols[name]
        assert rows["filter"][col] == pytest.approx(rows["analytic"][col], rel=1e-12)
    assert rows["analytic"][cols["dalpha2"]] != 0.0


# ----------------------------------------------------------------------------- time signals
T = np.linspace(0.0, 2.0, 401)


def test_sine_value_and_derivatives_are_analytic():
    a, f, ph = 0.01, 1.3, 0.4
    w = 2 * math.pi * f
    d = as_signal(Sine(a, f, ph)).derivatives(T)
    arg = w * T + ph
    assert d[0] == pytest.approx(a * np.sin(arg), abs=1e-16)
    assert d[1] == pytest.approx(a * w * np.cos(arg), abs=1e-14)
    assert d[2] == pytest.approx(-a * w**2 * np.sin(arg), abs=1e-13)
    assert d[3] == pytest.approx(-a * w**3 * np.cos(arg), abs=1e-12)
    assert Sine(a, f, ph)(0.25) == pytest.approx(a * math.sin(w * 0.25 + ph), abs=1e-16)


def test_sum_of_terms_is_the_sum():
    s = Sine(0.01, 1.0) + Constant(0.002) + Sine(0.003, 5.0, 1.0)
    assert isinstance(s, Signal) and len(s.terms) == 3
    expected = (
        0.01 * np.sin(2 * np.pi * T) + 0.002 + 0.003 * np.sin(2 * np.pi * 5.0 * T + 1.0)
    )
    assert s(T) == pytest.approx(expected, abs=1e-16)
    assert sum([Sine(1.0, 1.0), Sine(2.0, 1.0)])(0.125) == pytest.approx(
        3.0 * math.sin(0.25 * math.pi), rel=1e-15
    )
    assert as_signal(None)(T) == pytest.approx(np.zeros_like(T))
    assert as_signal(0.5)(0.3) == 0.5


def test_step_and_ramp():
    assert Step(2.0, 0.5)(np.array([0.0, 0.4999, 0.5, 1.0])) == pytest.approx([0, 0, 2, 2])
    d = as_signal(Ramp(3.0, 1.0)).derivatives(np.array([0.5, 1.5]))
    assert d[0] == pytest.approx([0.0, 1.5]) and d[1] == pytest.approx([0.0, 3.0])
    assert not Step(1.0).smooth and not Ramp(1.0).smooth and Sine(1.0, 1.0).smooth


def test_kernel_channels_with_shared_sine_frequency():
    # y_d, Delta_1, Delta_2, mu at 1 Hz (phases equal and different) and F_L: each channel gets
    # exactly its own terms, whatever sin/cos the evaluation shares between rows
    sc = Scenario(
        reference=Sine(0.01, 1.0),
        uncertainty=Uncertainty(
            delta1=Sine(2.0, 1.0), delta2=Sine(2e9, 1.0, 0.3) + Step(1e8, 0.1),
            load_force=Sine(500.0, 1.0), mu=Sine(0.5, 1.0, 0.3) + Constant(0.1),
        ),
    )
    _, _, S, _ = sc.pack()
    sv = np.zeros(L.NSV)
    tmp = np.zeros(4)
    for t in (0.0, 0.05, 0.13, 0.7):
        eval_signals(S, t, sv, tmp)
        s0, s3 = math.sin(2 * math.pi * t), math.sin(2 * math.pi * t + 0.3)
        assert sv[L.SV_YD] == pytest.approx(0.01 * s0, abs=1e-17)
        assert sv[L.SV_DYD] == pytest.approx(0.01 * 2 * math.pi * math.cos(2 * math.pi * t))
        assert sv[L.SV_DELTA1] == pytest.approx(2.0 * s0, abs=1e-15)
        assert sv[L.SV_DELTA2] == pytest.approx(2e9 * s3 + (1e8 if t >= 0.1 else 0.0), rel=1e-14)
        assert sv[L.SV_FL] == pytest.approx(500.0 * s0, abs=1e-12)
        assert sv[L.SV_MU] == pytest.approx(0.5 * s3 + 0.1, abs=1e-15)


def test_band_limited_noise_is_reproducible_by_seed():
    a = BandLimitedNoise(rms=0.3, bandwidth=50.0, seed=11)
    b = BandLimitedNoise(rms=0.3, bandwidth=50.0, seed=11)
    c = BandLimitedNoise(rms=0.3, bandwidth=50.0, seed=12)
    t = np.linspace(0.0, 1.0, 257)
    assert np.array_equal(a(t), b(t))
    assert not np.allclose(a(t), c(t))
    assert a.rows() == b.rows()


def test_band_limited_noise_rms_and_band():
    n, B, rms = 32, 100.0, 0.25
    noise = BandLimitedNoise(rms=rms, bandwidth=B, seed=3, components=n)
    period = n / B  # the components are the harmonics k B/n, k = 1..n, of 1/period
    N = 4096
    t = np.arange(N) * period / N
    x = noise(t)
    # the RMS over one period is the requested RMS (exact for a multisine; sampling is exact
    # too because N exceeds twice the highest harmonic)
    assert np.sqrt(np.mean(x**2)) == pytest.approx(rms, rel=1e-10)
    spec = np.abs(np.fft.rfft(x)) / N
    assert np.all(spec[n + 1 :] < 1e-12)  # nothing above the bandwidth
    assert np.all(spec[1 : n + 1] > 1e-6)  # every component present
    assert spec[0] < 1e-12  # zero mean


def test_chirp_derivatives_are_consistent():
    c = as_signal(Chirp(0.02, f0=1.0, f1=20.0, duration=1.0, start=0.2))
    t = np.linspace(0.3, 1.1, 81)
    h = 1e-6
    d = c.derivatives(t)
    dp, dm = c.derivatives(t + h), c.derivatives(t - h)
    for k in range(3):  # central differences of order k against derivative k + 1
        fd = (dp[k] - dm[k]) / (2 * h)
        scale = np.max(np.abs(d[k + 1]))
        assert np.max(np.abs(fd - d[k + 1])) < 1e-6 * scale, k
    # the value at the end of the sweep: psi = 2 pi (f0 tau + (f1 - f0) tau^2 / (2 T))
    tau = 1.0
    psi = 2 * math.pi * (1.0 * tau + 0.5 * 19.0 * tau**2)
    assert c(1.2) == pytest.approx(0.02 * math.sin(psi), abs=1e-12)
    # inactive outside [start, start + duration]
    assert c.derivatives(np.array([0.1, 1.25])) == pytest.approx(np.zeros((4, 2)))


def test_as_tuple_gives_every_entry_in_order():
    """ehss.core.jit.as_tuple (how the kernel hoists P and I) returns exactly the vector."""
    from numba import njit

    from ehss.core import layout as Lay
    from ehss.core.jit import as_tuple

    NP, NI = Lay.NP, Lay.NI

    @njit
    def both(P, I_):
        return as_tuple(P, NP), as_tuple(I_, NI)

    P = np.arange(Lay.NP, dtype=np.float64) * 1.5
    I_ = np.arange(Lay.NI, dtype=np.int64) - 3
    tp, ti = both(P, I_)
    assert tp == tuple(P) and ti == tuple(I_)
