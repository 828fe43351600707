"""The real-time target's fault matrix: every FAULT cause, each driven through the loop
(ehss.realtime.runtime.Target against the in-process bench behind the datagram codec), and for
each one: the cause recorded (the fault record, the log's ``fault_cause`` column, the
summary), FAULT latched (every row from the detection tick on is FAULT and writes 0 V, while
the loop keeps running), 0 V written in the detection tick itself (the log's ``u_cmd`` and the
datagram sent for that tick: the safe flag and the D/A's mid-scale code), and the log on disk
loadable as the same Result.

Causes: a NaN reading (an ideal-sensor bench; and a bench with a sensor chain that reports its
plant NaN), over-range, wire break, link timeout, link errors, overrun, stroke, k_b, the host
heartbeat, a plug-in law's NaN command, a plug-in law that raises, a backend whose read or
write raises."""

import json
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import ehss
from ehss.plant import Bench
from ehss.plant.signal_chain import dac_code
from ehss.realtime import protocol as pr
from ehss.realtime.bench import BenchCore, Injection
from ehss.realtime.links import LinkFaults, MockBackend
from ehss.realtime.runtime import RtSettings, Target, load_rt_log
from ehss.realtime.safety import CAUSES, FAULT

sys.path.insert(0, str(Path(__file__).parent / "plugins"))
from faulty_plugin import FaultyLaw  # noqa: E402

ONSET = 100
AFTER = 15  # ticks the loop keeps running in FAULT before the test ends it (latching)


def _scenario(bench=True, controller=None):
    return ehss.Scenario(
        controller=controller or ehss.BC.paper_experiment(feed="measured"),
        plant=ehss.Plant(input="valve"),
        sim=ehss.SimSettings(duration=0.3, dt=1e-4, mode="sampled", Ts=1e-3, log_rate=1000.0),
        bench=Bench() if bench else None, seed=3)


class _RaisingBackend(MockBackend):
    """A mock bench whose poll (read) or send (write) raises once at tick ``at``."""

    def __init__(self, core, at, where, **kw):
        super().__init__(core, **kw)
        self.at, self.where, self.raised = at, where, False

    def poll(self, seq, deadline_ns):
        if self.where == "poll" and seq == self.at and not self.raised:
            self.raised = True
            raise OSError(5, "Input/output error (a test's backend)")
        return super().poll(seq, deadline_ns)

    def send(self, seq, flags, u_code, u, q):
        if self.where == "send" and seq == self.at and flags & pr.Q_ADVANCE and \
                not self.raised:
            self.raised = True
            raise OSError(5, "Input/output error (a test's backend)")
        super().send(seq, flags, u_code, u, q)


def _target(sc, folder, writes, *, injections=(), faults=None, raising=None, **rt):
    rt.setdefault("paced", False)
    holder = []

    def on_request(seq, flags, code, u, q):
        writes.append((seq, flags, code, u, q))
        tg = holder[0]
        if tg.safety.state == FAULT and flags & pr.Q_ADVANCE and \
                seq >= tg.safety.fault_tick + AFTER:
            tg.request("quit")  # enough ticks in FAULT seen: end the run

    core = BenchCore(sc, injections)
    if raising is None:
        be = MockBackend(core, faults, on_request=on_request)
    else:
        be = _RaisingBackend(core, raising[0], raising[1], faults=faults,
                             on_request=on_request)
    tg = Target(sc, RtSettings.from_table(rt, sc), be, folder)
    holder.append(tg)
    return tg


def _ticks_of(tg):
    """Tick count of the law's own calls (a wrapper's, not the warm-up's on copies)."""
    n = [0]

    def count(lp):
        n[0] += lp.mem is tg.controller._mem
        return n[0]
    return count


def _heartbeat_lost(tg):
    real = tg.controller._control_sample
    count = _ticks_of(tg)

    def law(t, X, sv, dX, lp):
        if count(lp) == 10:  # a host attached at tick 9, then silent
            tg.safety.heartbeat(time.monotonic_ns())
        real(t, X, sv, dX, lp)
    tg.controller._control_sample = law


def _slow_law(tg):
    real = tg.controller._control_sample
    count = _ticks_of(tg)

    def law(t, X, sv, dX, lp):
        if count(lp) > 30:
            time.sleep(2.5e-3)  # longer than T_s: every tick from here is an overrun
        real(t, X, sv, dX, lp)
    tg.controller._control_sample = law


#: case -> (scenario options, target options, what the case does to the target, the cause,
#: the first tick the fault may be detected at, the last)
CASES = {
    "reading_nan_ideal": ({"bench": False}, {"injections": (Injection("nan", ONSET),)},
                          None, "bad_reading", ONSET, ONSET),
    "reading_nan_sensor_bench": ({}, {"injections": (Injection("nan", ONSET),)}, None,
                                 "bad_reading", ONSET, ONSET),
    "over_range": ({}, {"injections": (Injection("over_range", ONSET, 2),)}, None,
                   "over_range", ONSET, ONSET),
    "wire_break": ({}, {"injections": (Injection("wire_break", ONSET, 1),)}, None,
                   "wire_break", ONSET, ONSET),
    "link_timeout": ({}, {"faults": LinkFaults([("reply", "drop", ONSET, 10**9)])}, None,
                     "link_timeout", ONSET, ONSET + 2),
    "link_errors": ({}, {"faults": LinkFaults([("reply", "corrupt", ONSET, 10**9)])}, None,
                    "link_errors", ONSET, ONSET + 2),
    "overrun": ({}, {"paced": True, "overrun_grace": 20, "overrun_limit": 3.0}, _slow_law,
                "overrun", 20, 40),
    "stroke": ({}, {"stroke": 0.005}, None, "stroke", 1, 300),
    "k_b": ({}, {"kb": 1e-5, "on_barrier": "fault"}, None, "barrier", 0, 300),
    "host_heartbeat": ({}, {"heartbeat_timeout": 0.05}, _heartbeat_lost, "heartbeat", 11,
                       10**6),
    "plugin_nan": ({"controller": FaultyLaw(feed="measured", fail=0.0)}, {}, None,
                   "bad_command", 1, 300),
    "plugin_raises": ({"controller": FaultyLaw(feed="measured", fail=1.0)}, {}, None,
                      "law_error", 1, 300),
    "read_raises": ({}, {"raising": (ONSET, "poll")}, None, "io_error", ONSET, ONSET),
    "write_raises": ({}, {"raising": (ONSET, "send")}, None, "io_error", ONSET, ONSET),
}


@pytest.mark.parametrize("case", list(CASES))
def test_every_fault_latches_with_0_V_in_its_detection_tick(case, tmp_path):
    sc_kw, tg_kw, prepare, cause, first, last = CASES[case]
    sc = _scenario(**sc_kw)
    writes = []
    tg = _target(sc, tmp_path, writes, **tg_kw)
    if prepare is not None:
        prepare(tg)
    res = tg.run(ticks=10**6, stop_on_fault=False)
    faults = res.stats["faults"]
    # the cause recorded: the fault record, the log's column, the summary
    assert res.status == "interrupted" and faults, res.message
    assert faults[0]["cause"] == cause, faults
    k = faults[0]["tick"]
    assert first <= k <= last, faults[0]
    code = CAUSES.index(cause)
    assert res["fault_cause"][k] == code
    summary = json.loads((tmp_path / "rt_summary.json").read_text())
    assert summary["faults"][0]["cause"] == cause and summary["state"] == "FAULT"
    # latched: FAULT from the detection tick to the end, 0 V throughout, the loop running on
    state, u_cmd = res["state"], res["u_cmd"]
    assert len(res) >= k + AFTER, len(res)
    assert (state[:k] != FAULT).all() and (state[k:] == FAULT).all()
    assert (u_cmd[k:] == 0.0).all(), u_cmd[k:k + 5]
    assert (res["fault_cause"][k:] == code).all()
    # 0 V sent in the detection tick itself: the safe flag and the D/A's mid-scale code
    at = [w for w in writes if w[0] == k and w[1] & pr.Q_ADVANCE]
    assert at, f"no command sent for tick {k}"
    mid = dac_code(0.0, *tg._dac) if tg.actuator else 0  # 0 V: the D/A's mid-scale code
    assert all(w[3] == 0.0 and w[1] & pr.Q_SAFE and w[2] == mid for w in at), at
    assert all(w[3] == 0.0 and w[1] & pr.Q_SAFE for w in writes if w[0] > k)
    # the log on disk loads as the same Result
    disk = load_rt_log(tmp_path)
    assert len(disk) == len(res)
    for name in ("state", "fault_cause", "u_cmd", "tick"):
        np.testing.assert_array_equal(disk[name], res[name], err_msg=name)
