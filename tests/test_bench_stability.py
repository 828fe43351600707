"""Every controller with its experimental gains stays stable on the simulated bench.

Bounds (2 s at T_s = 1 ms, two-chamber plant through the valve, all bench uncertainties of
ehss.paper.bench_study): no divergence, every logged signal finite, |z1| < 5 mm over the
whole run (half the reference amplitude), |x2| < 0.2 m/s; the OCNCS additionally holds
|z1| < k_b = 1 mm with no recorded violation. The ESMO-OCNCS does NOT hold k_b on this bench
(about 1.8 mm peak in 2 s: the ESMO with its experimental gains lags the bench's uncertainties),
so it is held only to the common 5 mm bound.
"""

import numpy as np
import pytest

from ehss.paper.bench_setup import KB, experiment_setup
from ehss.paper.published import CONTROLLERS
from ehss.simulation import simulate


@pytest.mark.parametrize("name", CONTROLLERS)
def test_experimental_gains_stable(name):
    sc = experiment_setup(name, duration=2.0)
    assert sc.sim.Ts == 1e-3 and sc.plant.model == "two_chamber" and sc.plant.input == "valve"
    assert sc.controller.feed == "measured"
    r = simulate(sc, raise_on_failure=False)
    assert r.status == "ok", r.message
    assert r.t[-1] == pytest.approx(2.0)
    for k in ("x1", "x2", "x3", "u", "Q_L"):
        assert np.all(np.isfinite(r[k])), k
    assert np.max(np.abs(r["z1"])) < 5e-3
    assert np.max(np.abs(r["x2"])) < 0.2
    if name == "OCNCS":
        assert np.max(np.abs(r["z1"])) < KB
        assert r.stats["kb_violation_steps"] == 0
