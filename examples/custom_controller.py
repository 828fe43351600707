"""Your own controller: sliding-mode position control
=====================================================

Public API only (ehss.plugins): s = e'' + 2 lam e' + lam^2 e on (5); s' = -K sat(s/phi)."""
from dataclasses import dataclass
from typing import ClassVar

import ehss.plugins as pl

GAINS = pl.controller_params("SlidingMode", [
    pl.Slot("lam", "1/s", "pole of the surface (s + lam)^2", default=300.0, check="positive"),
    pl.Slot("K", "m/s^3", "switching gain, > theta_1 |Delta_2|", default=1.0e5, check="positive"),
    pl.Slot("phi", "m/s^2", "boundary-layer width", default=200.0, check="positive")])
TERMS = pl.controller_terms("SlidingMode", [pl.Slot("s", "m/s^2", "sliding variable")])
G, T, D, R = GAINS.at, TERMS.at, pl.DESIGN, pl.REF


@pl.law
def sliding_mode(c):  # c: the loop's record, pl.Context
    P, sv, x1, x2 = c.P, c.ref, c.x.x1, c.x.x2
    th1, th2, lam = P[D.m_th1], P[D.m_th2], P[G.lam]
    a, b = pl.design_model(c)  # (5) with the estimates: x2', and x3' less theta_5 Q_L
    e, de, dde = x1 - sv[R.yd], x2 - sv[R.dyd], a - sv[R.ddyd]
    s = dde + 2.0 * lam * de + lam * lam * e
    sat = min(1.0, max(-1.0, s / P[G.phi]))
    Q = (sv[R.dddyd] - 2.0 * lam * dde - lam * lam * de - P[G.K] * sat - th1 * b
         + th2 * a) / (th1 * P[D.m_th5])
    c.aux[pl.TERMS.z1], c.aux[pl.TERMS.Q_cmd], c.aux[T.s] = e, Q, s
    return Q

@pl.register_controller
@dataclass(frozen=True)
class SlidingMode(pl.Controller):
    lam: float = GAINS.field("lam")
    K: float = GAINS.field("K")
    phi: float = GAINS.field("phi")
    type_name: ClassVar[str] = "SlidingMode"
    params: ClassVar = GAINS
    terms: ClassVar = TERMS
    law: ClassVar = sliding_mode
