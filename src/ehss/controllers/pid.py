"""A PID position controller on the load flow, the industrial baseline."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from ehss.controllers.base import TERMS, Controller, register
from ehss.core import layout as L
from ehss.core.jit import inline_law
from ehss.core.slots import Slot, declare
from ehss.core.validate import finite

TA = TERMS.at

GAINS = declare("P", "controller", "PID", (
    Slot("kp", "m^2/s", "proportional gain on e = y_d - x1", default=0.0188, check="nonnegative"),
    Slot("ki", "m^2/s^2", "integral gain", default=1.0, check="nonnegative"),
    Slot("kd", "m^2", "derivative gain on e-dot = y_d-dot - x2", default=0.0, check="nonnegative"),
    Slot("kff", "-", "velocity feed-forward k_ff A_p y_d-dot", default=1.0, check="nonnegative"),
))
STATES = declare("X", "controller", "PID", (
    Slot("integral", "m s", "integral of the position error e"),
))
G = GAINS.at
S = STATES.at
D = L.DESIGN_P.at


@inline_law
def pid_law(c):
    """Q_L = k_p e + k_i int(e) + k_d e-dot + k_ff A_p y_d-dot, e = y_d - x1, e-dot = y_d-dot - x2
    (A_p = theta_3/theta_5 of the nominal model)."""
    P = c.P
    sv = c.ref
    e = sv[L.SV_YD] - c.x.x1
    de = sv[L.SV_DYD] - c.x.x2
    Ap = P[D.m_th3] / P[D.m_th5]
    Q = P[G.kp] * e + P[G.ki] * c.X[S.integral] + P[G.kd] * de + P[G.kff] * Ap * sv[L.SV_DYD]
    c.dX[S.integral] = e
    aux = c.aux
    aux[TA.z1] = -e
    aux[TA.z2] = -de
    aux[TA.z3] = 0.0
    aux[TA.alpha1] = 0.0
    aux[TA.alpha2] = 0.0
    aux[TA.dalpha1] = 0.0
    aux[TA.dalpha2] = 0.0
    aux[TA.barrier] = 0.0
    aux[TA.Q_cmd] = Q
    return Q


@register
@dataclass(frozen=True)
class PID(Controller):
    """PID position controller on the load flow, the industrial baseline:
    Q_L = kp e + ki int e + kd e-dot + kff A_p y_d-dot with e = y_d - x_1.

    Default gains: kp = A_p * 10 rad/s, ki = 1 m^2/s^2, velocity feed-forward. Pure P
    control of the flow closes s^3 + (theta_2 + theta_4) s^2 + (theta_1 theta_3 + theta_2
    theta_4) s + theta_1 theta_5 k_p, stable (Routh) only for
    k_p < (theta_2 + theta_4)(theta_1 theta_3 + theta_2 theta_4)/(theta_1 theta_5), i.e.
    kp/A_p < 20 rad/s on Table 1's lightly damped cylinder, so higher gains need damping
    (``kd`` acts on the velocity error).
    """

    kp: float = GAINS.field("kp")
    ki: float = GAINS.field("ki")
    kd: float = GAINS.field("kd")
    kff: float = GAINS.field("kff")

    type_name: ClassVar[str] = "PID"
    params: ClassVar = GAINS
    states: ClassVar = STATES
    law: ClassVar = pid_law

    def _validate(self):
        finite("kp", self.kp)
