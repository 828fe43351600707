"""Which compiled loop a scenario runs (ehss.simulation.family): by default a loop of its own
controller and observer alone (nothing else is compiled into it), the shared built-in loop in
``EHSS_LOOPS=shared`` or inside :func:`~ehss.simulation.family.shared_loops`; the two give
the same results bit for bit."""

from __future__ import annotations

import threading

import numpy as np
import pytest

import ehss
from ehss.controllers import BUILTIN as CONTROLLERS
from ehss.observers import BUILTIN as OBSERVERS
from ehss.simulation import explain, family


@pytest.fixture
def scenario_loops(monkeypatch):
    """The default (the suite runs in the shared loop, tests/conftest.py)."""
    monkeypatch.setenv("EHSS_LOOPS", "scenario")


def _others(names_of, classes, mine) -> list[str]:
    return [n for c in classes if c is not None and c is not mine for n in names_of(c)]


def test_a_scenarios_loop_holds_its_laws_alone(scenario_loops):
    sc = ehss.paper_setup("ESMO-OCNCS")
    assert family.loops() == "scenario"
    assert family.loop_key(sc) == (type(sc.controller), type(sc.observer), True)
    fam = family.kernels_for(sc)
    assert fam is not family.BUILTIN and fam.tag != "builtin" and not fam.plugin
    assert fam.plain_plant and "plant: the load-pressure model (5) alone" in explain(sc)
    src = fam.dispatch.source
    assert "return ocncs_law(c)  # OCNCS: this family's only controller" in src
    assert "esmo_injections(o)  # ESMO: this family's only observer" in src
    assert "kind == " not in src
    for name in _others(lambda c: [c.law.py_func.__name__], CONTROLLERS, type(sc.controller)):
        assert name not in src
    for name in _others(lambda c: [c.injections.py_func.__name__], OBSERVERS, type(sc.observer)):
        assert name not in src
    assert explain(sc).endswith(src) and f"compiled family {fam.tag!r}" in explain(sc)
    assert family.by_tag(fam.tag) is fam


def test_a_scenario_without_an_observer_compiles_none(scenario_loops):
    sc = ehss.paper_setup("OCNCS")
    assert sc.observer is None
    assert family.loop_key(sc) == (type(sc.controller), family.NO_OBSERVER, True)
    src = family.kernels_for(sc).dispatch.source
    assert "# no observer (code in parentheses; 0: none)." in src
    assert "no_injections(o)  # no observer" in src and "return  # (no observer)" in src
    assert "observer_deriv(" not in src and "return False  # (forward Euler)" in src


def test_shared_loops_in_a_block_and_by_the_environment(scenario_loops, monkeypatch):
    sc = ehss.paper_setup("ESMO-RABC")
    assert family.kernels_for(sc) is not family.BUILTIN
    seen = []
    with family.shared_loops():
        assert family.loops() == "shared"
        with family.shared_loops():  # nested
            assert family.kernels_for(sc) is family.BUILTIN
        t = threading.Thread(target=lambda: seen.append(family.kernels_for(sc)))
        t.start()
        t.join()
        assert family.loops() == "shared"
    assert seen == [family.BUILTIN]  # the block holds in every thread
    assert family.loops() == "scenario"
    monkeypatch.setenv("EHSS_LOOPS", "shared")
    assert family.loop_key(sc) == (None, None) and family.kernels_for(sc) is family.BUILTIN


def test_a_plugin_has_its_own_family_in_either_mode(monkeypatch):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent / "plugins"))
    import pid_plugin

    sc = ehss.Scenario(controller=pid_plugin.PIDPlugin())
    for mode in family.LOOPS:
        monkeypatch.setenv("EHSS_LOOPS", mode)
        fam = family.kernels_for(sc)
        assert fam.plugin and fam is not family.BUILTIN
    monkeypatch.setenv("EHSS_LOOPS", "shared")
    assert family.loop_key(sc) == (pid_plugin.PIDPlugin, None)


def test_the_scenarios_loop_computes_the_shared_loops_result_bit_for_bit(scenario_loops):
    sc = ehss.paper_setup("OCNCS", sim=ehss.SimSettings(duration=0.003, dt=1e-5,
                                                        log_rate=1e4))
    own = ehss.simulate(sc)
    with family.shared_loops():
        shared = ehss.simulate(sc)
    assert family.kernels_for(sc) is not family.BUILTIN
    assert len(own.t) == len(shared.t) > 20 and list(own.names) == list(shared.names)
    assert {"x1", "x2", "x3", "u"} <= set(own.names)
    for name in own.names:
        assert np.array_equal(own[name], shared[name]), name
    assert np.array_equal(own.t, shared.t)


def test_several_builtin_pairs_share_the_builtin_loop(scenario_loops):
    one = [ehss.paper_setup("OCNCS"), ehss.paper_setup("OCNCS")]
    mixed = [ehss.paper_setup("OCNCS"), ehss.paper_setup("BC")]
    with family.loops_for(one):
        assert family.loops() == "scenario"
    with family.loops_for(mixed):
        assert family.loops() == "shared"
        assert all(family.kernels_for(s) is family.BUILTIN for s in mixed)
    assert family.loops() == "scenario"


def test_a_batch_in_lanes_runs_the_scenarios_loop_bit_for_bit(scenario_loops):
    from dataclasses import replace

    base = ehss.paper_setup("OCNCS", sim=ehss.SimSettings(duration=0.002, dt=1e-5,
                                                          log_rate=1e4))
    scs = [replace(base, controller=replace(base.controller, k1=base.controller.k1 * g))
           for g in np.linspace(0.8, 1.2, 16)]
    single = [ehss.simulate(s) for s in scs]
    assert family.kernels_for(scs[0]) is not family.BUILTIN
    lanes = ehss.simulate_batch(scs, lanes=True)
    with family.shared_loops():
        shared = ehss.simulate_batch(scs, lanes=True)
    for a, b, c in zip(lanes, shared, single, strict=True):
        for name in c.names:
            assert np.array_equal(a[name], c[name]) and np.array_equal(b[name], c[name]), name


def test_a_realistic_plant_keeps_its_terms_a_plain_one_prunes_them(scenario_loops):
    from dataclasses import replace

    from ehss.plant import dynamics

    sc = ehss.paper_setup("OCNCS")
    two = replace(sc, plant=replace(sc.plant, model="two_chamber", input="valve"))
    assert family.plain_plant(sc) and not family.plain_plant(two)
    plain, full = family.kernels_for(sc), family.kernels_for(two)
    assert plain.dispatch is full.dispatch and plain.tag != full.tag
    assert plain.plain_plant and not full.plain_plant and int(plain.tag, 16) >= 0
    # the plain loop's plant derivative is a copy compiled with REALISTIC = 0
    assert plain.overrides["REALISTIC"] == 0 and "REALISTIC" not in full.overrides
    assert plain.overrides["plant_deriv"].py_func.__globals__["REALISTIC"] == 0
    assert dynamics.REALISTIC == 1 and "plant_deriv" not in full.overrides
