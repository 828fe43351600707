"""The batch runner (``ehss.simulation.batch``): a batch result equals the single-run result of
the same scenario exactly, whatever the number of threads, the chunking or the output target;
metrics tables equal ``Result.metrics``; runs that stop early are reported, not raised.

All scenarios are short (a few thousand steps), so the whole module runs in seconds once the
kernels are compiled (numba caches them on disk).
"""

from __future__ import annotations

import dataclasses
import math

import numba
import numpy as np
import pytest

import ehss
from ehss import (
    BC,
    ESMO,
    ESO,
    OCNCS,
    PID,
    BandLimitedNoise,
    InitialState,
    Limits,
    Mismatch,
    Plant,
    Scenario,
    SimSettings,
    Sine,
    Uncertainty,
)
from ehss.errors import ParameterError
from ehss.simulation.batch import Chunk, _padded_zeros, simulate_batch
from ehss.simulation.batch_store import METRIC_COLUMNS, BatchResults, load_batch, load_metrics

WALL_KEYS = ("wall_time_s", "ns_per_step")


def _scenarios() -> list[Scenario]:
    """Scenarios that differ in everything the batch has to stack: controller, observer,
    mode, dt, duration, log rate, number of signal rows, plant parameters, seed."""
    short = SimSettings(duration=0.004, dt=1e-6, log_rate=5e3)
    out = [ehss.paper_setup(name, sim=short) for name in ehss.CONTROLLERS]
    out += [
        Scenario(  # 2 reference terms, 64-row noise disturbance, mismatch, every step logged
            controller=OCNCS(k1=180.0, k2=1900.0, k3=210.0, kb=0.002),
            plant=Plant(mismatch=Mismatch(beta_e=0.8, B_p=1.3)),
            uncertainty=Uncertainty(delta1=BandLimitedNoise(0.5, 50.0, seed=3),
                                    delta2=Sine(1e9, 2.0)),
            reference=Sine(0.008, 1.5) + Sine(0.001, 4.0, 0.3),
            sim=SimSettings(duration=0.003, dt=1e-5, log_rate=None),
            seed=11, name="ocncs-noise",
        ),
        Scenario(  # sampled data, PID, no uncertainty rows at all
            controller=PID(), reference=Sine(0.01, 1.0), uncertainty=Uncertainty(),
            sim=SimSettings(duration=0.01, dt=1e-5, mode="sampled", Ts=1e-4, log_rate=2e3),
            seed=5, name="pid-sampled",
        ),
        Scenario(  # ESO on measured signals, numeric derivatives
            controller=BC(feed="measured", derivative="numeric", use_estimates=True),
            observer=ESO(omega=800.0, omega_p=1500.0),
            sim=SimSettings(duration=0.005, dt=1e-6, log_rate=1e4), name="bc-eso",
        ),
        Scenario(  # command-filtered OCNCS fed by the ESMO, started off the reference
            controller=OCNCS(derivative="filter", use_estimates=True, feed="observer"),
            observer=ESMO.paper_simulation(), initial=InitialState(x1=2e-4),
            sim=SimSettings(duration=0.002, dt=1e-6, log_rate=2e4), name="ocncs-filter",
        ),
    ]
    return out


def _diverging() -> list[Scenario]:
    return [
        # the printed BC signs are unstable (Sect. 4 i): stops as 'diverged' after ~1800 steps
        ehss.paper_setup("BC", sim=SimSettings(duration=0.02, dt=1e-5, log_rate=None),
                         signs="paper"),
        # a 1 Pa pressure limit stops the run at its first step: fewer than 3 samples to score
        Scenario(controller=BC(), plant=Plant(limits=Limits(pressure=1.0)),
                 uncertainty=Uncertainty(delta2=Sine(2e9, 1.0), delta1=Sine(2.0, 1.0)),
                 sim=SimSettings(duration=0.001, dt=1e-6), name="limit"),
    ]


@pytest.fixture(scope="module")
def scenarios():
    return _scenarios()


@pytest.fixture(scope="module")
def singles(scenarios):
    return [ehss.simulate(sc, raise_on_failure=False) for sc in scenarios]


@pytest.fixture(scope="module")
def batch(scenarios):
    return simulate_batch(scenarios)


def _same_run(a, b):
    """Exact equality of two results of the same scenario, the wall time aside."""
    assert a.names == b.names
    for name in a.names:
        assert np.array_equal(a[name], b[name], equal_nan=True), name
    assert a.status == b.status
    assert a.config == b.config
    assert a.seed == b.seed
    strip = lambda s: {k: v for k, v in s.items() if k not in WALL_KEYS}  # noqa: E731
    assert strip(a.stats) == strip(b.stats)


# ----------------------------------------------------------------------------- equality
def test_batch_equals_single_runs_exactly(batch, singles):
    assert len(batch) == len(singles)
    for b, s in zip(batch, singles, strict=True):
        assert len(b) > 2
        _same_run(b, s)


def test_results_do_not_depend_on_the_number_of_threads(scenarios, batch):
    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("numba runs with a single thread on this machine")
    previous = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = simulate_batch(scenarios)
        numba.set_num_threads(2)
        two = simulate_batch(scenarios)
    finally:
        numba.set_num_threads(previous)
    via_arg = simulate_batch(scenarios, threads=1)
    assert numba.get_num_threads() == previous  # the argument is restored after the call
    for a, b, c, d in zip(one, two, via_arg, batch, strict=True):
        _same_run(a, b)
        _same_run(a, c)
        _same_run(a, d)


def test_results_do_not_depend_on_chunking(scenarios, batch):
    for size in (1, 3):
        for a, b in zip(simulate_batch(scenarios, chunk_size=size), batch, strict=True):
            _same_run(a, b)


def test_repeated_scenarios_give_repeated_results(scenarios):
    sc = scenarios[3]
    res = simulate_batch([sc] * 5, chunk_size=2)
    for r in res[1:]:
        _same_run(r, res[0])


# ----------------------------------------------------------------------------- metrics
def _same_metrics(row, expected):
    for key, v in expected.items():
        got = row[key]
        if v is None:
            assert got == -1 or math.isnan(got), key
        elif isinstance(v, float) and math.isnan(v):
            assert math.isnan(got), key
        else:
            assert got == v, key


def test_metrics_table_equals_result_metrics(scenarios, singles):
    table = simulate_batch(scenarios, metrics_only=True)
    assert tuple(table) == METRIC_COLUMNS
    assert all(len(col) == len(scenarios) for col in table.values())
    for k, s in enumerate(singles):
        row = {c: table[c][k] for c in METRIC_COLUMNS}
        assert row["index"] == k and row["name"] == scenarios[k].name
        assert row["seed"] == scenarios[k].seed and row["status"] == s.status
        assert row["steps"] == s.stats["steps"]
        assert row["max_abs_z1"] == s.stats["max_abs_z1"]
        assert row["kb_violation_steps"] == s.stats["kb_violation_steps"]
        _same_metrics(row, s.metrics())
    # the kernel's max |z1| covers every step after t0, the logged PE only the logged samples
    z10 = np.array([abs(s["z1"][0]) for s in singles])
    assert np.all(np.maximum(table["max_abs_z1"], z10) >= table["pe"])


def test_window_applies_to_metrics_and_results(scenarios, singles):
    window = (0.001, 0.002)
    table = simulate_batch(scenarios, metrics_only=True, window=window)
    cut = simulate_batch(scenarios, window=window)
    for k, s in enumerate(singles):
        row = {c: table[c][k] for c in METRIC_COLUMNS}
        _same_metrics(row, s.metrics(window=window))
        _same_run(cut[k], s.window(*window))
        assert cut[k].t[0] >= window[0] and cut[k].t[-1] <= window[1]


# ----------------------------------------------------------------------------- streaming
def test_results_stream_to_disk_and_load_back_exactly(scenarios, batch, tmp_path):
    seen = []
    lazy = simulate_batch(scenarios, out=tmp_path / "runs", chunk_size=3,
                          progress=lambda done, total: seen.append((done, total)))
    assert isinstance(lazy, BatchResults)
    assert seen == [(3, 8), (6, 8), (8, 8)]
    assert sorted(p.name for p in (tmp_path / "runs").iterdir()) == [
        "manifest.json", "results-00000.npz", "results-00001.npz", "results-00002.npz"]
    again = load_batch(tmp_path / "runs")
    assert len(lazy) == len(again) == len(batch)
    for k, b in enumerate(batch):
        assert lazy[k].equals(b)  # exact, metadata included
        assert again[k].equals(b)
    assert again[-1].equals(batch[-1])
    assert [r.status for r in again[2:5]] == [r.status for r in batch[2:5]]
    with pytest.raises(IndexError):
        again[len(batch)]


def test_windowed_results_stream_to_disk(scenarios, tmp_path):
    window = (0.001, 0.002)
    lazy = simulate_batch(scenarios, out=tmp_path, window=window)
    for k, r in enumerate(simulate_batch(scenarios, window=window)):
        assert lazy[k].equals(r)


def test_metrics_stream_to_disk(scenarios, tmp_path):
    table = simulate_batch(scenarios, metrics_only=True, out=tmp_path, chunk_size=5)
    back = load_metrics(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "manifest.json", "metrics-00000.parquet", "metrics-00001.parquet"]
    for c in METRIC_COLUMNS:
        if table[c].dtype.kind == "f":
            assert np.array_equal(table[c], back[c], equal_nan=True), c
        else:
            assert list(table[c]) == list(back[c]), c
    with pytest.raises(ehss.EhssError):
        load_batch(tmp_path)  # a metrics directory holds no results


def test_out_must_not_hold_a_batch_already(scenarios, tmp_path):
    simulate_batch(scenarios[:1], out=tmp_path, metrics_only=True)
    with pytest.raises(ParameterError, match="already holds a batch"):
        simulate_batch(scenarios[:1], out=tmp_path)


# ----------------------------------------------------------------------------- failures
def test_runs_that_stop_early_are_reported_not_raised():
    scs = _diverging()
    res = simulate_batch(scs)
    table = simulate_batch(scs, metrics_only=True)
    for k, sc in enumerate(scs):
        single = ehss.simulate(sc, raise_on_failure=False)
        assert single.status == "diverged"
        _same_run(res[k], single)
        assert "run stopped at t =" in res[k].message
        assert table["status"][k] == "diverged"
    assert 1000 < table["steps"][0] < 2000 and np.isfinite(table["pe"][0])
    assert table["steps"][1] == 1
    assert math.isnan(table["pe"][1]) and table["n"][1] == -1  # nothing left to score


# ----------------------------------------------------------------------------- validation
def test_bad_input_is_refused_before_anything_runs(scenarios):
    sc = scenarios[0]
    with pytest.raises(ParameterError, match="sequence of Scenarios"):
        simulate_batch(sc)
    with pytest.raises(ParameterError, match=r"scenarios\[1\] is a dict"):
        simulate_batch([sc, {"controller": "BC"}])
    with pytest.raises(ParameterError, match="threads"):
        simulate_batch([sc], threads=0)
    with pytest.raises(ParameterError, match="threads"):
        simulate_batch([sc], threads=numba.config.NUMBA_NUM_THREADS + 1)
    with pytest.raises(ParameterError, match="chunk_size"):
        simulate_batch([sc], chunk_size=0)
    with pytest.raises(ParameterError, match="window"):
        simulate_batch([sc], window=(0.2, 0.1))
    with pytest.raises(ParameterError, match="does not overlap"):
        simulate_batch([sc], window=(10.0, 11.0))
    with pytest.raises(TypeError):
        simulate_batch([sc], metric_only=True)  # misspelled keyword


def test_barrier_start_outside_kb_names_the_scenario(scenarios):
    bad = scenarios[1].replace(initial=InitialState(x1=0.005))  # |z1(0)| = 5 mm > k_b = 1 mm
    with pytest.raises(ParameterError, match=r"scenarios\[2\].*k_b") as err:
        simulate_batch([scenarios[0], scenarios[1], bad])
    assert err.value.field == "scenarios[2].initial.x1"


def test_empty_batch():
    assert simulate_batch([]) == []
    table = simulate_batch([], metrics_only=True)
    assert tuple(table) == METRIC_COLUMNS and all(len(v) == 0 for v in table.values())


def test_single_runs_take_the_single_run_loop_itself_longest_first(scenarios, singles):
    # the scenarios outside lane groups run through the very compiled loop ehss.simulate
    # calls (no driver of their own to compile, no new specialisation of the loop), one
    # per thread, longest first, each reported as it finishes
    from ehss.simulation import kernel as K

    before = {n: set(getattr(K, n).signatures)
              for n in ("simulate_continuous", "simulate_sampled")}
    chunk = Chunk(scenarios, 0)
    seen: list[int] = []
    previous = numba.get_num_threads()
    numba.set_num_threads(1)  # one thread: they finish in the order they start
    try:
        chunk.run(False, seen.extend)
    finally:
        numba.set_num_threads(previous)
    assert sorted(seen) == list(range(len(scenarios)))
    assert {n: set(getattr(K, n).signatures) for n in before} == before
    for k, single in enumerate(singles):
        _same_run(chunk.result(k), single)
    for mode in ("continuous", "sampled"):  # each mode's loop in turn, longest first
        steps = [scenarios[k].sim.steps for k in seen if scenarios[k].sim.mode == mode]
        assert steps == sorted(steps, reverse=True)


def test_per_thread_rows_start_on_their_own_cache_line():
    # the state rows X[i] are written at every step by different threads: no shared lines
    for shape in ((5, 20), (3, 8), (2, 20, 24), (1, 1)):
        a = _padded_zeros(shape)
        assert a.shape[:-1] == shape[:-1] and a.shape[-1] >= shape[-1]
        assert a.flags.c_contiguous and a.ctypes.data % 64 == 0
        assert (a.strides[-2] if a.ndim > 1 else 64) % 64 == 0
        assert not a.any()


def test_default_chunks_are_balanced_in_whole_lane_groups():
    """Greedy filling of the log budget left a small last chunk (256 scenarios of 1 s at
    1 kHz: 226 + 30, the 14 short of a lane group through the single-run kernel); the default
    split keeps the greedy count with equal chunks, each a whole number of lane groups."""
    from ehss.simulation import batch as B
    from ehss.simulation.lanes import LANES

    budget = B.CHUNK_BYTES // B._ROW_BYTES
    for n in (256, 1000, 10_000):
        rows = [budget // 226] * n  # the 256-scenario benchmark's proportions
        bounds = B.chunk_bounds(rows, None, 2, [10**5] * n)
        assert bounds[0][0] == 0 and bounds[-1][1] == n
        assert all(b0 == a1 for (_, b0), (a1, _) in zip(bounds, bounds[1:], strict=False))
        sizes = [b - a for a, b in bounds]
        assert all(sum(rows[a:b]) <= budget for a, b in bounds)
        assert all(s % LANES == 0 for s in sizes[:-1])
        assert max(sizes) - min(sizes) <= LANES * len(sizes)  # rounding to lane groups only
    assert B.chunk_bounds([budget // 226] * 256, None, 2, [10**5] * 256) == [(0, 128), (128, 256)]
    assert B.chunk_bounds([10] * 10, 3, 2) == [(0, 3), (3, 6), (6, 9), (9, 10)]  # asked: as asked


def test_lane_groups_worth_is_decided_over_the_batch():
    """A structure's lane kernel compiles once, so whether it is worth it depends on the
    steps of the whole batch, not of the chunk at hand."""
    from ehss.simulation import batch as B
    from ehss.simulation.lanes import LANES

    sim = SimSettings(duration=0.01, dt=1e-5, log_rate=1e3)
    scs = [ehss.paper_setup("OCNCS", sim=sim)] * LANES
    chunk = B.Chunk(scs, 0)
    assert chunk.lane_groups(None)[0] == []  # 16 x 1000 steps: not worth a compile
    groups, rest = chunk.lane_groups(None, {B._coarse_key(scs[0]): B.LANES_MIN_STEPS})
    assert len(groups) == 1 and rest.size == 0
    assert chunk.lane_groups(None, {("other",): 10**9})[0] == []


def test_stiff_integrator_scenarios_run_in_a_batch_as_simulate_runs_them(tmp_path):
    """method='radau' in a batch: one scenario per thread, beside RK4 ones, each Result equal
    to simulate()'s (signals bit for bit, the solver's statistics, a barrier stop located as
    simulate() locates it), in memory and streamed to disk."""
    sim = SimSettings(duration=0.02, dt=1e-6, log_rate=2e3, method="radau", rtol=1e-8)
    stiff = [ehss.paper_setup(n, sim=sim, derivative="analytic") for n in ("ESMO-OCNCS", "BC")]
    tight = ehss.paper_setup("BC", sim=sim, derivative="analytic")  # crosses k_b: an event
    tight = tight.replace(controller=dataclasses.replace(tight.controller, kb=2e-5))
    rk4 = ehss.paper_setup("OCNCS", sim=SimSettings(duration=0.01, dt=1e-5, log_rate=1e3))
    scs = [stiff[0], rk4, stiff[1], tight]
    res = simulate_batch(scs, threads=2)
    for sc, r in zip(scs, res, strict=True):
        ref = ehss.simulate(sc, raise_on_failure=False)
        assert r.status == ref.status
        for name in ref.signals:
            np.testing.assert_array_equal(r[name], ref[name], err_msg=name)
        keep = {k: v for k, v in ref.stats.items() if k not in WALL_KEYS}
        assert {k: r.stats[k] for k in keep} == keep
    assert res[0].stats["method"] == "radau" and res[0].stats["accepted_steps"] > 0
    assert res[3].stats["barrier_event_time"] is not None
    assert res[3].stats["kb_violation_time"] > 0
    table = simulate_batch(scs, metrics_only=True, out=tmp_path / "m")
    assert list(table["status"]) == [r.status for r in res]
    np.testing.assert_array_equal(table["pe"][:3], [r.metrics()["pe"] for r in res[:3]])
