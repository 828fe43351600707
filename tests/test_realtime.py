"""The real-time loop runs the simulator's own sampled controller: against the simulated bench
it reproduces ehss.simulate of the same sampled scenario."""

import numpy as np
import pytest

import ehss
from ehss.plant import Bench
from ehss.realtime import RealtimeLoop, SampledController, SimulatedBench


def _scenario(bench=None, controller=None, observer=None):
    return ehss.Scenario(
        controller=controller or ehss.BC.paper_experiment(feed="measured"),
        observer=observer,
        plant=ehss.Plant(input="valve"),
        sim=ehss.SimSettings(duration=0.5, dt=1e-4, mode="sampled", Ts=1e-3, log_rate=1000.0),
        bench=bench,
        seed=3,
    )


@pytest.mark.parametrize(
    "controller,observer",
    [
        (ehss.BC.paper_experiment(feed="measured"), None),
        (
            ehss.OCNCS.paper_experiment(feed="measured", use_estimates=True),
            ehss.ESMO.paper_experiment(),
        ),
    ],
    ids=["BC", "ESMO-OCNCS"],
)
@pytest.mark.parametrize("bench", [None, Bench()], ids=["ideal", "bench"])
def test_loop_against_simulated_bench_equals_simulator(controller, observer, bench):
    sc = _scenario(bench, controller, observer)
    sim = ehss.simulate(sc)
    loop = RealtimeLoop(SampledController(sc), SimulatedBench(sc), paced=False)
    rt = loop.run(0.5)
    assert len(rt) == len(sim) == 501
    np.testing.assert_allclose(rt["t"], sim["t"], rtol=0, atol=1e-12)
    # same law, same plant step: equal to round-off (the clock is summed differently)
    np.testing.assert_allclose(rt["y"], sim["y"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(rt["u"], sim["u"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(rt["x_hat1"], sim["x_hat1"], rtol=0, atol=1e-12)
    assert rt.stats["overruns"] == 0 or rt.stats["compute_time_max_s"] > 1e-3


def test_paced_loop_uses_injected_clock():
    sc = _scenario()
    now = [0.0]
    sleeps = []

    def clock():
        return now[0]

    def sleep(dt):
        sleeps.append(dt)
        now[0] += dt

    loop = RealtimeLoop(SampledController(sc), SimulatedBench(sc), clock=clock, sleep=sleep)
    r = loop.run(0.01)
    assert len(r) == 11
    # the fake clock only moves when the loop sleeps: it waits one period per sample
    assert len(sleeps) == 10 and np.allclose(sleeps, 1e-3)
    assert r.stats["lateness_max_s"] == pytest.approx(0.0, abs=1e-12)


def test_realtime_refuses_true_state_feed_and_continuous_mode():
    with pytest.raises(ehss.ParameterError, match="feed"):
        SampledController(_scenario(controller=ehss.BC.paper_experiment(feed="true")))
    sc = ehss.Scenario(controller=ehss.BC(feed="measured"))
    with pytest.raises(ehss.ParameterError, match="sampled"):
        SampledController(sc)
