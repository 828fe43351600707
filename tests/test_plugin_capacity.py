"""Component capacities (issue 24, 4): a plug-in far past the caps of issue 9 (12 parameters,
8 states, 7 terms) registers and runs, compiled and under the Python engine alike (to 1e-12);
every component region comes after the shared slots of its vector, so a plug-in's offsets are
the same whatever else is imported; a declaration that does not fit is refused, naming the
region and its capacity."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest

import ehss
from ehss.core.slots import REGIONS, declare, region
from ehss.errors import ParameterError
from ehss.paper.scenarios import paper_setup
from ehss.simulation import SimSettings

sys.path.insert(0, str(Path(__file__).parent / "plugins"))
import big_plugin  # noqa: E402
from big_plugin import BigPlugin  # noqa: E402

SIM = SimSettings(duration="10 ms", dt="10 us", log_rate="100 kHz")  # every step logged


def test_the_plug_in_is_past_the_old_caps_and_sits_at_the_region_bases():
    assert len(big_plugin.GAINS) == 30 > 12
    assert len(big_plugin.STATES) == 11 > 8
    assert len(big_plugin.TERMS) == 10 > 7
    for block, vec in ((big_plugin.GAINS, "P"), (big_plugin.STATES, "X"),
                       (big_plugin.TERMS, "A")):
        base, cap = region(vec, "controller")
        assert block.offsets == tuple(range(base, base + len(block))) and len(block) <= cap


def test_component_regions_come_after_the_shared_regions():
    """Every component region after the shared ones of its vector (in X but the plant's extra
    rows, kept last so that the plain loop integrates only the first rows): the offsets follow
    from the fixed capacities, the same in every process whatever is imported."""
    for vec, regions in REGIONS.items():
        kinds = [(name, kind) for name, _cap, kind in regions
                 if (vec, name) != ("X", "plant.extra")]
        first = [k for _, k in kinds].index("component")
        assert all(k == "component" for _, k in kinds[first:]), vec
    assert REGIONS["X"][-1][0] == "plant.extra"


@pytest.mark.slow
def test_a_large_plug_in_runs_and_the_python_engine_agrees():
    sc = dataclasses.replace(paper_setup("OCNCS", sim=SIM), controller=BigPlugin())
    a = ehss.simulate(sc)
    b = ehss.simulate(sc, engine="python")
    assert a.status == b.status == "ok"
    assert {f"t{j}" for j in range(10)} <= set(a.signals)
    assert set(a.signals) == set(b.signals)
    for k in a.signals:
        x, y = np.asarray(a.signals[k]), np.asarray(b.signals[k])
        assert x.shape == y.shape == (1001,), k
        scale = max(float(np.max(np.abs(x))), 1e-300)
        assert np.max(np.abs(x - y)) <= 1e-12 * scale, (k, np.max(np.abs(x - y)) / scale)
    # the law did its work: it tracks, and the filter terms move
    assert np.max(np.abs(a.signals["x1"] - a.signals["y_d"])) < 1e-3
    assert np.ptp(a.signals["t9"]) > 0.0


@pytest.mark.parametrize(("vec", "name", "cap"), [
    ("P", "controller", 32), ("X", "controller", 12), ("A", "controller", 12),
    ("I", "controller", 4), ("P", "observer", 16), ("X", "observer", 4),
    ("O", "observer", 8), ("I", "observer", 4),
])
def test_a_declaration_that_does_not_fit_names_the_region_and_its_capacity(vec, name, cap):
    assert region(vec, name)[1] == cap
    with pytest.raises(ParameterError) as err:
        declare(vec, name, "TooBig", [(f"s{j}", "-", "") for j in range(cap + 1)])
    msg = str(err.value)
    assert f"TooBig: {cap + 1} slots do not fit region {vec}:{name} (capacity {cap}" in msg
    assert "\n" not in msg
