"""Output-constraint nonlinear control scheme (31) on the barrier Lyapunov function (33).

z1 = x1 - y_d, alpha_1 = -k1 z1 (k_b^2 - z1^2) + y_d-dot,
alpha_2 = (theta_2 x2 - k2 z2 + alpha_1-dot - z1/(k_b^2 - z1^2) - Delta_hat_1)/theta_1,
Q_L = (theta_3 x2 + theta_4 x3 - Delta_hat_2 + alpha_2-dot - k3 z3 - theta_1 z2)/theta_5;
with the BLF (33) the closed loop satisfies (49).
The law is undefined for |z1| >= k_b. The simulator refuses to start there and, by default, stops
when the bound is reached; in ``record`` mode it continues with z1 clipped to +-(1 - eps) k_b
inside the law (a saturated barrier that keeps the restoring sign) and records the violation.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from ehss.controllers.backstepping import (
    Q_STANDARD,
    FirstStep,
    backstep,
    design_theta,
    first_error,
)
from ehss.controllers.base import COMMON_P, FILTER_SLOTS, TERMS, Controller, register
from ehss.core import layout as L
from ehss.core.jit import inline_law
from ehss.core.slots import Slot, declare
from ehss.core.validate import choice

TA = TERMS.at
CPA = COMMON_P.at

GAINS = declare("P", "controller", "OCNCS", (
    Slot("k1", "1/(m^2 s)", "step-1 gain of (31)", default=200.0, check="positive"),
    Slot("k2", "1/s", "step-2 gain", default=2000.0, check="positive"),
    Slot("k3", "1/s", "step-3 gain", default=200.0, check="positive"),
    Slot("barrier_eps", "-", "record mode: |z1| is clipped to (1 - eps) k_b inside the law",
         default=1e-6, check="positive"),
    Slot("kb", "m", "the barrier k_b of (33) (the controller's kb, also its counting bound)",
         default=0.001, check="positive"),
))
STATES = declare("X", "controller", "OCNCS", FILTER_SLOTS)
G = GAINS.at
D = L.DESIGN_P.at


@inline_law
def barrier_first_step(k1, kb, eps, z1, z1d, z1dd, sv):
    """Step 1 on the BLF (33): alpha_1 = -k1 z1 (k_b^2 - z1^2) + y_d-dot (31) with z1 clipped to
    +-(1 - eps) k_b; returns alpha_1, its rates, the barrier z1/(k_b^2 - z1^2) and its rate
    (a :class:`~ehss.controllers.backstepping.FirstStep`)."""
    kb2 = kb * kb
    lim = kb * (1.0 - eps)
    zc = z1
    if zc > lim:
        zc = lim
    elif zc < -lim:
        zc = -lim
    den = kb2 - zc * zc
    alpha1 = -k1 * zc * den + sv[L.SV_DYD]  # (31)
    g = kb2 - 3.0 * zc * zc
    da1_an = -k1 * z1d * g + sv[L.SV_DDYD]
    dda1_an = -k1 * (z1dd * g - 6.0 * zc * z1d * z1d) + sv[L.SV_DDDYD]
    inv_den = 1.0 / den
    bar = zc * inv_den  # z1 / (k_b^2 - z1^2)
    dbar = z1d * (kb2 + zc * zc) * (inv_den * inv_den)
    return FirstStep(alpha1, da1_an, dda1_an, bar, dbar)


@inline_law
def ocncs_law(c):
    """The OCNCS (31)."""
    P = c.P
    th = design_theta(P)
    z1, z1d, x2d, z1dd = first_error(c, th.th1, th.th2)
    s1 = barrier_first_step(P[G.k1], P[G.kb], P[G.barrier_eps], z1, z1d, z1dd, c.ref)
    Q, _z2, _z3 = backstep(c, th, s1, x2d, P[G.k2], P[G.k3], 0.0, Q_STANDARD)
    c.aux[TA.z1] = z1
    c.aux[TA.barrier] = s1.bar
    return Q


@register
@dataclass(frozen=True)
class OCNCS(Controller):
    """Output-constraint nonlinear control scheme (31) on the barrier Lyapunov function (33).

    ``use_estimates=False`` is the OCNCS of Sect. 4 ii (Delta_hat = 0); with ``True`` and an
    ESMO it is the proposed ESMO-based OCNCS of Sect. 4 iv. ``on_violation`` says what happens
    when |z_1| reaches k_b during a run: 'raise' (stop with an error naming time and state) or
    'record' (continue with the barrier saturated and count the violation).

    Parameters
    ----------
    k1, k2, k3 : float
        Gains of the three steps of (31).
    on_violation : {'raise', 'record'}
        What happens when |z_1| reaches k_b (above).
    barrier_eps : float
        Record mode: |z_1| is clipped to (1 - eps) k_b inside the law.
    kb : float
        The barrier k_b of (33) [m], also the bound violations are counted against.
    """

    k1: float = GAINS.field("k1")
    k2: float = GAINS.field("k2")
    k3: float = GAINS.field("k3")
    on_violation: str = "raise"
    barrier_eps: float = GAINS.field("barrier_eps")
    kb: float = GAINS.field("kb")  # the barrier of (33); also the counting bound (Controller)

    type_name: ClassVar[str] = "OCNCS"
    barrier: ClassVar[bool] = True
    params: ClassVar = GAINS
    law: ClassVar = ocncs_law
    uses_command_filter: ClassVar[bool] = True

    def _validate(self):
        choice("on_violation", self.on_violation, ("raise", "record"))

    @classmethod
    def paper_simulation(cls, **kw) -> OCNCS:
        return cls(k1=200.0, k2=2000.0, k3=200.0, **kw)

    @classmethod
    def paper_experiment(cls, **kw) -> OCNCS:
        return cls(k1=130.0, k2=400.0, k3=130.0, **kw)
