"""The built-in linear ESO written again as plug-in observers, against the public API only: one
with the injections alone (the loop integrates the design model (5) plus them), one that also
brings its own derivative and sampled-mode discrete step (tests/test_law_pointer.py runs both
inlined and linked by address, bit for bit)."""

from dataclasses import dataclass
from typing import ClassVar

import ehss.plugins as pl

GAINS = pl.observer_params("ESOPlugin", [
    pl.Slot("omega", "rad/s", "bandwidth of the position chain", default=1000.0,
            check="positive"),
    pl.Slot("omega_p", "rad/s", "bandwidth of the pressure chain", default=2000.0,
            check="positive"),
])
G, E, J, D = GAINS.at, pl.EST, pl.INJ, pl.DESIGN


@pl.law
def eso_plugin_injections(o):
    e1 = o.y.y1 - o.X[E.x_hat1]
    e3 = o.y.y3 - o.X[E.x_hat3]
    w, wp = o.P[G.omega], o.P[G.omega_p]
    o.inj[J.inj1] = 3.0 * w * e1
    o.inj[J.inj2] = 3.0 * w * w * e1
    o.inj[J.inj_rate1] = w * w * w * e1
    o.inj[J.inj3] = 2.0 * wp * e3
    o.inj[J.inj_rate2] = wp * wp * e3


@pl.law
def eso_plugin_deriv(o, Q_L, dX):
    X, P, inj = o.X, o.P, o.inj
    dX[E.x_hat1] = X[E.x_hat2] + inj[J.inj1]
    dX[E.x_hat2] = (P[D.m_th1] * X[E.x_hat3] - P[D.m_th2] * X[E.x_hat2] + inj[J.inj2]
                    + X[E.Delta_hat1])
    dX[E.x_hat3] = (-P[D.m_th3] * X[E.x_hat2] - P[D.m_th4] * X[E.x_hat3] + P[D.m_th5] * Q_L
                    + inj[J.inj3] + X[E.Delta_hat2])
    dX[E.Delta_hat1] = inj[J.inj_rate1]
    dX[E.Delta_hat2] = inj[J.inj_rate2]


@pl.law
def eso_plugin_step(o, Q_L, T):
    """A semi-explicit step: the injections afresh at the start, then x_hat_1, x_hat_2 and
    x_hat_3 by forward Euler, the uncertainties after them (an order that differs from the
    loop's forward Euler, so that the step is seen to run)."""
    eso_plugin_injections(o)
    X, P, inj = o.X, o.P, o.inj
    x1, x2, x3 = X[E.x_hat1], X[E.x_hat2], X[E.x_hat3]
    X[E.x_hat1] = x1 + T * (x2 + inj[J.inj1])
    X[E.x_hat2] = x2 + T * (P[D.m_th1] * x3 - P[D.m_th2] * x2 + inj[J.inj2] + X[E.Delta_hat1])
    X[E.x_hat3] = x3 + T * (-P[D.m_th3] * x2 - P[D.m_th4] * x3 + P[D.m_th5] * Q_L + inj[J.inj3]
                            + X[E.Delta_hat2])
    X[E.Delta_hat1] += T * inj[J.inj_rate1]
    X[E.Delta_hat2] += T * inj[J.inj_rate2]


@pl.register_observer
@dataclass(frozen=True)
class ESOPlugin(pl.Observer):
    omega: float = GAINS.field("omega")
    omega_p: float = GAINS.field("omega_p")
    type_name: ClassVar[str] = "ESOPlugin"
    params: ClassVar = GAINS
    injections: ClassVar = eso_plugin_injections


@pl.register_observer
@dataclass(frozen=True)
class ESOPluginStep(pl.Observer):
    omega: float = GAINS.field("omega")
    omega_p: float = GAINS.field("omega_p")
    type_name: ClassVar[str] = "ESOPluginStep"
    params: ClassVar = GAINS
    injections: ClassVar = eso_plugin_injections
    deriv: ClassVar = eso_plugin_deriv
    discrete_step: ClassVar = eso_plugin_step
