"""A linear extended state observer (bandwidth parameterisation).

The position chain has the characteristic polynomial :math:`(s+\\omega_o)^3`,
:math:`v_1 = 3\\omega_o\\tilde y_1`, :math:`v_2 = 3\\omega_o^2 \\tilde y_1`,
:math:`r_1 = \\omega_o^3 \\tilde y_1`; the pressure chain :math:`(s+\\omega_p)^2`,
:math:`v_3 = 2\\omega_p \\tilde y_3`, :math:`r_2 = \\omega_p^2 \\tilde y_3`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from ehss.core.jit import inline_law
from ehss.core.slots import Slot, declare
from ehss.core.validate import positive
from ehss.observers.base import EST, INJ, Observer, register

GAINS = declare("P", "observer", "ESO", (
    Slot("omega", "rad/s", "bandwidth of the position chain", default=1000.0),
    Slot("omega_p", "rad/s", "bandwidth of the pressure chain", default=2000.0),
))
G = GAINS.at
E = EST.at
J = INJ.at


@inline_law
def eso_injections(o):
    """Injections of the linear ESO with bandwidths omega (position) and omega_p (pressure)."""
    P = o.P
    inj = o.inj
    e1 = o.y.y1 - o.X[E.x_hat1]
    e3 = o.y.y3 - o.X[E.x_hat3]
    w = P[G.omega]
    wp = P[G.omega_p]
    inj[J.inj1] = 3.0 * w * e1
    inj[J.inj2] = 3.0 * w * w * e1
    inj[J.inj_rate1] = w * w * w * e1
    inj[J.inj3] = 2.0 * wp * e3
    inj[J.inj_rate2] = wp * wp * e3


@register
@dataclass(frozen=True)
class ESO(Observer):
    """Linear extended state observer (bandwidth parameterisation): position chain
    (s + omega)^3, pressure chain (s + omega_p)^2."""

    omega: float = GAINS.field("omega")
    omega_p: float = GAINS.field("omega_p")

    type_name: ClassVar[str] = "ESO"
    params: ClassVar = GAINS
    injections: ClassVar = eso_injections

    def _validate(self):
        positive("omega", self.omega, "rad/s")
        positive("omega_p", self.omega_p, "rad/s")
