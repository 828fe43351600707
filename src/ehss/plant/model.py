"""The load-pressure model (5), written once.

.. math::

    \\dot x_1 = x_2,\\qquad
    \\dot x_2 = \\theta_1 x_3 - \\theta_2 x_2 + \\ldots,\\qquad
    \\dot x_3 = -\\theta_3 x_2 - \\theta_4 x_3 + \\theta_5 Q_L + \\ldots

The true plant (:func:`ehss.plant.dynamics.plant_deriv`, with the true theta and the
disturbances), the design model the observers integrate (:mod:`ehss.observers.base`, with the
nominal theta and the estimates), the analytic chain rule of the backstepping laws
(:mod:`ehss.controllers.backstepping`) and the lumped uncertainties the simulator logs
(:func:`ehss.plant.dynamics.lumped_uncertainty`) all call these two functions; each caller adds
its own terms after them, in its own order.
"""

from __future__ import annotations

from ehss.core.jit import law
from ehss.core.slots import Slot, declare

#: The states of (5), the first rows of the joint state X.
PLANT_X = declare("X", "plant", "plant", (
    Slot("x1", "m", "position"), Slot("x2", "m/s", "velocity"),
    Slot("x3", "Pa", "load pressure p_L"),
))

#: theta of the nominal design model (5), which the controllers and observers use.
DESIGN_P = declare("P", "design", "design model", tuple(
    Slot(f"m_th{i}", u, f"theta_{i} of the nominal design model (5) (controllers, observers)")
    for i, u in enumerate(("m/(s^2 Pa)", "1/s", "Pa/m", "1/s", "Pa s/m^3"), start=1)
))


@law
def accel(th1, th2, x2, x3):
    """The model part of x_2-dot in (5): theta_1 x_3 - theta_2 x_2 [m/s^2]."""
    return th1 * x3 - th2 * x2


@law
def pressure_rate(th3, th4, x2, x3):
    """The state part of x_3-dot in (5): -theta_3 x_2 - theta_4 x_3 [Pa/s] (theta_5 Q_L and
    the disturbance are the caller's)."""
    return -th3 * x2 - th4 * x3

