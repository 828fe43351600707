"""The Comedi backend (PCI-1716 A/D, ACL-6126 D/A) against a fake comedilib that records every
call and returns codes. It has not run on hardware (README)."""

import ctypes

import pytest

import ehss
from ehss.errors import ConfigError
from ehss.plant.signal_chain import adc_code, current_to_voltage, physical_to_current
from ehss.realtime.comedi import ComediBackend, ComediRange
from ehss.realtime.runtime import RtSettings, Target


class FakeComedi:
    """The comedilib calls the backend makes, recorded; reads return ``codes(channel)``."""

    def __init__(self, ai_bits=16, ai_range=(0.0, 10.0), ao_bits=12, ao_range=(-10.0, 10.0)):
        self.calls = []
        self.writes = []
        self.ai = (ai_bits, ai_range)
        self.ao = (ao_bits, ao_range)
        self.reads = 0
        self.override = {}  # (read index >= n, channel) -> code
        self._ranges = []

    def comedi_open(self, path):
        self.calls.append(("open", path))
        return {b"/dev/comedi0": 10, b"/dev/comedi1": 11}.get(path, 0)

    def comedi_close(self, dev):
        self.calls.append(("close", dev))

    def comedi_get_maxdata(self, dev, sub, ch):
        bits = self.ai[0] if dev == 10 else self.ao[0]
        return 2 ** bits - 1

    def comedi_get_range(self, dev, sub, ch, rng):
        lo, hi = self.ai[1] if dev == 10 else self.ao[1]
        r = ComediRange(lo, hi, 0)
        self._ranges.append(r)
        return ctypes.pointer(r)

    def comedi_data_read(self, dev, sub, ch, rng, aref, ptr):
        assert dev == 10
        self.calls.append(("read", sub, ch, rng, aref))
        tick = self.reads // 3
        self.reads += 1
        code = self.codes(ch)
        for (first, c), v in self.override.items():
            if c == ch and tick >= first:
                code = v
        ptr.contents.value = code
        return 1

    def comedi_data_write(self, dev, sub, ch, rng, aref, code):
        assert dev == 11
        self.writes.append(code)
        self.calls.append(("write", sub, ch, rng, aref, code))
        return 1

    @staticmethod
    def codes(ch):
        value = {0: 0.0, 1: 4.0e6, 2: 4.0e6}[ch]  # rod centred, 4 MPa in each chamber
        lo, hi = (-0.05, 0.05) if ch == 0 else (0.0, 25e6)
        return adc_code(current_to_voltage(physical_to_current(value, lo, hi)), 0.0, 10.0, 16)


def _scenario():
    return ehss.Scenario(
        controller=ehss.BC.paper_experiment(feed="measured"), plant=ehss.Plant(input="valve"),
        sim=ehss.SimSettings(duration=1.0, dt=1e-4, mode="sampled", Ts=1e-3),
        bench=ehss.plant.Bench(), seed=1)


TABLE = {"ai_channels": [0, 1, 2], "ai_aref": "diff"}


def test_reads_three_channels_writes_one_and_starts_and_ends_at_0_volt():
    sc = _scenario()
    lib = FakeComedi()
    be = ComediBackend(sc, TABLE, lib=lib)
    tg = Target(sc, RtSettings.from_table({"backend": "comedi", "paced": False}, sc), be)
    res = tg.run(ticks=50)
    be.close()
    assert res.status == "ok" and len(res) == 50
    assert lib.writes[0] == 2048 and lib.writes[-1] == 2048  # 0 V: mid-scale, not code 0
    assert len(lib.writes) == 52  # the sample request, one per tick, the final safe write
    reads = [c for c in lib.calls if c[0] == "read"]
    assert reads[:3] == [("read", 0, 0, 0, 2), ("read", 0, 1, 0, 2), ("read", 0, 2, 0, 2)]
    assert len(reads) == 150
    # codes -> SI with the simulated chain's scaling
    assert abs(res["y_measured"][0]) < 2e-6 and abs(res["p_L_measured"][0]) < 1e3
    assert ("close", 10) in lib.calls and ("close", 11) in lib.calls


def test_a_broken_wire_faults_and_writes_0_volt():
    sc = _scenario()
    lib = FakeComedi()
    lib.override[(30, 1)] = 0  # p1 loop open from tick 30: 0 mA, code 0
    be = ComediBackend(sc, TABLE, lib=lib)
    res = Target(sc, RtSettings.from_table({"backend": "comedi", "paced": False}, sc),
                 be).run(ticks=100)
    f = res.stats["faults"][0]
    assert f["cause"] == "wire_break" and f["tick"] == 30
    assert f["values"]["channel"] == "pressure_1" and f["values"]["current_mA"] == 0.0
    assert lib.writes[-2:] == [2048, 2048]  # the fault's tick and the final write


@pytest.mark.parametrize("fake,match", [
    (FakeComedi(ai_bits=12), "maxdata 4095"), (FakeComedi(ao_range=(0.0, 10.0)), "range"),
])
def test_boards_must_match_the_scenario_converters(fake, match):
    with pytest.raises(ConfigError, match=match):
        ComediBackend(_scenario(), TABLE, lib=fake)


def test_bad_tables_and_a_missing_board():
    with pytest.raises(ConfigError, match="ai_channels"):
        ComediBackend(_scenario(), {"ai_channels": [0, 1]}, lib=FakeComedi())
    with pytest.raises(ConfigError, match="unknown field"):
        ComediBackend(_scenario(), {"ai_chanels": [0, 1, 2]}, lib=FakeComedi())
    with pytest.raises(ConfigError, match="comedi_open"):
        ComediBackend(_scenario(), {"ai_device": "/dev/comedi7"}, lib=FakeComedi())
