"""Backstepping controller (Sect. 4 i), with the signs corrected (see
:mod:`ehss.controllers.backstepping`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from ehss.controllers.backstepping import (
    Q_PAPER_BC,
    Q_STANDARD,
    backstep,
    design_theta,
    first_error,
    quadratic_first_step,
)
from ehss.controllers.base import COMMON_I, FILTER_SLOTS, TERMS, Controller, register
from ehss.core import layout as L
from ehss.core.jit import inline_law
from ehss.core.slots import Slot, declare

TA = TERMS.at
CIA = COMMON_I.at

GAINS = declare("P", "controller", "BC", (
    Slot("k1", "1/s", "step-1 gain", default=319.0, check="positive"),
    Slot("k2", "1/s", "step-2 gain", default=300.0, check="positive"),
    Slot("k3", "1/s", "step-3 gain", default=300.0, check="positive"),
))
STATES = declare("X", "controller", "BC", FILTER_SLOTS)
G = GAINS.at
D = L.DESIGN_P.at


@inline_law
def bc_law(c):
    """BC: alpha_1 = -k1 z1 + y_d-dot, alpha_2 and Q_L of (31) with the quadratic Lyapunov
    function (corrected signs), or Sect. 4 i as printed with ``signs='paper'``."""
    P = c.P
    th = design_theta(P)
    z1, z1d, x2d, z1dd = first_error(c, th.th1, th.th2)
    s1 = quadratic_first_step(P[G.k1], z1, z1d, z1dd, c.ref)
    form = Q_PAPER_BC if c.I[CIA.signs] == 1 else Q_STANDARD
    Q, _z2, _z3 = backstep(c, th, s1, x2d, P[G.k2], P[G.k3], 0.0, form)
    c.aux[TA.z1] = z1
    c.aux[TA.barrier] = 0.0
    return Q


@register
@dataclass(frozen=True)
class BC(Controller):
    """Backstepping controller (Sect. 4 i), with the signs corrected (see
    :mod:`ehss.controllers.backstepping`). Simulation gains k1 = 319, k2 = 300, k3 = 300."""

    k1: float = GAINS.field("k1")
    k2: float = GAINS.field("k2")
    k3: float = GAINS.field("k3")

    type_name: ClassVar[str] = "BC"
    params: ClassVar = GAINS
    law: ClassVar = bc_law
    uses_command_filter: ClassVar[bool] = True

    @classmethod
    def paper_simulation(cls, **kw) -> BC:
        return cls(k1=319.0, k2=300.0, k3=300.0, **kw)

    @classmethod
    def paper_experiment(cls, **kw) -> BC:
        return cls(k1=130.0, k2=125.0, k3=110.0, **kw)
