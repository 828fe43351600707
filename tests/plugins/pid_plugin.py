"""The built-in PID written again as a plug-in, against the public API only: it must give the
built-in's bits (tests/test_plugins.py) and its speed (benchmarks/bench_plugin.py)."""

from dataclasses import dataclass
from typing import ClassVar

import ehss.plugins as pl

GAINS = pl.controller_params("PIDPlugin", [
    pl.Slot("kp", "m^2/s", "proportional gain", default=0.0188, check="nonnegative"),
    pl.Slot("ki", "m^2/s^2", "integral gain", default=1.0, check="nonnegative"),
    pl.Slot("kd", "m^2", "derivative gain", default=0.0, check="nonnegative"),
    pl.Slot("kff", "-", "velocity feed-forward", default=1.0, check="nonnegative"),
])
STATES = pl.controller_states("PIDPlugin", [pl.Slot("integral", "m s", "integral of e")])
G, S, D, R, T = GAINS.at, STATES.at, pl.DESIGN, pl.REF, pl.TERMS


@pl.law
def pid_plugin(c):
    P, sv, aux = c.P, c.ref, c.aux
    e = sv[R.yd] - c.x.x1
    de = sv[R.dyd] - c.x.x2
    Ap = P[D.m_th3] / P[D.m_th5]
    Q = P[G.kp] * e + P[G.ki] * c.X[S.integral] + P[G.kd] * de + P[G.kff] * Ap * sv[R.dyd]
    c.dX[S.integral] = e
    aux[T.z1] = -e
    aux[T.z2] = -de
    for name_offset in (T.z3, T.alpha1, T.alpha2, T.dalpha1, T.dalpha2, T.barrier):
        aux[name_offset] = 0.0
    aux[T.Q_cmd] = Q
    return Q


@pl.register_controller
@dataclass(frozen=True)
class PIDPlugin(pl.Controller):
    kp: float = GAINS.field("kp")
    ki: float = GAINS.field("ki")
    kd: float = GAINS.field("kd")
    kff: float = GAINS.field("kff")

    type_name: ClassVar[str] = "PIDPlugin"
    params: ClassVar = GAINS
    states: ClassVar = STATES
    law: ClassVar = pid_plugin
