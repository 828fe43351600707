"""ESMO-based robust adaptive backstepping controller (57)-(58), reconstructed.

(58) leaves x_pr, alpha_1, alpha_2, phi_2..phi_4 and alpha_2c undefined. Reconstructed from
adaptive backstepping with theta_2, theta_3, theta_4 uncertain and theta_1, theta_5 known:

* x_pr is the position reference y_d; z1 = x1 - y_d, alpha_1 = -k1 z1 + y_d-dot.
* alpha_2 = (theta_hat_2 x2 - k2 z2 - z1 + alpha_1-dot - Delta_hat_1)/theta_1, so that
  z2-dot = theta_1 z3 - k2 z2 - z1 - theta_tilde_2 x2 + Delta_tilde_1
  (theta_tilde = theta - theta_hat).
* Q_L = (-k3 z3 - theta_1 z2 + theta_hat_3 x2 + theta_hat_4 x3 - Delta_hat_2 + alpha_2c-dot)/theta_5
  with alpha_2c-dot the derivative of alpha_2 from the selected mode (the command filter's output
  in mode ``filter``, which is what the subscript c denotes), so that
  z3-dot = -k3 z3 - theta_1 z2 - theta_tilde_3 x2 - theta_tilde_4 x3 + Delta_tilde_2 + eps_f,
  eps_f = alpha_2c-dot - alpha_2-dot.
* With V = (z1^2 + z2^2 + z3^2)/2 + sum_i theta_tilde_i^2/(2 tau_i), the adaptation laws
  theta_hat_i-dot = tau_i phi_i with phi_2 = -x2 z2, phi_3 = -x2 z3, phi_4 = -x3 z3 cancel every
  theta_tilde term and leave V-dot = -k1 z1^2 - k2 z2^2 - k3 z3^2 + z2 Delta_tilde_1
  + z3 (Delta_tilde_2 + eps_f), i.e. input-to-state stability with respect to the observer errors
  (which the ESMO drives to a small ball, (20)-(27)) and the filter error eps_f (zero in mode
  ``analytic``). "Robust" is provided by a projection that keeps theta_hat_i inside
  nominal * (1 +- projection), which preserves the V-dot bound (the projected update never
  increases theta_tilde^2).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from ehss.controllers.backstepping import (
    Q_PAPER_RABC,
    Q_STANDARD,
    Theta,
    backstep,
    first_error,
    quadratic_first_step,
)
from ehss.controllers.base import COMMON_I, FILTER_SLOTS, TERMS, Controller, register
from ehss.core import layout as L
from ehss.core.jit import inline_law, law
from ehss.core.slots import Slot, declare

TA = TERMS.at
CIA = COMMON_I.at

GAINS = declare("P", "controller", "RABC", (
    Slot("k1", "1/s", "step-1 gain", default=130.0, check="positive"),
    Slot("k2", "1/s", "step-2 gain", default=125.0, check="positive"),
    Slot("k3", "1/s", "step-3 gain", default=120.0, check="positive"),
    Slot("tau2", "-", "adaptation rate of theta_hat_2 (58)", default=1e-15, check="nonnegative"),
    Slot("tau3", "-", "adaptation rate of theta_hat_3 (58)", default=1e-15, check="nonnegative"),
    Slot("tau4", "-", "adaptation rate of theta_hat_4 (58)", default=1e-15, check="nonnegative"),
    Slot("projection", "-", "theta_hat_i stays within nominal (1 +- projection)",
         default=0.5, check="nonnegative"),
))
STATES = declare("X", "controller", "RABC", FILTER_SLOTS + (
    Slot("theta_hat2", "1/s", "adaptive estimate of theta_2 (58)", logged=True),
    Slot("theta_hat3", "Pa/m", "adaptive estimate of theta_3 (58)", logged=True),
    Slot("theta_hat4", "1/s", "adaptive estimate of theta_4 (58)", logged=True),
))
G = GAINS.at
S = STATES.at
D = L.DESIGN_P.at


@law
def _project(rate, value, nominal, rel):
    """Projection of an adaptation rate onto [nominal (1 - rel), nominal (1 + rel)]."""
    lo = nominal * (1.0 - rel)
    hi = nominal * (1.0 + rel)
    if lo > hi:
        lo, hi = hi, lo
    if value >= hi and rate > 0.0:
        return 0.0
    if value <= lo and rate < 0.0:
        return 0.0
    return rate


@law
def _clamp(value, nominal, rel):
    lo = nominal * (1.0 - rel)
    hi = nominal * (1.0 + rel)
    if lo > hi:
        lo, hi = hi, lo
    if value < lo:
        return lo
    if value > hi:
        return hi
    return value


@inline_law
def rabc_project(X, P, I):
    """Keep theta_hat_2..4 inside nominal (1 +- projection) after an integration step: the rate
    projection of :func:`_project` stops the drift at the bound, this removes the overshoot a
    finite step can make past it (a discrete projection onto the same set)."""
    rel = P[G.projection]
    X[S.theta_hat2] = _clamp(X[S.theta_hat2], P[D.m_th2], rel)
    X[S.theta_hat3] = _clamp(X[S.theta_hat3], P[D.m_th3], rel)
    X[S.theta_hat4] = _clamp(X[S.theta_hat4], P[D.m_th4], rel)


@inline_law
def rabc_law(c):
    """The RABC (58) with the adaptation laws theta_hat_i-dot = tau_i phi_i (projected)."""
    P = c.P
    X = c.X
    x2 = c.x.x2
    x3 = c.x.x3
    th = Theta(P[D.m_th1], X[S.theta_hat2], X[S.theta_hat3], X[S.theta_hat4], P[D.m_th5])
    z1, z1d, x2d, z1dd = first_error(c, th.th1, th.th2)
    s1 = quadratic_first_step(P[G.k1], z1, z1d, z1dd, c.ref)
    rel = P[G.projection]
    # (58): theta_hat_2-dot = tau_2 phi_2, phi_2 = -x2 z2
    dth2 = _project(-P[G.tau2] * x2 * (x2 - s1.alpha1), th.th2, P[D.m_th2], rel)
    c.dX[S.theta_hat2] = dth2
    form = Q_PAPER_RABC if c.I[CIA.signs] == 1 else Q_STANDARD
    Q, _z2, z3 = backstep(c, th, s1, x2d, P[G.k2], P[G.k3], dth2, form)
    c.dX[S.theta_hat3] = _project(-P[G.tau3] * x2 * z3, th.th3, P[D.m_th3], rel)
    c.dX[S.theta_hat4] = _project(-P[G.tau4] * x3 * z3, th.th4, P[D.m_th4], rel)
    c.aux[TA.z1] = z1
    c.aux[TA.barrier] = 0.0
    return Q


@register
@dataclass(frozen=True)
class RABC(Controller):
    """ESMO-based robust adaptive backstepping controller (57)-(58), reconstructed as documented
    in :mod:`ehss.controllers.rabc`. Gains of Sect. 4 iii: k1 = 130, k2 = 125, k3 = 120,
    tau_2 = tau_3 = tau_4 = 1e-15; ``projection`` bounds theta_hat_i to nominal (1 +- projection).
    """

    k1: float = GAINS.field("k1")
    k2: float = GAINS.field("k2")
    k3: float = GAINS.field("k3")
    tau2: float = GAINS.field("tau2")
    tau3: float = GAINS.field("tau3")
    tau4: float = GAINS.field("tau4")
    projection: float = GAINS.field("projection")
    use_estimates: bool = True

    type_name: ClassVar[str] = "RABC"
    params: ClassVar = GAINS
    states: ClassVar = STATES
    law: ClassVar = rabc_law
    project: ClassVar = rabc_project
    uses_command_filter: ClassVar[bool] = True

    def initial_states(self, plant) -> dict:
        nom = plant.params
        return {"theta_hat2": nom.theta2, "theta_hat3": nom.theta3, "theta_hat4": nom.theta4}

    @classmethod
    def paper_simulation(cls, **kw) -> RABC:
        return cls(**kw)

    paper_experiment = paper_simulation
