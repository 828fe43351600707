"""A sliding-mode position controller with a boundary layer, written only against the public
API (ehss.plugins): one file, no edit to ehss. See README "Your own controller in 30 lines".

The load flow Q_L reaches x1 through three integrators, so the sliding variable is of second
order, s = e'' + 2 lam e' + lam^2 e (e = x1 - y_d, e'' from the design model (5) with the
estimate Delta_hat_1), and Q_L makes s' = -K sat(s/phi) on the design model:
theta_1 theta_5 Q_L = y_d''' - 2 lam e'' - lam^2 e' - K sat(s/phi)
                      - theta_1 (-theta_3 x2 - theta_4 x3) + theta_2 (theta_1 x3 - theta_2 x2).
"""

from dataclasses import dataclass
from typing import ClassVar

import ehss.plugins as pl

GAINS = pl.controller_params("SlidingMode", [
    pl.Slot("lam", "1/s", "pole of the sliding surface (s + lam)^2", default=300.0,
            check="positive"),
    # K above theta_1 |Delta_2| = 7.5e3 m/s^3, the paper's matched disturbance
    pl.Slot("K", "m/s^3", "switching gain", default=1.0e5, check="positive"),
    pl.Slot("phi", "m/s^2", "boundary-layer width", default=200.0, check="positive"),
])
TERMS = pl.controller_terms("SlidingMode", [pl.Slot("s", "m/s^2", "sliding variable")])
G, T, D, R = GAINS.at, TERMS.at, pl.DESIGN, pl.REF


@pl.law
def sliding_mode(x1, x2, x3, d1h, d2h, dd1h, sv, X, mem, h, valid, P, I, aux, dX):
    th1, th2, th3, th4, th5 = P[D.m_th1], P[D.m_th2], P[D.m_th3], P[D.m_th4], P[D.m_th5]
    lam = P[G.lam]
    a = th1 * x3 - th2 * x2 + d1h  # x2' on the design model (5)
    e, de, dde = x1 - sv[R.yd], x2 - sv[R.dyd], a - sv[R.ddyd]
    s = dde + 2.0 * lam * de + lam * lam * e
    sat = min(1.0, max(-1.0, s / P[G.phi]))
    rhs = (sv[R.dddyd] - 2.0 * lam * dde - lam * lam * de - P[G.K] * sat
           - th1 * (-th3 * x2 - th4 * x3 + d2h) + th2 * a)
    Q = rhs / (th1 * th5)
    aux[pl.TERMS.z1] = e
    aux[pl.TERMS.Q_cmd] = Q
    aux[T.s] = s
    return Q


@pl.register_controller
@dataclass(frozen=True)
class SlidingMode(pl.Controller):
    """Sliding-mode position control with a boundary layer (see the module docstring)."""

    lam: float = GAINS.field("lam")
    K: float = GAINS.field("K")
    phi: float = GAINS.field("phi")

    type_name: ClassVar[str] = "SlidingMode"
    params: ClassVar = GAINS
    terms: ClassVar = TERMS
    law: ClassVar = sliding_mode
