"""Every registered law, built-in or plug-in (the examples' and the tests' plug-ins register on
import), gets the same checks without a line written for it: a batch equals its single runs on
both paths (lane groups and one per thread), and the real-time loop against the simulated
bench reproduces the sampled simulation."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest

import ehss
from ehss.controllers import Controller
from ehss.realtime import RealtimeLoop, SampledController, SimulatedBench

sys.path[:0] = [str(Path(__file__).parents[1] / "examples"), str(Path(__file__).parent / "plugins")]
import custom_controller  # noqa: E402, F401
import pid_plugin  # noqa: E402, F401

#: gains that keep the paper's loop stable for the laws whose defaults are not meant for it
OPTIONS = {"PID": {"kp": 0.01}, "PIDPlugin": {"kp": 0.01}, "RABC": {"use_estimates": False}}
LAWS = sorted(Controller.registry())


def _controller(name, **kw):
    cls = Controller.registry()[name]
    return cls(**{**OPTIONS.get(name, {}), **kw})


def test_the_registry_holds_the_builtins_and_the_plugins():
    assert {"BC", "OCNCS", "RABC", "PID", "SlidingMode", "PIDPlugin"} <= set(LAWS)


@pytest.mark.parametrize("name", LAWS)
def test_batch_equals_single_runs_on_both_paths(name):
    sim = ehss.SimSettings(duration=0.02, dt=1e-5, log_rate=1000.0)
    base = ehss.paper_setup("OCNCS", sim=sim)
    scs = [dataclasses.replace(base, controller=_controller(name, kb=0.001 * (1 + k / 100)),
                               seed=k) for k in range(17)]
    single = [ehss.simulate(sc, raise_on_failure=False) for sc in scs]
    for lanes in (True, False):
        for r, s in zip(ehss.simulate_batch(scs, lanes=lanes), single, strict=True):
            assert r.status == s.status and r.names == s.names
            for sig in s.names:
                assert np.array_equal(r[sig], s[sig]), (name, lanes, sig)


@pytest.mark.parametrize("name", LAWS)
def test_realtime_loop_reproduces_the_sampled_simulation(name):
    sc = ehss.Scenario(
        controller=_controller(name, feed="measured"), plant=ehss.Plant(input="valve"),
        sim=ehss.SimSettings(duration=0.05, dt=1e-4, mode="sampled", Ts=1e-3, log_rate=1000.0),
        seed=3)
    sim = ehss.simulate(sc, raise_on_failure=False)
    rt = RealtimeLoop(SampledController(sc), SimulatedBench(sc), paced=False).run(0.05)
    n = len(sim)
    np.testing.assert_allclose(rt["y"][:n], sim["y"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(rt["u"][:n], sim["u"], rtol=0, atol=1e-9)
