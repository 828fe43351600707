"""A plug-in law that fails on purpose, for the real-time fault matrix
(tests/test_rt_fault_matrix.py): a proportional flow law that, once the reference y_d passes
``y_trip``, returns a NaN command (``fail = 0``) or raises inside the compiled law
(``fail = 1``)."""

from dataclasses import dataclass
from typing import ClassVar

import ehss.plugins as pl

GAINS = pl.controller_params("FaultyLaw", [
    pl.Slot("kp", "m^2/s", "proportional flow gain", default=1.0e-2, check="positive"),
    pl.Slot("y_trip", "m", "the reference from which the law fails", default=0.005,
            check="positive"),
    pl.Slot("fail", "-", "0: a NaN command, 1: the law raises", default=0.0,
            check="nonnegative"),
])
G, D, R, T = GAINS.at, pl.DESIGN, pl.REF, pl.TERMS


@pl.law
def faulty_law(c):
    P, sv, aux = c.P, c.ref, c.aux
    e = sv[R.yd] - c.x.x1
    Ap = P[D.m_th3] / P[D.m_th5]
    Q = P[G.kp] * e + Ap * sv[R.dyd]
    if sv[R.yd] > P[G.y_trip]:
        if P[G.fail] > 0.5:
            raise ValueError("FaultyLaw: the reference passed y_trip")
        Q = Q * float("nan")
    aux[T.z1] = -e
    aux[T.Q_cmd] = Q
    return Q


@pl.register_controller
@dataclass(frozen=True)
class FaultyLaw(pl.Controller):
    kp: float = GAINS.field("kp")
    y_trip: float = GAINS.field("y_trip")
    fail: float = GAINS.field("fail")

    type_name: ClassVar[str] = "FaultyLaw"
    params: ClassVar = GAINS
    law: ClassVar = faulty_law
