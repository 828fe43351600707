"""The Python engine (ehss.simulation.pyengine): the same loop with the laws as plain Python
gives the compiled engine's result to 1e-12 for every built-in law and the example plug-in on
a 10 ms run; inside it a law may do what only Python does (print, breakpoint, append to a
list); EHSS_DEBUG_LAWS=1 makes it the default."""

from __future__ import annotations

import dataclasses
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest

import ehss
from ehss.controllers import BC, OCNCS, PID, RABC
from ehss.errors import ParameterError
from ehss.observers import ESMO, ESO, ESMOSign
from ehss.paper.scenarios import paper_setup
from ehss.simulation import Scenario, SimSettings

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
SIM = SimSettings(duration="10 ms", dt="10 us", log_rate="100 kHz")  # every step logged


def _cases() -> dict:
    esmo_ocncs = paper_setup("ESMO-OCNCS", sim=SIM)
    cases = {
        "BC": paper_setup("BC", sim=SIM),
        "OCNCS": paper_setup("OCNCS", sim=SIM),
        "OCNCS simulink derivatives": paper_setup("OCNCS", sim=SIM, derivative="simulink"),
        "ESMO-RABC": paper_setup("ESMO-RABC", sim=SIM),
        "ESMO-OCNCS": esmo_ocncs,
        "PID": dataclasses.replace(esmo_ocncs, controller=PID(), observer=None),
        "OCNCS + ESMOSign": dataclasses.replace(esmo_ocncs, observer=ESMOSign()),
        "OCNCS + ESO": dataclasses.replace(esmo_ocncs, observer=ESO()),
        "ESMO-OCNCS sampled": dataclasses.replace(esmo_ocncs, sim=dataclasses.replace(
            SIM, mode="sampled", Ts=1e-4)),
    }
    assert {type(s.controller) for s in cases.values()} == {BC, OCNCS, RABC, PID}
    assert {type(s.observer) for s in cases.values()} == {type(None), ESMO, ESMOSign, ESO}
    return cases


CASES = _cases()


def _assert_close(a, b):
    assert a.status == b.status == "ok"
    assert set(a.signals) == set(b.signals)
    for k in a.signals:
        x, y = np.asarray(a.signals[k]), np.asarray(b.signals[k])
        assert x.shape == y.shape == (1001,), k
        scale = max(float(np.max(np.abs(x))), 1e-300)
        assert np.max(np.abs(x - y)) <= 1e-12 * scale, (k, np.max(np.abs(x - y)) / scale)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(CASES))
def test_the_python_engine_gives_the_compiled_result(name):
    sc = CASES[name]
    _assert_close(ehss.simulate(sc), ehss.simulate(sc, engine="python"))


@pytest.mark.slow
def test_the_example_plug_in_under_the_python_engine():
    sys.path.insert(0, str(EXAMPLES))
    try:
        from custom_controller import SlidingMode
    finally:
        sys.path.remove(str(EXAMPLES))
    sc = dataclasses.replace(CASES["ESMO-OCNCS"], controller=SlidingMode(use_estimates=True))
    _assert_close(ehss.simulate(sc), ehss.simulate(sc, engine="python"))


def test_a_law_may_do_what_only_python_does(monkeypatch):
    """The laws run as Python functions: a plug-in law appending to a list (which numba
    could not compile) runs, once per RK4 stage; EHSS_DEBUG_LAWS=1 picks this engine."""
    import ehss.plugins as pl

    calls = []
    gains = pl.controller_params("PyProbe", [pl.Slot("k", "m^2/s", "gain", default=0.02,
                                                     check="positive")])

    @pl.law
    def probe(c):
        calls.append(c.x.x1)
        return c.P[gains.at.k] * (c.ref[pl.REF.yd] - c.x.x1)

    @pl.register_controller
    @dataclass(frozen=True)
    class PyProbe(pl.Controller):
        k: float = gains.field("k")
        type_name: ClassVar[str] = "PyProbe"
        params: ClassVar = gains
        law: ClassVar = probe

    sc = Scenario(controller=PyProbe(), sim=SimSettings(duration="1 ms", dt="10 us"))
    monkeypatch.setenv("EHSS_DEBUG_LAWS", "1")
    result = ehss.simulate(sc)
    assert result.status == "ok" and len(calls) == 4 * 100 + 1  # 4 stages, the last sample
    monkeypatch.delenv("EHSS_DEBUG_LAWS")
    calls.clear()
    with ehss.debug():  # the same, for a block of code
        ehss.simulate(sc)
    assert len(calls) == 401
    with pytest.raises(ParameterError, match="engine must be 'compiled' or 'python'"):
        ehss.simulate(sc, engine="numba")


def test_registration_refuses_a_law_without_at_law():
    import ehss.plugins as pl

    def plain(c):
        return 0.0

    with pytest.raises(ParameterError, match=r"NoAtLaw\.law = plain, a plain Python function: "
                                             r"decorate it with @pl\.law"):
        @pl.register_controller
        @dataclass(frozen=True)
        class NoAtLaw(pl.Controller):
            type_name: ClassVar[str] = "NoAtLaw"
            law: ClassVar = plain

    @pl.law
    def two(c, extra):
        return 0.0

    with pytest.raises(ParameterError, match=r"the contract's signature is law\(c\)"):
        @pl.register_controller
        @dataclass(frozen=True)
        class TwoArgs(pl.Controller):
            type_name: ClassVar[str] = "TwoArgs"
            law: ClassVar = two

    with pytest.raises(ParameterError, match=r"NoInj\.injections: missing"):
        @pl.register_observer
        @dataclass(frozen=True)
        class NoInj(pl.Observer):
            type_name: ClassVar[str] = "NoInj"
    assert "NoAtLaw" not in ehss.controllers.base.REGISTRY.by_name
