"""One contract over every controller and observer: each valid combination simulates and returns a
Result with the named signals and units, a configuration that rebuilds the same scenario, exact
save/load, determinism and a log decimated to the requested rate.
"""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from ehss.controllers import BC, OCNCS, PID, RABC, Controller
from ehss.observers import ESMO, ESO, ESMOSign, Observer
from ehss.paper.scenarios import paper_uncertainty
from ehss.plant import Limits, Mismatch, Plant, Uncertainty
from ehss.signals import BandLimitedNoise, Chirp, Constant, Ramp, Sine, Step
from ehss.simulation import (
    SIGNAL_UNITS,
    InitialState,
    Result,
    Scenario,
    SimSettings,
    simulate,
)

# the plug-ins of the examples and the tests register on import, so they are checked too
sys.path[:0] = [str(Path(__file__).parents[1] / "examples"), str(Path(__file__).parent / "plugins")]
import custom_controller  # noqa: E402, F401
import pid_plugin  # noqa: E402, F401

# every registered law; PIDs with a gain inside the hydraulic loop-gain limit (the defaults
# are not: test_controllers)
_OPTIONS = {"PID": {"kp": 0.01}, "PIDPlugin": {"kp": 0.01}}
CONTROLLERS = {n: c(**_OPTIONS.get(n, {})) for n, c in sorted(Controller.registry().items())}
OBSERVERS = {"none": None} | {n: c() for n, c in sorted(Observer.registry().items())}


def test_the_contract_covers_every_registered_law_and_the_plugins():
    assert {"BC", "OCNCS", "RABC", "PID", "SlidingMode", "PIDPlugin"} <= set(CONTROLLERS)
    assert {"ESMO", "ESMOSign", "ESO"} <= set(OBSERVERS)
    assert all(type(CONTROLLERS[n]) is c for n, c in
               {"BC": BC, "OCNCS": OCNCS, "RABC": RABC, "PID": PID}.items())
    assert all(type(OBSERVERS[n]) is c for n, c in
               {"ESMO": ESMO, "ESMOSign": ESMOSign, "ESO": ESO}.items())
SIM = SimSettings(duration=0.05, dt=1e-6, log_rate=1000.0)

REQUIRED = (
    "t", "y_d", "y", "z1", "x1", "x2", "x3", "x_hat1", "x_hat2", "x_hat3", "Delta1", "Delta2",
    "Delta_hat1", "Delta_hat2", "Q_L", "u", "alpha1", "alpha2", "barrier",
)
UNITS = {
    "t": "s", "y_d": "m", "y": "m", "z1": "m", "x1": "m", "x2": "m/s", "x3": "Pa",
    "x_hat1": "m", "x_hat2": "m/s", "x_hat3": "Pa", "Delta1": "m/s^2", "Delta2": "Pa/s",
    "Delta_hat1": "m/s^2", "Delta_hat2": "Pa/s", "Q_L": "m^3/s", "u": "V", "alpha1": "m/s",
    "alpha2": "Pa", "barrier": "1/m",
}


def _combos():
    out = []
    for cn in CONTROLLERS:
        for on, o in OBSERVERS.items():
            if o is None:
                out.append((cn, on, False))
            else:
                out.extend([(cn, on, False), (cn, on, True)])
    return out


def _scenario(cn, on, use_estimates):
    ctrl = dataclasses.replace(CONTROLLERS[cn], use_estimates=use_estimates)
    return Scenario(controller=ctrl, observer=OBSERVERS[on], uncertainty=paper_uncertainty(),
                    sim=SIM, seed=3, name=f"{cn}+{on}")


def _shipped(registry: dict) -> set[str]:
    """The registered types defined in ehss or in examples/: a test's own plug-ins (another test
    file's, registered earlier in the same worker process) are not the contract's to cover."""
    import inspect
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    shipped = (root / "src" / "ehss", root / "examples")
    out = set()
    for name, cls in registry.items():
        f = Path(inspect.getfile(cls)).resolve()
        if any(f.is_relative_to(d) for d in shipped) or cls.__module__.startswith("ehss."):
            out.add(name)
    return out


def test_every_registered_type_is_covered():
    for base, covered in ((Controller, {type(c).type_name for c in CONTROLLERS.values()}),
                          (Observer, {type(o).type_name for o in OBSERVERS.values() if o})):
        registry = base.registry()
        assert _shipped(registry) <= covered <= set(registry)


@pytest.mark.parametrize("cn, on, est", _combos(),
                         ids=[f"{c}-{o}{'-est' if e else ''}" for c, o, e in _combos()])
def test_contract(cn, on, est, tmp_path):
    sc = _scenario(cn, on, est)
    r = simulate(sc)
    assert isinstance(r, Result)
    assert r.status == "ok", r.message
    # named signals with units
    for name in REQUIRED:
        assert name in r, name
        assert r.units[name] == UNITS[name] == SIGNAL_UNITS[name]
        assert np.all(np.isfinite(r[name])), name
    assert set(r.units) == set(r.names)
    assert np.array_equal(r["y"], r["x1"])
    assert r["z1"] == pytest.approx(r["x1"] - r["y_d"], abs=1e-18)
    assert r["y_d"] == pytest.approx(0.01 * np.sin(2 * np.pi * r.t), abs=1e-15)
    # the log is decimated to the log rate and ends at the duration
    assert len(r) == round(SIM.duration * SIM.log_rate) + 1
    assert r.t[-1] == pytest.approx(SIM.duration, abs=1e-12)
    # the configuration rebuilds the same scenario
    assert Scenario.from_dict(r.config) == sc
    # exact save / load
    for fmt in ("npz", "csv"):
        back = Result.load(r.save(tmp_path / f"run.{fmt}"))
        assert back.equals(r), fmt
    # deterministic: the same scenario gives the same arrays
    r2 = simulate(sc)
    assert r2.names == r.names
    for k in r.names:
        assert np.array_equal(r[k], r2[k]), k
    stats = {k: v for k, v in r.stats.items() if k not in ("wall_time_s", "ns_per_step")}
    assert stats == {k: r2.stats[k] for k in stats}
    # the estimates are live exactly when there is an observer
    if on == "none":
        assert np.all(r["Delta_hat1"] == 0.0) and np.all(r["Delta_hat2"] == 0.0)
    else:
        assert np.any(r["Delta_hat1"] != 0.0) and np.any(r["Delta_hat2"] != 0.0)
    # the barrier term is the OCNCS's alone
    if cn == "OCNCS":
        assert np.any(r["barrier"] != 0.0)
    else:
        assert np.all(r["barrier"] == 0.0)


@pytest.mark.parametrize("fmt", ["npz", "csv", "parquet", "mat"])
def test_save_load_round_trip_every_format(fmt, tmp_path):
    r = simulate(_scenario("OCNCS", "ESMO", True))
    back = Result.load(r.save(tmp_path / f"run.{fmt}"))
    assert back.equals(r)
    assert Scenario.from_dict(back.config) == _scenario("OCNCS", "ESMO", True)


def test_scenario_dict_round_trip_without_simulating():
    sc = _scenario("RABC", "ESMOSign", True)
    d = sc.to_dict()
    assert d["controller"]["type"] == "RABC" and d["observer"]["type"] == "ESMOSign"
    assert Scenario.from_dict(d) == sc
    assert Scenario.from_dict(_scenario("BC", "none", False).to_dict()).observer is None


def test_rich_scenario_survives_json():
    # every kind of field: mismatch, limits, valve input, all signal terms, sampled settings,
    # initial state, seed and name
    sc = Scenario(
        controller=OCNCS(k1=150.0, on_violation="record", derivative="filter", feed="measured",
                         velocity_tau=1e-4),
        observer=ESMOSign(signs="paper"),
        plant=Plant(mismatch=Mismatch(beta_e=0.8, B_p=1.2), input="valve",
                    limits=Limits(stroke=0.2)),
        uncertainty=Uncertainty(
            delta1=Chirp(1.0, 1.0, 5.0, 0.5, start=0.1) + Step(0.5, 0.2),
            delta2=BandLimitedNoise(1e7, 50.0, seed=4), load_force=Ramp(100.0, 0.1),
            mu=Constant(0.01),
        ),
        reference=Sine(0.01, 1.0) + Sine(0.002, 3.0, 0.5) + Constant(0.001),
        sim=SimSettings(duration=0.1, dt=1e-5, mode="sampled", Ts=1e-4, log_rate=None, t0=0.5),
        initial=InitialState(x1=0.0115, x2=0.01, x_hat3=1e5, Delta_hat1=0.2),
        seed=99, name="rich",
    )
    text = json.dumps(sc.to_dict())
    assert Scenario.from_dict(json.loads(text)) == sc
