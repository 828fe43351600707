"""Plug-in laws (ehss.plugins) run through the same compiled loop as the built-ins: in
simulate, in simulate_batch (lane groups and one per thread), in the real-time controller and
from TOML, with validation, named signals with units and a config round trip."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest

import ehss
from ehss import PID, SimSettings, simulate, simulate_batch
from ehss.errors import ConfigError, ParameterError
from ehss.simulation.scenario import Scenario

ROOT = Path(__file__).parents[1]
sys.path.insert(0, str(ROOT / "examples"))
sys.path.insert(0, str(Path(__file__).parent / "plugins"))
from custom_controller import SlidingMode  # noqa: E402
from pid_plugin import PIDPlugin  # noqa: E402

SIM = SimSettings(duration=0.2, dt=1e-5, log_rate=1000.0)


def _paper(controller, **kw):
    return dataclasses.replace(ehss.paper_setup("OCNCS", sim=SIM), controller=controller, **kw)


def test_a_plugin_pid_gives_the_builtin_bits():
    a = simulate(_paper(PID()))
    b = simulate(_paper(PIDPlugin()))
    for name in a.names:
        assert np.array_equal(a[name], b[name]), name


def test_the_sliding_mode_example_tracks_within_kb_and_logs_its_term():
    r = simulate(_paper(SlidingMode()))
    assert r.status == "ok"
    assert r.units["s"] == "m/s^2"
    assert np.max(np.abs(r["z1"][50:])) < 1e-3  # inside k_b after the start
    assert np.all(np.isfinite(r["s"])) and np.any(r["s"] != 0.0)


def test_plugin_in_batch_equals_single_runs_on_both_paths():
    scs = [_paper(SlidingMode(lam=150.0 + 5 * k)) for k in range(17)]
    single = [simulate(sc) for sc in scs]
    for lanes in (True, False):
        batch = simulate_batch(scs, lanes=lanes)
        for r, s in zip(batch, single, strict=True):
            for name in s.names:
                assert np.array_equal(r[name], s[name]), (lanes, name)


def test_plugin_and_builtin_mixed_in_one_batch():
    scs = [_paper(SlidingMode()), _paper(PID()), _paper(PIDPlugin())]
    batch = simulate_batch(scs, lanes=False)
    for r, sc in zip(batch, scs, strict=True):
        s = simulate(sc)
        assert r.names == s.names and r.units == s.units
        for name in s.names:
            assert np.array_equal(r[name], s[name]), (sc.controller.type_name, name)


def test_plugin_validation_names_the_field():
    with pytest.raises(ParameterError, match="lam must be > 0"):
        SlidingMode(lam=-1.0)


def test_plugin_config_round_trip_and_toml(tmp_path):
    sc = _paper(SlidingMode(K=1500.0))
    d = sc.to_dict()
    assert d["controller"]["law"] == "custom_controller:SlidingMode"
    assert Scenario.from_dict(d).to_dict() == d
    from ehss.cli.config import load_scenario

    cfg = load_scenario(ROOT / "examples" / "custom_controller.toml", {"duration": 0.05})
    assert isinstance(cfg.scenario.controller, SlidingMode)
    bad = tmp_path / "bad.toml"
    bad.write_text('[controller]\nlaw = "no_such_module:X"\n')
    with pytest.raises(ConfigError, match="cannot import"):
        load_scenario(bad)


def test_plugin_in_the_realtime_controller_reproduces_simulate():
    from ehss.realtime import RealtimeLoop, SampledController, SimulatedBench

    sc = dataclasses.replace(
        _paper(SlidingMode(feed="measured")),
        sim=SimSettings(duration=0.05, dt=1e-5, mode="sampled", Ts=1e-4, log_rate=None))
    ref = simulate(sc)
    loop = RealtimeLoop(SampledController(sc), SimulatedBench(sc), paced=False)
    out = loop.run(sc.sim.duration)
    assert np.array_equal(out["u"], ref["u"][:: sc.sim.steps_per_sample][: len(out["u"])])


def test_a_second_class_with_a_taken_name_is_refused():
    with pytest.raises(ParameterError, match="already registered"):
        ehss.plugins.register_controller(
            type("SlidingMode", (SlidingMode,), {"__module__": "elsewhere"}))


def test_every_gain_is_declared_once_in_its_slot():
    """Each parameter field of every registered controller and observer (built-ins and
    plug-ins) is made from its slot: the field's default is the slot's, the slot rides in the
    field's metadata, and the validation reads the slot's check."""
    from ehss.controllers.base import Controller
    from ehss.observers.base import Observer

    classes = [*Controller.registry().values(), *Observer.registry().values()]
    assert {"OCNCS", "BC", "RABC", "PID", "ESMO", "ESO", "ESMOSign", "PIDPlugin",
            "SlidingMode"} <= {c.type_name for c in classes}
    for cls in classes:
        if cls.params is None:
            continue
        fields = {f.name: f for f in dataclasses.fields(cls)}
        for s in cls.params.slots:
            assert fields[s.name].metadata["slot"] is s, (cls.type_name, s.name)
            assert fields[s.name].default == s.default, (cls.type_name, s.name)
            assert getattr(cls(), s.name) == s.default
    with pytest.raises(ParameterError, match="k1 must be > 0"):
        ehss.OCNCS(k1=-1.0)


def test_a_field_written_apart_from_its_slot_is_refused():
    from typing import ClassVar

    gains = ehss.plugins.controller_params("Twice", [
        ehss.plugins.Slot("k", "1/s", "gain", default=2.0, check="positive")])

    @dataclasses.dataclass(frozen=True)
    class Twice(ehss.plugins.Controller):
        k: float = 2.0  # the default written a second time, not from the slot
        type_name: ClassVar[str] = "Twice"
        params: ClassVar = gains
        law: ClassVar = PIDPlugin.law

    with pytest.raises(ParameterError, match=r"Twice\.k: make the field from its slot"):
        ehss.plugins.register_controller(Twice)
    assert "Twice" not in ehss.plugins.Controller.registry()

    @dataclasses.dataclass(frozen=True)
    class Once(ehss.plugins.Controller):
        k: float = gains.field("k")
        type_name: ClassVar[str] = "Once"
        params: ClassVar = gains
        law: ClassVar = PIDPlugin.law

    assert Once().k == 2.0 and dataclasses.fields(Once)[-1].metadata["slot"].check == "positive"
    with pytest.raises(ParameterError, match="no slot 'kk'"):
        gains.field("kk")
