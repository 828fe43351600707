"""The single-run simulator: constraint violations ('raise' and 'record'), sampled-data mode with
zero-order hold, and the logging grid.

Constraint violations need a transient that no law can keep inside k_b. With the valve as the
plant input (``Plant(input='valve')``) the flow is limited by (3): at u = u_max and the damping
pressure B_p v / A_p, the cylinder moves at most ~0.15 m/s, while y_d = 0.05 sin(2 pi t) asks for
0.31 m/s from t = 0 with the plant at rest. So |z_1| must pass k_b = 1 mm within a few ms.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import ehss
from ehss.controllers import BC, OCNCS
from ehss.observers import ESMO
from ehss.plant import HydraulicParameters, Plant
from ehss.signals import Sine
from ehss.simulation import Scenario, SimSettings, simulate

HP = HydraulicParameters()
KB = 1e-3


def test_valve_cannot_follow_the_fast_reference():
    # the argument of the module docstring, in numbers
    v_ref = 0.05 * 2 * math.pi
    p_damp = HP.B_p * v_ref / HP.A_p
    q_max = HP.Q_r * math.sqrt((HP.p_s - p_damp) / HP.dp_r)
    assert q_max / HP.A_p < 0.5 * v_ref


def _fast(on_violation, estimates=False):
    ctrl = OCNCS.paper_simulation(on_violation=on_violation, use_estimates=estimates)
    return Scenario(
        controller=ctrl, observer=ESMO.paper_simulation() if estimates else None,
        plant=Plant(input="valve"), reference=Sine(0.05, 1.0),
        sim=SimSettings(duration=0.05, dt=1e-6, log_rate=1000.0),
    )


@pytest.mark.parametrize("estimates", [False, True], ids=["OCNCS", "ESMO-OCNCS"])
def test_violation_raises_with_time_state_and_partial_result(estimates):
    with pytest.raises(ehss.ConstraintViolationError, match=r"\|z1\| reached k_b = 0\.001 m") as ei:
        simulate(_fast("raise", estimates))
    e = ei.value
    assert isinstance(e, ehss.SimulationError) and isinstance(e, ehss.EhssError)
    assert "on_violation='record'" in str(e)
    # measured: stops at t = 3.323 ms
    assert 1e-3 < e.time < 0.01
    z1 = e.state["x1"] - 0.05 * math.sin(2 * math.pi * e.time)
    assert abs(z1) >= KB and abs(z1) < 1.01 * KB  # stopped at the first step beyond k_b
    assert set(e.state) >= {"x1", "x2", "x3", "x_hat1", "Delta_hat1", "Delta_hat2"}
    r = e.result
    assert r.status == "constraint_violated"
    assert r.message == str(e)
    assert 1 <= len(r) <= int(e.time * 1000) + 1  # the 1 kHz samples logged before the stop
    assert r.t[-1] <= e.time
    assert np.all(np.abs(r["z1"]) < KB)


def test_record_mode_finishes_and_counts_violations():
    with pytest.raises(ehss.ConstraintViolationError) as ei:
        simulate(_fast("raise"))
    r = simulate(_fast("record"))
    assert r.status == "ok" and len(r) == 51
    assert r.stats["kb_violation_steps"] > 0
    # the recorded run is the same trajectory up to the first violation
    assert r.stats["kb_first_violation"] == pytest.approx(ei.value.time, abs=1e-12)
    m = r.metrics(kb=KB)
    assert m["kb_violations"] > 0
    assert m["kb_first_violation"] >= r.stats["kb_first_violation"]
    assert r.stats["max_abs_z1"] > KB
    assert np.all(np.isfinite(r["u"])) and np.max(np.abs(r["u"])) <= HP.u_max


def test_raise_on_failure_false_returns_the_partial_result():
    r = simulate(_fast("raise"), raise_on_failure=False)
    assert r.status == "constraint_violated"
    assert "k_b" in r.message
    assert r.t[-1] < 0.01


# ----------------------------------------------------------------------------- sampled data
def _sampled(ctrl, plant=None, duration=0.5):
    return Scenario(
        controller=ctrl, plant=plant or Plant(),
        sim=SimSettings(duration=duration, mode="sampled", Ts=1e-3, dt=1e-4, log_rate=1e4),
    )


def _blocks(x, m=10):
    """Split a log at one row per step into the rows of each control period."""
    n = (len(x) - 1) // m * m
    return x[:n].reshape(-1, m)


def test_sampled_bc_experiment_tracks_with_held_flow():
    r = simulate(_sampled(BC.paper_experiment()))
    assert r.status == "ok" and len(r) == 5001
    m = r.metrics()
    assert m["pe"] < 8e-4  # measured 4.3e-4 (start-up transient)
    assert r.metrics(window=(0.25, 0.5))["pe"] < 2e-5  # measured 5.3e-6
    # zero-order hold: Q_L is constant over each 1 ms sample and changes at the sample instants
    for sig in ("Q_L", "u"):
        b = _blocks(r[sig])
        assert np.array_equal(b, np.repeat(b[:, :1], 10, axis=1)), sig
    heads = _blocks(r["Q_L"])[:, 0]
    assert np.count_nonzero(np.diff(heads)) > 0.9 * (len(heads) - 1)
    assert _blocks(r.t)[:, 0] == pytest.approx(np.arange(len(heads)) * 1e-3, abs=1e-12)


def test_sampled_ocncs_experiment_on_the_valve():
    # OCNCS experimental gains driving the valve (the bench); the voltage is held, the flow
    # follows the load pressure within each sample
    r = simulate(_sampled(OCNCS.paper_experiment(), plant=Plant(input="valve")))
    assert r.status == "ok"
    assert r.metrics()["pe"] < 5e-4  # measured 2.2e-4
    assert r.stats["kb_violation_steps"] == 0
    b = _blocks(r["u"])
    assert np.array_equal(b, np.repeat(b[:, :1], 10, axis=1))
    assert np.max(np.abs(r["u"])) <= HP.u_max
    q = _blocks(r["Q_L"])
    assert np.any(q[:, 1:] != q[:, :1])  # Q_L = (3) at the held u and the changing p_L


def test_sampled_and_continuous_agree_for_a_fast_sample():
    # Ts -> dt: the sampled loop approaches the continuous one (BC experimental gains, 0.1 s;
    # measured difference 0.035 % of max|z1| at Ts = 1e-5 s, 3 % at Ts = 1e-3 s)
    sims = [
        SimSettings(duration=0.1, dt=1e-6, log_rate=1000.0),
        SimSettings(duration=0.1, dt=1e-6, mode="sampled", Ts=1e-5, log_rate=1000.0),
    ]
    rs = [simulate(Scenario(controller=BC.paper_experiment(), sim=s)) for s in sims]
    late = rs[0].t >= 0.02
    err = np.max(np.abs(rs[0]["z1"] - rs[1]["z1"])[late])
    assert err < 2e-3 * np.max(np.abs(rs[0]["z1"])[late])


# ----------------------------------------------------------------------------- log grid
@pytest.mark.parametrize(
    "duration, dt, rate", [(0.05, 1e-6, 1000.0), (0.02, 1e-5, 500.0), (0.01, 2e-6, 10000.0)]
)
def test_log_is_decimated_to_the_log_rate(duration, dt, rate):
    r = simulate(Scenario(controller=BC(), sim=SimSettings(duration=duration, dt=dt,
                                                           log_rate=rate)))
    assert len(r) == round(duration * rate) + 1
    assert r.t == pytest.approx(np.arange(len(r)) / rate, abs=1e-12)
    assert r.stats["steps"] == round(duration / dt)


def test_log_every_step_without_log_rate():
    r = simulate(Scenario(controller=BC(), sim=SimSettings(duration=1e-3, dt=1e-5,
                                                           log_rate=None)))
    assert len(r) == 101
    assert np.diff(r.t) == pytest.approx(np.full(100, 1e-5), rel=1e-9)


def test_result_metadata():
    sc = Scenario(controller=BC(), seed=17, name="meta",
                  sim=SimSettings(duration=0.01, dt=1e-5))
    r = simulate(sc)
    assert r.seed == 17 and r.version == ehss.__version__
    assert r.config["name"] == "meta" and r.config["controller"]["type"] == "BC"
    assert r.stats["steps"] == 1000 and r.stats["kb_violation_steps"] == 0
    assert r.status == "ok" and r.message == ""


def test_start_time_shifts_the_run():
    r = simulate(Scenario(controller=OCNCS(), sim=SimSettings(duration=0.01, dt=1e-6, t0=0.25)))
    assert r.t[0] == 0.25 and r.t[-1] == pytest.approx(0.26, abs=1e-12) and len(r) == 11
    # the plant starts on the reference at t0 (x1(t0) = y_d(t0) = 0.01 m) and stays within k_b
    assert r["x1"][0] == pytest.approx(0.01, abs=1e-15)
    assert r["y_d"] == pytest.approx(0.01 * np.sin(2 * np.pi * r.t), abs=1e-15)
    assert r.stats["max_abs_z1"] < 1e-5  # measured 2.4e-7
