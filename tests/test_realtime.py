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


class _Faulty:
    """A BenchIO over SimulatedBench that goes wrong at sample ``at``: a NaN reading, or a
    read or a write that raises; every write is recorded."""

    def __init__(self, sc, at, how):
        self.inner = SimulatedBench(sc)
        self.at, self.how, self.n, self.writes = at, how, 0, []
        self.advance = self.inner.advance

    def read(self):
        k, self.n = self.n, self.n + 1
        if k == self.at and self.how == "read":
            raise OSError(5, "Input/output error (a test's bench)")
        x1, p = self.inner.read()
        return (float("nan"), p) if k >= self.at and self.how == "nan" else (x1, p)

    def write(self, u, q):
        if self.n - 1 == self.at and self.how == "write" and not any(
                w[0] == self.at for w in self.writes):
            self.writes.append((self.at, "raised"))
            raise OSError(5, "Input/output error (a test's bench)")
        self.writes.append((self.n - 1, u))
        self.inner.write(u, q)


@pytest.mark.parametrize("how,cause", [("nan", "bad_reading"), ("read", "io_error"),
                                       ("write", "io_error")])
def test_the_loop_latches_fault_writes_0_V_and_keeps_its_log(how, cause):
    """Before, a NaN reading was written to the bench as a NaN command with status 'ok', and a
    read or write exception left the last command (+9.995 V measured) applied and lost the
    log."""
    sc = _scenario(Bench())
    bench = _Faulty(sc, 100, how)
    loop = RealtimeLoop(SampledController(sc), bench, paced=False)
    res = loop.run(0.5)
    assert res.status == "interrupted" and res.stats["faults"][0]["cause"] == cause
    assert res.stats["faults"][0]["tick"] == 100 and len(res) == 101  # the log kept
    assert res["u_cmd"][100] == 0.0 and res["state"][100] == 3 and res["state"][99] == 2
    assert np.isfinite(res["u_cmd"]).all() and np.isfinite(res["u"]).all()
    at = [u for k, u in bench.writes if k == 100 and u != "raised"]
    assert at and all(u == 0.0 for u in at)  # 0 V in the sample that detected it
    assert bench.writes[-1][1] == 0.0  # and once more when the loop ended
    assert (res["u_cmd"][:100] == res["u"][:100]).all()  # (within range: not clamped)
    # latched: run on after the fault, every later sample writes 0 V in FAULT
    bench = _Faulty(sc, 100, how)
    res = RealtimeLoop(SampledController(sc), bench, paced=False).run(
        0.2, stop_on_fault=False)
    assert len(res) == 201 and (res["state"][100:] == 3).all()
    assert (res["u_cmd"][100:] == 0.0).all() and len(res.stats["faults"]) == 1
