"""The batch kernel over SIMD lanes (``ehss.simulation.lanes``): for every structure it runs, each
scenario's result equals its single run bit for bit, whatever the group it lands in, the lanes
that stop early beside it, the number of threads or the filling of a partial group.

Five structures (each compiles one group kernel, cached on disk afterwards) cover the laws'
modes: the OCNCS with numeric derivatives and every signal kind; the ESMO-OCNCS with estimates
and barrier violations recorded; the ESMO-RABC with command filters and projection; the printed
BC signs (diverging lanes beside healthy ones); a PID driving the valve voltage into the
two-chamber plant with spool dynamics, Stribeck friction and end stops, fed by measurements.
"""

from __future__ import annotations

import numpy as np
import pytest

import ehss
from ehss import (
    BC,
    ESMO,
    OCNCS,
    PID,
    RABC,
    BandLimitedNoise,
    Chirp,
    Constant,
    Friction,
    InitialState,
    Mismatch,
    Plant,
    Ramp,
    Scenario,
    SimSettings,
    Sine,
    Step,
    Uncertainty,
)
from ehss.core import layout as L
from ehss.errors import ParameterError
from ehss.plant.realistic import EndStops, SpoolDynamics
from ehss.simulation import lanes
from ehss.simulation.batch import Chunk, simulate_batch

WALL_KEYS = ("wall_time_s", "ns_per_step")
SHORT = SimSettings(duration=0.004, dt=1e-5, log_rate=2e3)


def _same_run(a, b):
    assert a.names == b.names
    for name in a.names:
        assert np.array_equal(a[name], b[name], equal_nan=True), name
    assert a.status == b.status
    assert (a.message or "") in (b.message or "")  # simulate() adds where the result is kept
    strip = lambda s: {k: v for k, v in s.items() if k not in WALL_KEYS}  # noqa: E731
    assert strip(a.stats) == strip(b.stats)


def _ocncs(n: int) -> list[Scenario]:
    """One structure: every signal kind on the reference and the uncertainty channels; gains,
    amplitudes, frequencies, mismatch, k_b differ; in two lanes a large disturbance step makes
    the run diverge beside the others."""
    rng = np.random.default_rng(1)
    out = []
    for i in range(n):
        g = rng.uniform(0.9, 1.1, 3)
        kb = 1e-3 * rng.uniform(0.8, 1.2)
        kick = 5e3 if i in (2, 5) else 0.5
        out.append(Scenario(
            controller=OCNCS(k1=200.0 * g[0], k2=2000.0 * g[1], k3=200.0 * g[2], kb=kb,
                             derivative="numeric"),
            plant=Plant(mismatch=Mismatch(beta_e=rng.uniform(0.8, 1.2), m=rng.uniform(0.9, 1.1))),
            uncertainty=Uncertainty(
                delta1=Sine(rng.uniform(1.0, 3.0), 1.0) + Step(kick, 0.001 + 1e-4 * (i % 3)),
                delta2=Sine(rng.uniform(1e9, 3e9), 1.0) + BandLimitedNoise(1e8, 200.0, seed=i,
                                                                           components=8),
                load_force=Ramp(100.0 * (i + 1), 0.002) + Constant(5.0 * i),
                mu=Chirp(1e-3, 1.0, 50.0, 0.003, start=0.0005),
            ),
            reference=Sine(0.01 * rng.uniform(0.8, 1.2), rng.uniform(0.8, 1.2))
            + Sine(1e-4, 7.0, 0.2 * i),
            sim=SHORT, seed=i, name=f"ocncs-{i}",
        ))
    return out


def _esmo_ocncs(n: int) -> list[Scenario]:
    """The proposed scheme with analytic derivatives and 'record' mode; a disturbance step
    drives |z_1| towards a tightened k_b in every fourth lane, and the barrier holds it."""
    base = ehss.paper_setup("ESMO-OCNCS", sim=SHORT)
    out = []
    for i in range(n):
        ctrl = OCNCS(k1=200.0 + 10 * i, kb=1e-3 if i % 4 else 4e-4, use_estimates=True,
                     derivative="analytic", on_violation="record")
        u = base.uncertainty
        kick = Step(1e3 if i % 4 == 0 else 0.0, 0.001)
        out.append(base.replace(controller=ctrl, initial=InitialState(x1=1e-4 * (i % 2)),
                                uncertainty=Uncertainty(delta1=u.delta1 + kick, delta2=u.delta2),
                                name=f"esmo-ocncs-{i}", seed=100 + i))
    return out


def _rabc(n: int) -> list[Scenario]:
    base = ehss.paper_setup("ESMO-RABC", sim=SHORT)
    return [
        base.replace(controller=RABC(k1=130.0 + 5 * i, derivative="filter", tau2=1e-12 * (i + 1),
                                     projection=0.2 + 0.05 * i),
                     observer=ESMO.paper_simulation(), name=f"rabc-{i}")
        for i in range(n)
    ]


def _bc_paper_signs(n: int) -> list[Scenario]:
    """The printed BC signs diverge (Sect. 4 i); with smaller gains some lanes last longer."""
    sim = SimSettings(duration=0.03, dt=1e-5, log_rate=1e3)
    return [
        ehss.paper_setup("BC", sim=sim, signs="paper").replace(
            controller=BC(k1=319.0, k2=300.0 * (0.2 + 0.3 * i), k3=300.0, signs="paper",
                          derivative="numeric"),
            name=f"bc-paper-{i}")
        for i in range(n)
    ]


def _pid_two_chamber(n: int) -> list[Scenario]:
    out = []
    for i in range(n):
        plant = Plant(model="two_chamber", input="valve",
                      spool=SpoolDynamics(order=2, bandwidth_hz=80.0 + 10 * i),
                      friction=Friction(coulomb=50.0 + 10 * i, viscous=100.0),
                      end_stops=EndStops(-0.012, 0.012),
                      mismatch=Mismatch(beta_e=0.9 + 0.02 * i))
        out.append(Scenario(controller=PID(kp=0.02 + 0.001 * i, kd=1e-5, feed="measured"),
                            plant=plant, reference=Sine(0.008, 2.0 + 0.1 * i),
                            uncertainty=Uncertainty(load_force=Sine(200.0, 3.0)),
                            sim=SHORT, name=f"pid-two-chamber-{i}"))
    return out


STRUCTURES = {
    "ocncs-signals": _ocncs,
    "esmo-ocncs-record": _esmo_ocncs,
    "esmo-rabc-filter": _rabc,
    "bc-paper-signs": _bc_paper_signs,
    "pid-two-chamber": _pid_two_chamber,
}


@pytest.fixture(scope="module", params=sorted(STRUCTURES))
def case(request):
    n = lanes.LANES + 3  # one full group and a partial one (filled by repetition)
    scs = STRUCTURES[request.param](n)
    singles = [ehss.simulate(sc, raise_on_failure=False) for sc in scs]
    return request.param, scs, singles


def test_scenarios_of_a_case_share_one_structure(case):
    _name, scs, _ = case
    chunk = Chunk(scs, 0)
    groups, rest = chunk.lane_groups(True)
    assert rest.size == 0
    assert len(groups) == 2
    assert len({key for key, _ in groups}) == 1


def test_lane_groups_equal_single_runs_exactly(case):
    _name, scs, singles = case
    for a, b in zip(simulate_batch(scs, lanes=True), singles, strict=True):
        _same_run(a, b)


def test_lane_groups_do_not_depend_on_threads_or_order(case):
    _name, scs, singles = case
    order = list(range(len(scs)))[::-1]  # other neighbours in each group
    res = simulate_batch([scs[k] for k in order], lanes=True, threads=1)
    for k, r in zip(order, res, strict=True):
        _same_run(r, singles[k])


def test_cases_exercise_what_they_claim(case):
    name, _scs, singles = case
    statuses = {r.status for r in singles}
    if name == "ocncs-signals":
        assert statuses == {"ok", "diverged"}  # lanes stop beside running ones
    elif name == "bc-paper-signs":
        assert "diverged" in statuses
    elif name == "esmo-ocncs-record":
        assert statuses == {"ok"}
        tight = [r for r, sc in zip(singles, _scs, strict=True) if sc.controller.kb < 1e-3]
        assert tight and all(4e-4 > r.stats["max_abs_z1"] > 2e-4 for r in tight)
    else:
        assert statuses == {"ok"}


def test_mixed_batch_splits_into_groups_and_single_runs():
    """Sampled-data scenarios and structures with few scenarios take the single-run kernel in
    auto mode; the results are the same either way."""
    scs = _ocncs(lanes.LANES) + [
        ehss.paper_setup("OCNCS", sim=SimSettings(duration=0.004, dt=1e-5, mode="sampled",
                                                  Ts=1e-4)),
        ehss.paper_setup("BC", sim=SHORT),
    ]
    chunk = Chunk(scs, 0)
    groups, rest = chunk.lane_groups(True)
    assert len(groups) == 2 and list(rest) == [lanes.LANES]  # the sampled one
    groups, rest = chunk.lane_groups(None)  # auto: too few steps for a group kernel
    assert groups == [] and rest.size == len(scs)
    for a, b in zip(simulate_batch(scs, lanes=True), simulate_batch(scs, lanes=False),
                    strict=True):
        _same_run(a, b)


def test_structure_key_ignores_values_and_table_padding():
    a, b = _ocncs(2)
    ca = Chunk([a, b], 0)
    assert lanes.structure_key(ca.I[0], ca.S[0]) == lanes.structure_key(ca.I[1], ca.S[1])
    padded = np.vstack([ca.S[0], np.zeros((3, L.SIG_COLS))])
    assert lanes.structure_key(ca.I[0], padded) == lanes.structure_key(ca.I[0], ca.S[0])
    other = Chunk([ehss.paper_setup("BC", sim=SHORT)], 0)
    assert lanes.structure_key(other.I[0], other.S[0]) != lanes.structure_key(ca.I[0], ca.S[0])


def test_lanes_option_is_checked():
    with pytest.raises(ParameterError, match="lanes must be True, False or None"):
        simulate_batch(_ocncs(1), lanes="yes")


@pytest.mark.parametrize("name", sorted(STRUCTURES))
def test_rows_outside_live_rows_have_zero_derivative(name):
    """The lane kernel integrates only ``live_rows``; that is exact only if every other row's
    derivative is exactly zero (X + h * 0 = X), which this checks on the closed loop of each
    structure at a perturbed state (where every live derivative moves)."""
    from ehss.signals import eval_signals
    from ehss.simulation.kernel import (
        WCOLS,
        Loop,
        closed_loop_rhs_call,
        init_command_filters,
        workspace,
    )

    sc = STRUCTURES[name](1)[0]
    P, I, S, X0 = sc.pack()
    X = X0.copy()
    init_command_filters(sc.sim.t0, X, S, P, I, workspace())
    X[L.X_X1] += 1e-5
    X[L.X_X2] += 1e-3
    sv = np.zeros(WCOLS)
    eval_signals(S, sc.sim.t0 + 1e-3, sv, np.zeros(WCOLS))
    mem, dX, aux, inj, io = (np.zeros(WCOLS) for _ in range(5))
    closed_loop_rhs_call(sc.sim.t0 + 1e-3, X, sv, dX, Loop(P, I, mem, aux, inj, io))
    live = lanes.live_rows(sc)
    dead = [r for r in range(L.NX) if r not in live]
    assert np.all(dX[dead] == 0.0), [r for r in dead if dX[r] != 0.0]
    assert np.all(dX[[L.X_X1, L.X_X2, L.X_X3]] != 0.0)


def test_nlanes_is_lanes():
    from numba import njit

    @njit
    def count(B, brows):
        return lanes.nlanes(B, brows)

    for rows in (1, 7):
        assert count(lanes.buffer(rows), lanes.buffer_rows(rows)) == lanes.LANES
