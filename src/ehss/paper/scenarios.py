"""The paper's simulation study (Sect. 4): its four controllers under one set of conditions,
and the published values of Tables 2 and 3.

Conditions: y_d = 0.01 sin(2 pi t) m, Delta_1 = 2 sin(2 pi t) m/s^2, Delta_2 = 2e9 sin(2 pi t)
Pa/s, the parameters of Table 1, k_b = 0.001 m, Q_L as the plant input, the controllers fed the
true states, each with its simulation gains of Sect. 4 i-iv.

Choices the paper does not state (defaults; the reproduction report studies their effect):
the plant starts at rest on the reference (x = [y_d(0), 0, 0]), the observer at x_hat = [x1(0),
0, 0, 0, 0]; RK4 at dt = 1e-6 s with the law at every stage; analytic virtual-control
derivatives.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable

from ehss.controllers import BC, OCNCS, RABC
from ehss.errors import ConfigError, ParameterError
from ehss.observers import ESMO
from ehss.plant import Plant, Uncertainty
from ehss.signals import Sine
from ehss.simulation.scenario import Scenario, SimSettings

CONTROLLERS = ("BC", "OCNCS", "ESMO-RABC", "ESMO-OCNCS")
#: The controller class of each of :data:`CONTROLLERS` (the ESMO-based OCNCS is an OCNCS fed
#: the ESMO's estimates).
CONTROLLER_TYPES = {"BC": BC, "OCNCS": OCNCS, "ESMO-RABC": RABC, "ESMO-OCNCS": OCNCS}

#: Table 2 columns (fit indicators) and Table 3 columns (error statistics), in the paper's order.
TABLE2_KEYS: tuple[str, ...] = ("pe", "rmse", "r2", "nse", "rsr")
TABLE3_KEYS: tuple[str, ...] = (
    "mean", "median", "skewness", "kurtosis", "cv", "ci_low", "ci_high",
)
#: Column headers with units, as printed in the paper.
KEY_LABELS: dict[str, str] = {
    "pe": "PE of |z1| [m]", "rmse": "RMSE [m]", "r2": "R-squared", "nse": "NSE", "rsr": "RSR",
    "mean": "mean [m]", "median": "median [m]", "skewness": "skewness", "kurtosis": "kurtosis",
    "cv": "CV", "ci_low": "CI low [m]", "ci_high": "CI high [m]",
    "kb_violations": "samples with |z1| >= k_b",
}

#: Table 2 and Table 3 as published (simulation study); CI as (low, high).
PAPER_TABLES = {
    "BC": dict(pe=0.0022, rmse=0.0015, r2=0.9996, nse=0.9512, rsr=1.2176, mean=-2.485e-6,
               median=-3.782e-5, skewness=0.0048, kurtosis=1.4999, cv=-620.142,
               ci_low=-7.0394e-5, ci_high=6.3405e-5),
    "OCNCS": dict(pe=4.0509e-5, rmse=2.8648e-5, r2=0.9998, nse=0.9914, rsr=0.9951,
                  mean=3.5243e-9, median=5.1693e-8, skewness=-3.5834e-4, kurtosis=1.4999,
                  cv=8.1309e3, ci_low=-1.2133e-6, ci_high=1.2765e-6),
    "ESMO-RABC": dict(pe=3.1136e-5, rmse=2.2011e-5, r2=1.0, nse=1.0, rsr=1.0031,
                      mean=2.2138e-10, median=5.1729e-8, skewness=-3.0169e-5, kurtosis=1.5007,
                      cv=9.9451e4, ci_low=-9.294e-7, ci_high=9.8403e-7),
    "ESMO-OCNCS": dict(pe=1.9471e-5, rmse=1.3766e-5, r2=1.0, nse=1.0, rsr=0.9981,
                       mean=1.4018e-9, median=1.454e-9, skewness=-3.0159e-4, kurtosis=1.5005,
                       cv=9.8227e3, ci_low=-5.8447e-7, ci_high=5.8445e-7),
}
for _row in PAPER_TABLES.values():
    _row["kb_violations"] = None  # the paper reports no count (Figs 3-6 show BC exceeds k_b)

#: Whether |z_1| < k_b held in the paper's simulation (Sect. 4.1 on Figs 3-6): the BC "can't
#: constrain the tracking error within k_b = 0.001 m", the OCNCS "robustly confines" it and the
#: two ESMO-based laws track within a few 1e-5 m (Table 2).
PAPER_KB_HELD = {"BC": False, "OCNCS": True, "ESMO-RABC": True, "ESMO-OCNCS": True}

#: The reference amplitude [m] and frequency [Hz] of Sect. 4 (y_d = 0.01 sin(2 pi t)).
PAPER_REFERENCE = (0.01, 1.0)


def paper_uncertainty() -> Uncertainty:
    """Delta_1 = 2 sin(2 pi t) [m/s^2], Delta_2 = 2e9 sin(2 pi t) [Pa/s] (Sect. 4)."""
    return Uncertainty(delta1=Sine(2.0, 1.0), delta2=Sine(2.0e9, 1.0))


def check_fields(cls, keys: Iterable[str], path: str, *, settings: bool = True) -> None:
    """Refuse a key of ``keys`` that is not a field of dataclass ``cls``: a
    :class:`~ehss.errors.ConfigError` (``settings``) or :class:`~ehss.errors.ParameterError`
    (a function's options) naming ``path.key`` and the valid fields."""
    valid = {f.name for f in dataclasses.fields(cls) if f.init}
    for key in keys:
        if key not in valid:
            msg = f"{path}.{key}: unknown field; valid fields: {', '.join(sorted(valid))}"
            if settings:
                raise ConfigError(msg, path=f"{path}.{key}")
            raise ParameterError(msg, field=key)


def paper_setup(name: str, *, sim: SimSettings | None = None, derivative: str = "analytic",
                **controller_options) -> Scenario:
    """The scenario of controller ``name`` (one of :data:`CONTROLLERS`) in the simulation
    study; ``sim`` overrides the settings, ``derivative`` and ``controller_options`` the
    controller's options (e.g. ``feed``; an unknown one raises
    :class:`~ehss.errors.ParameterError`)."""
    opts = {"derivative": derivative, "kb": 0.001, **controller_options}
    if name in CONTROLLER_TYPES:
        check_fields(CONTROLLER_TYPES[name], controller_options, "controller", settings=False)
    if name == "BC":
        ctrl, obs = BC.paper_simulation(**opts), None
    elif name == "OCNCS":
        ctrl, obs = OCNCS.paper_simulation(**opts), None
    elif name == "ESMO-RABC":
        ctrl, obs = RABC.paper_simulation(**opts), ESMO.paper_rabc()
    elif name == "ESMO-OCNCS":
        ctrl, obs = OCNCS.paper_simulation(use_estimates=True, **opts), ESMO.paper_simulation()
    else:
        raise ParameterError(
            f"unknown controller {name!r}; choose one of {', '.join(CONTROLLERS)}",
            field="controller", value=name,
        )
    return Scenario(
        controller=ctrl,
        observer=obs,
        plant=Plant(),
        uncertainty=paper_uncertainty(),
        reference=Sine(*PAPER_REFERENCE),
        sim=sim or SimSettings(duration=5.0, dt=1e-6, log_rate=1000.0),
        name=name,
    )
