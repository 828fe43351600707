"""The real-time target (ehss.realtime.runtime) against the in-process bench behind the
datagram codec (MockBackend): it equals ehss.simulate, each fault latches FAULT within 3
ticks with 0 V written and the cause recorded, the log on disk loads as a Result, a
parameter change takes effect at one tick, and a tick allocates nothing that stays."""

import inspect
import time
import tracemalloc

import numpy as np
import pytest

import ehss
from ehss.core import layout as L
from ehss.plant import Bench
from ehss.realtime import protocol as pr
from ehss.realtime.bench import BenchCore, Injection
from ehss.realtime.links import LinkFaults, MockBackend
from ehss.realtime.runtime import RingLog, RtSettings, Target, load_rt_log

ONSET = 100


def _scenario(bench=True, duration=0.3, controller=None, observer=None):
    return ehss.Scenario(
        controller=controller or ehss.BC.paper_experiment(feed="measured"),
        observer=observer,
        plant=ehss.Plant(input="valve"),
        sim=ehss.SimSettings(duration=duration, dt=1e-4, mode="sampled", Ts=1e-3,
                             log_rate=1000.0),
        bench=Bench() if bench else None,
        seed=3,
    )


def _target(sc, folder=None, faults=None, injections=(), writes=None, **rt):
    rt.setdefault("paced", False)
    be = MockBackend(BenchCore(sc, injections), faults,
                     on_request=None if writes is None else
                     (lambda *a: writes.append(a)))
    return Target(sc, RtSettings.from_table(rt, sc), be, folder)


@pytest.mark.parametrize("bench", [False, True], ids=["ideal", "bench"])
def test_unpaced_target_equals_simulate(bench):
    sc = _scenario(bench, controller=ehss.OCNCS.paper_experiment(feed="measured",
                                                                 use_estimates=True),
                   observer=ehss.ESMO.paper_experiment())
    sim = ehss.simulate(sc)
    res = _target(sc).run()
    assert res.status == "ok" and len(res) == len(sim) == 301
    for name in ("t", "y", "y_measured", "p_L_measured", "u", "x_hat1", "x_hat2", "x_hat3",
                 "Delta_hat1", "y_d", "z1", "x2", "x3"):
        np.testing.assert_allclose(res[name], sim[name], rtol=0, atol=1e-15 * (
            1 + np.abs(sim[name]).max()), err_msg=name)
    assert res.units["u"] == sim.units["u"] == "V"
    assert res.metrics()["rmse"] == pytest.approx(sim.metrics()["rmse"], rel=1e-12)


def _check_fault(res, folder, writes, cause, onset=ONSET, within=3, dac=True):
    faults = res.stats["faults"]
    assert res.status == "interrupted"
    assert faults and faults[0]["cause"] in ((cause,) if isinstance(cause, str) else cause)
    tick = faults[0]["tick"]
    assert onset <= tick <= onset + within - 1, faults[0]
    # 0 V written in the fault's own tick, and after it
    at = [w for w in writes if w[0] == tick and w[1] & pr.Q_ADVANCE]
    assert at and at[-1][3] == 0.0 and at[-1][1] & pr.Q_SAFE
    assert at[-1][2] == (2048 if dac else 0)  # the 12-bit D/A's mid-scale code is 0 V
    assert writes[-1][3] == 0.0 and writes[-1][1] & pr.Q_SAFE
    # the log on disk is intact and loads as the same Result
    disk = load_rt_log(folder)
    assert len(disk) == tick + 1 and disk["state"][-1] == 3  # FAULT
    assert disk["fault_cause"][-1] > 0
    np.testing.assert_array_equal(disk["y"], res["y"])
    return faults[0]


LINK_CASES = {
    "reply_dropped": ([("reply", "drop", ONSET, 10**9)], "link_timeout"),
    "request_dropped": ([("request", "drop", ONSET - 1, 10**9)], "link_timeout"),
    "reply_delayed": ([("reply", "delay", ONSET, 10**9)], "link_timeout"),
    "reply_duplicated": ([("reply", "duplicate", ONSET - 1, 10**9)], "link_errors"),
    "reply_reordered": ([("reply", "reorder", ONSET, 10**9)], "link_errors"),
    "reply_corrupted": ([("reply", "corrupt", ONSET, 10**9)], "link_errors"),
}


@pytest.mark.parametrize("case", sorted(LINK_CASES))
def test_link_faults_latch_within_three_ticks(case, tmp_path):
    rules, cause = LINK_CASES[case]
    sc = _scenario()
    writes = []
    res = _target(sc, tmp_path, LinkFaults(rules), writes=writes).run()
    _check_fault(res, tmp_path, writes, cause)


def test_a_lone_lost_datagram_is_tolerated():
    sc = _scenario()
    res = _target(sc, None, LinkFaults([("reply", "drop", ONSET, ONSET)])).run()
    assert res.status == "ok" and res.stats["target"]["missed_replies"] == 1
    assert res["reply_missed"][ONSET] == 1.0 and res["reply_missed"].sum() == 1.0
    # the command was held over the missed tick
    assert res["u_cmd"][ONSET] == res["u_cmd"][ONSET - 1]


@pytest.mark.parametrize("kind,bench,cause", [
    ("wire_break", True, "wire_break"), ("nan", False, "bad_reading"),
    ("stall", True, ("link_timeout", "link_errors")),
])
def test_bench_faults(kind, bench, cause, tmp_path):
    sc = _scenario(bench)
    writes = []
    res = _target(sc, tmp_path, injections=(Injection(kind, ONSET, 1),), writes=writes).run()
    f = _check_fault(res, tmp_path, writes, cause, dac=bench)
    if kind == "wire_break":
        assert f["values"]["channel"] == "pressure_1" and f["values"]["status"] == 1


def test_nonfinite_command_stroke_and_barrier(tmp_path):
    sc = _scenario()
    writes = []
    tg = _target(sc, tmp_path / "u", writes=writes)
    real = tg.controller._control_sample
    calls = []

    def bad_law(t, X, sv, dX, lp):
        real(t, X, sv, dX, lp)
        mem = lp.mem
        if mem is tg.controller._mem:  # a tick's call, not the warm-up's on copies
            calls.append(t)
        if len(calls) > ONSET:
            mem[L.M_UP] = np.nan

    tg.controller._control_sample = bad_law
    _check_fault(tg.run(), tmp_path / "u", writes, "bad_command")
    # stroke: the sine of 10 mm against a 5 mm limit
    writes = []
    res = _target(sc, tmp_path / "s", writes=writes, stroke=0.005).run()
    f = res.stats["faults"][0]
    assert f["cause"] == "stroke" and abs(f["values"]["x1"]) > 0.005
    assert abs(res["y_measured"][-2]) <= 0.005 < abs(f["values"]["x1"])
    # |z1| >= k_b as a fault, or recorded
    res = _target(sc, None, kb=1e-5, on_barrier="fault").run()
    assert res.stats["faults"][0]["cause"] == "barrier"
    res = _target(sc, None, kb=1e-5, on_barrier="record").run()
    assert res.status == "ok" and res.stats["target"]["barrier_hits"] > 0


def test_garbage_never_reaches_the_law():
    sc = _scenario()
    tg = _target(sc, None, LinkFaults([("reply", "corrupt", 5, 10**9)]), link_error_limit=1e9,
                 max_missed=10**6)
    calls = []
    real = tg.controller._control_sample

    def law(*a):
        if a[4].mem is tg.controller._mem:  # a tick's call, not the warm-up's on copies
            calls.append(a[0])
        real(*a)

    tg.controller._control_sample = law
    res = tg.run(ticks=50, stop_on_fault=False)
    assert len(calls) == 5  # ticks 0..4 only: every later reply was garbage
    assert res.stats["target"]["link_errors"] == 45


def test_overrun_fault_after_the_grace(tmp_path):
    sc = _scenario()
    tg = _target(sc, tmp_path, paced=True, overrun_grace=20, overrun_limit=3.0)
    real = tg.controller._control_sample
    n = [0]

    def slow(*a):
        n[0] += a[4].mem is tg.controller._mem
        if n[0] > 30:
            time.sleep(2.5e-3)
        real(*a)

    tg.controller._control_sample = slow
    res = tg.run(ticks=200)
    f = res.stats["faults"][0]
    assert f["cause"] == "overrun" and 30 <= f["tick"] <= 32 + 5
    assert res.stats["target"]["overruns"] >= 3


def test_host_heartbeat_lost():
    sc = _scenario(duration=5.0)
    tg = _target(sc, None, heartbeat_timeout=0.05)
    real = tg.controller._control_sample
    n = [0]

    def law(*a):
        n[0] += a[4].mem is tg.controller._mem
        if n[0] == 10:  # a host attached at tick 9, then silent
            tg.safety.heartbeat(time.monotonic_ns())
        real(*a)

    tg.controller._control_sample = law
    res = tg.run()
    f = res.stats["faults"][0]
    assert f["cause"] == "heartbeat"
    assert 0.05 < f["values"]["silent_s"] < 0.05 + 0.05  # checked every tick


def test_parameter_change_takes_effect_at_one_tick():
    sc = _scenario()
    tg = _target(sc)
    base = tg.run(ticks=200)
    tg2 = _target(sc)
    real = tg2.controller._control_sample
    n = [0]

    def law(*a):
        n[0] += a[4].mem is tg2.controller._mem
        if n[0] == 120:  # queued during tick 119: applied at the boundary of tick 120
            tg2.set_parameters({"controller.k1": 2 * sc.controller.k1})
        real(*a)

    tg2.controller._control_sample = law
    res = tg2.run(ticks=200)
    assert res["param_epoch"][119] == 0 and res["param_epoch"][120] == 1
    np.testing.assert_array_equal(res["u"][:120], base["u"][:120])
    assert res["u"][120] != base["u"][120]
    assert tg2.param_log == [{"tick": 120, "epoch": 1, "changes": {"controller.k1":
                                                                  2 * sc.controller.k1}}]
    with pytest.raises(ehss.ParameterError):
        tg2.set_parameters({"controller.feed": "observer"})  # structure: refused
    with pytest.raises(ehss.ParameterError):
        tg2.set_parameters({"controller.k1": -1.0})  # validated like a config


def _loop_traces(flush_lines):
    """A measure of the traced blocks the loop itself holds: without the writer thread's chunk
    in flight (any frame in ``RingLog._flush``: its copy of the rows and the file being
    written; the thread runs concurrently, so the instant it is sampled at must not matter)
    and without the measurement's own bookkeeping (tracemalloc's objects, this file's)."""
    from ehss.realtime import runtime

    fname = runtime.__file__

    own = {tracemalloc.__file__, __file__}  # compared by hand: Filter's fnmatch caches regexes

    def measure():
        return sum(t.size for t in tracemalloc.take_snapshot().traces
                   if t.traceback[-1].filename not in own  # most recent frame
                   and not any(f.filename == fname and f.lineno in flush_lines
                               for f in t.traceback))
    return measure


def test_no_allocation_retained_per_tick(tmp_path):
    """Traced memory inside the running loop, between tick 1000 and tick 3000: what the ticks
    allocate is freed (the floats of the arithmetic) or was allocated up front (the ring, the
    timing arrays); only the writer thread's list of chunk files grows, by one path a chunk."""
    sc = _scenario(duration=10.0)
    _target(sc).run(ticks=300)  # warm every call path
    # a ring that holds every row: unpaced (and slowed by tracemalloc), the loop may outrun the
    # writer thread, and a full ring drops rows by design (counted in log_rows_dropped)
    tg = _target(sc, tmp_path, chunk_rows=500, ring_rows=4000)
    real = tg.controller._control_sample
    n = [0]
    seen = {}
    lines, first = inspect.getsourcelines(RingLog._flush)  # before tracing: linecache grows
    measure = _loop_traces(range(first, first + len(lines)))

    def law(*a):
        n[0] += a[4].mem is tg.controller._mem
        if n[0] in (1000, 3000):
            seen[n[0]] = measure()
        real(*a)

    tg.controller._control_sample = law
    tracemalloc.start(16)
    try:
        res = tg.run(ticks=3001)
    finally:
        tracemalloc.stop()
    assert res.status == "ok" and len(res) == 3001
    grown = seen[3000] - seen[1000]
    assert grown < 4 * 1024, f"{grown} bytes retained over 2000 ticks"


def test_a_plugin_law_runs_its_own_compiled_family():
    import dataclasses
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parents[1] / "examples"))
    from custom_controller import SlidingMode

    sc = dataclasses.replace(
        ehss.paper_setup("OCNCS"), controller=SlidingMode(feed="measured"),
        sim=ehss.SimSettings(duration=0.05, dt=1e-5, mode="sampled", Ts=1e-4,
                             log_rate=1e4))
    sim = ehss.simulate(sc)
    tg = _target(sc)
    res = tg.run()
    assert tg.fused  # the plug-in's law compiled into the tick (rt_tick's copy for its family)
    assert len(res) == len(sim) == 501
    np.testing.assert_array_equal(res["u"], sim["u"])
    np.testing.assert_array_equal(res["y"], sim["y"])


def test_the_default_stroke_fault_is_the_end_stop_of_the_cylinder():
    """With no [plant.limits] stroke, the target trips where the two-chamber cylinder's end
    stop is (half its stroke), and at the simulator's limit for the load-pressure model."""
    from ehss.paper.bench_setup import experiment_setup
    from ehss.paper.scenarios import paper_setup
    from ehss.realtime.safety import default_limits

    sc = experiment_setup("BC", duration=0.01)
    assert default_limits(sc)["stroke"] == pytest.approx(sc.plant.stroke / 2)
    assert default_limits(paper_setup("BC"))["stroke"] == 1.0


def test_two_chamber_target_leaves_out_the_chamber_states_it_never_receives():
    """The bench's reply carries x1, x2, x3 only: the target's rows hold the initial p1, p2
    (4 MPa) and spool (0 V) of its own copy of the state, which its Result must not report as
    the plant's (before, p1 and p2 stayed at 4 MPa while the simulated chambers moved by 0.9
    MPa). x1 and x3 = p1 - p2 still come from the bench and equal simulate's."""
    from ehss.paper.bench_setup import bench_signal_chain, experiment_setup

    sc = experiment_setup("BC", duration=0.05, bench=bench_signal_chain(delay=0.0))
    sim = ehss.simulate(sc)
    res = _target(sc).run()
    assert {"p1", "p2", "spool"} <= set(sim.names)
    assert not {"p1", "p2", "spool", "V_cav1", "V_cav2"} & set(res.names)
    assert not {"p1", "p2", "spool"} & set(res.units)
    for name in ("x1", "x3", "y_measured", "u"):
        np.testing.assert_array_equal(res[name], sim[name], err_msg=name)


def test_the_fused_tick_equals_its_halves_with_the_law_between():
    """By default a tick is one compiled call (the scenario's law compiled into
    ehss.realtime.tick.rt_tick); a law given as a Python callable runs between the same two
    compiled halves. Both give the same log, and the same fault record, bit for bit."""
    sc = _scenario(bench=True)
    inj = (Injection("wire_break", ONSET, 1),)
    fused = _target(sc, injections=inj)
    a = fused.run()
    split = _target(sc, injections=inj)
    real = split.controller._control_sample
    split.controller._control_sample = lambda *args: real(*args)
    b = split.run()
    assert fused.fused and not split.fused
    assert a.stats["faults"] == b.stats["faults"] and a.stats["faults"][0]["cause"] == \
        "wire_break"
    timing = {"lateness", "compute_time", "round_trip", "io_time"}
    for name in a.names:
        if name not in timing:
            np.testing.assert_array_equal(a[name], b[name], err_msg=name)


def test_reset_restarts_the_law_from_its_initial_values():
    """FAULT (three replies lost) -> reset -> ARMED -> start -> RUN: the law's memory (the
    ESMO's estimates, the numeric derivatives' history, the velocity difference) restarts as
    a fresh controller's, so from the restart on the commands are those of a fresh
    SampledController fed the same readings; the tuned gains are kept."""
    from ehss.observers.base import EST
    from ehss.realtime import SampledController

    sc = _scenario(controller=ehss.OCNCS.paper_experiment(feed="measured", use_estimates=True),
                   observer=ehss.ESMO.paper_experiment())
    holder = []

    def on_request(seq, flags, *_):
        if flags & pr.Q_ADVANCE:
            if seq == 120:
                holder[0].request("reset")
            elif seq == 130:
                holder[0].request("start")

    be = MockBackend(BenchCore(sc), LinkFaults([("reply", "drop", ONSET, ONSET + 2)]),
                     on_request=on_request)
    # (30 ticks at 0 V leave |z1| beyond k_b: recorded, not a second fault)
    tg = Target(sc, RtSettings.from_table({"paced": False, "on_barrier": "record"}, sc), be)
    holder.append(tg)
    res = tg.run(ticks=200, stop_on_fault=False)
    state = res["state"]
    assert res.stats["faults"][0]["cause"] == "link_timeout"
    assert state[ONSET + 5] == 3 and state[125] == 1 and state[131] == 2  # FAULT, ARMED, RUN
    x0 = tg.controller._X0
    assert res["x_hat1"][ONSET + 5] != x0[EST.at.x_hat1]  # frozen at the fault, not restarted
    assert res["x_hat1"][125] == x0[EST.at.x_hat1]  # ARMED after the reset: the initial estimates
    fresh = SampledController(sc)
    first = 131  # the first tick of the second RUN
    assert state[first - 1] == 1 and (state[first:] == 2).all()
    for k in range(first, 200):
        u, _ = fresh.step(sc.sim.t0 + k * sc.sim.Ts, res["y_measured"][k],
                          res["p_L_measured"][k])
        assert res["u_cmd"][k] == u, k
