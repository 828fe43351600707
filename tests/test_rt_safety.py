"""The target's state machine, fault checks and output limiter (ehss.realtime.safety)."""

import math

import pytest

from ehss.errors import ParameterError
from ehss.realtime.safety import ARMED, FAULT, INIT, RUN, STOPPED, Safety, SafetyLimits


def _running(**kw):
    s = Safety(SafetyLimits(**kw), 1e-3)
    assert s.state == INIT
    assert s.arm() and s.start() and s.state == RUN
    return s


def test_transitions_and_latched_fault():
    s = Safety(SafetyLimits(), 1e-3)
    assert not s.start()  # INIT -> RUN is not allowed
    assert s.arm() and s.state == ARMED
    assert s.start() and s.state == RUN
    assert s.trip(5, 7, missed=3) and s.state == FAULT
    # latched: neither arm nor start leaves FAULT; a second fault is counted, not recorded
    assert not s.arm() and not s.start() and s.state == FAULT
    s.trip(6, 3)
    assert len(s.faults) == 1 and s.faults_while_latched == 1
    assert s.faults[0] == {"tick": 5, "cause": "link_timeout", "time_s": 5e-3,
                           "values": {"missed": 3}}
    assert s.limit(3.0) == 0.0  # 0 V in FAULT
    assert s.reset() and s.state == ARMED  # reset goes to ARMED, never straight to RUN
    assert s.start() and s.stop() and s.state == STOPPED
    assert s.limit(3.0) == 0.0


@pytest.mark.parametrize("current,status,cause", [
    (3.59, 0, "wire_break"), (2.0, 1, "wire_break"), (21.01, 0, "over_range"),
    (12.0, 2, "over_range"), (math.nan, 3, "bad_reading"),
])
def test_transmitter_faults(current, status, cause):
    s = _running()
    assert not s.check_transmitters(0, 12.0, 4.0, 20.0, 0, 0, 0)
    assert s.check_transmitters(1, 12.0, current, 12.0, 0, status, 0)
    assert s.faults[0]["cause"] == cause and s.faults[0]["values"]["channel"] == "pressure_1"


def test_reading_command_stroke_and_barrier():
    s = _running(stroke=0.05)
    assert not s.check_reading(0, 0.049, 1e6)
    assert s.check_reading(1, 0.051, 1e6) and s.faults[0]["cause"] == "stroke"
    s = _running()
    assert s.check_reading(0, math.nan, 0.0) and s.faults[0]["cause"] == "bad_reading"
    s = _running()
    assert s.check_command(0, math.inf, 0.0) and s.faults[0]["cause"] == "bad_command"
    s = _running(kb=1e-3, on_barrier="fault")
    assert not s.check_barrier(0, 0.99e-3)
    assert s.check_barrier(1, -1e-3) and s.faults[0]["cause"] == "barrier"
    s = _running(kb=1e-3, on_barrier="record")
    assert not s.check_barrier(0, 2e-3) and s.state == RUN and s.barrier_hits == 1


def test_link_timeout_after_max_missed_in_a_row():
    s = _running(max_missed=3, link_error_limit=100.0)
    assert not s.reply_missed(0) and not s.reply_missed(1)
    s.reply_ok()  # a good reply resets the run of misses
    assert not s.reply_missed(2) and not s.reply_missed(3)
    assert s.reply_missed(4) and s.faults[0]["cause"] == "link_timeout"


def test_link_error_level_leaks():
    s = _running(link_error_limit=2.5, link_error_decay=0.5)
    for k in range(20):  # one error a tick is drained by the decay
        assert not s.link_error(k, "crc")
        s.decay()
        s.decay()
    s = _running(link_error_limit=2.5, link_error_decay=0.01)
    assert not s.link_error(0, "crc")
    s.decay()
    assert not s.link_error(1, "stale")
    s.decay()
    assert s.link_error(2, "crc") and s.faults[0]["cause"] == "link_errors"


def test_overruns_have_a_grace_and_a_leaky_limit():
    s = _running(overrun_grace=10, overrun_limit=3.0, overrun_decay=0.0)
    for k in range(10):
        assert not s.overrun(k, 1e-3)  # start-up grace: counted, not a fault
    assert s.overruns == 10 and s.state == RUN
    assert not s.overrun(10, 1e-3) and not s.overrun(11, 1e-3)
    assert s.overrun(12, 1e-3) and s.faults[0]["cause"] == "overrun"
    assert s.overruns == 13


def test_heartbeat_only_once_a_host_is_attached():
    s = _running(heartbeat_timeout=0.5)
    assert not s.check_heartbeat(0, 10**12)  # no host attached
    s.heartbeat(0)
    assert not s.check_heartbeat(1, 400_000_000)
    assert s.check_heartbeat(2, 600_000_000) and s.faults[0]["cause"] == "heartbeat"


def test_clamp_and_slew_rate():
    s = _running(u_min=-5.0, u_max=5.0, slew_rate=1000.0)  # 1 V per 1 ms tick
    assert s.limit(3.0) == 1.0
    assert s.limit(3.0) == 2.0
    assert s.limit(-9.0) == 1.0
    s = _running(u_min=-5.0, u_max=5.0)
    assert s.limit(9.0) == 5.0 and s.limit(-9.0) == -5.0


@pytest.mark.parametrize("bad", [
    {"on_barrier": "stop"}, {"max_missed": 0}, {"u_min": 1.0}, {"slew_rate": 0.0},
    {"overrun_decay": 1.0}, {"stroke": -1.0},
])
def test_limits_are_validated(bad):
    with pytest.raises(ParameterError):
        SafetyLimits(**bad)
