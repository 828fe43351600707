"""The scenarios of the paper's simulation study (Sect. 4): its four controllers under one set
of conditions (:func:`paper_setup`); the published values are :mod:`ehss.paper.published`.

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
from ehss.paper.published import CONTROLLERS, PAPER_REFERENCE
from ehss.plant import Plant, Uncertainty
from ehss.signals import Sine
from ehss.simulation.scenario import Scenario, SimSettings

__all__ = ["CONTROLLER_TYPES", "check_fields", "paper_setup", "paper_uncertainty"]

#: The controller class of each of :data:`~ehss.paper.published.CONTROLLERS` (the ESMO-based OCNCS
#: is an OCNCS fed the ESMO's estimates).
CONTROLLER_TYPES = {"BC": BC, "OCNCS": OCNCS, "ESMO-RABC": RABC, "ESMO-OCNCS": OCNCS}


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
    """The scenario of controller ``name`` (one of :data:`~ehss.paper.published.CONTROLLERS`) in the
    simulation study; ``sim`` overrides the settings, ``derivative`` and ``controller_options`` the
    controller's options (e.g. ``feed``; an unknown one raises
    :class:`~ehss.errors.ParameterError`).

    .. note:: ``derivative`` defaults to ``'analytic'`` (the virtual controls' exact
       derivatives), while ``ehss reproduce`` uses ``'simulink'`` (the numeric derivatives of
       the paper's Simulink model, its ``--derivative`` default): pass
       ``derivative='simulink'`` to get the CLI's numbers of Tables 2-3. The choice is logged
       (logger ``'ehss'``, INFO)."""
    import logging

    logging.getLogger("ehss").info(
        "paper_setup(%r): derivative=%r%s", name, derivative,
        " (ehss reproduce uses 'simulink': pass derivative='simulink' for its numbers)"
        if derivative != "simulink" else " (as ehss reproduce)")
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
