"""What every observer shares: the estimate states the controllers read, the injection terms,
the design-model structure most observers integrate, and the registry.

Every observer integrates the design model (5) plus output injections:

.. math::

    \\dot{\\hat x}_1 = \\hat x_2 + v_1,\\quad
    \\dot{\\hat x}_2 = \\theta_1 \\hat x_3 - \\theta_2 \\hat x_2 + v_2 + \\hat\\Delta_1,\\quad
    \\dot{\\hat x}_3 = -\\theta_3 \\hat x_2 - \\theta_4 \\hat x_3 + \\theta_5 Q_L + v_3
    + \\hat\\Delta_2,\\quad
    \\dot{\\hat\\Delta}_1 = r_1,\\quad \\dot{\\hat\\Delta}_2 = r_2

so one derivative function (:func:`observer_deriv`) serves every built-in observer and only the
injections differ (one file each: :mod:`~ehss.observers.esmo`,
:mod:`~ehss.observers.esmo_sign`, :mod:`~ehss.observers.eso`). An observer's compiled
``injections(o)`` gets one :class:`ObserverContext` ``o``: the joint state ``o.X``, the
readings ``o.y`` (:class:`Readings`: y1 = x1 [m], y2 = x2 [m/s], the velocity signal the loop
has, y3 = p_L [Pa]), the parameters ``o.P`` and switches ``o.I``, and writes v1, v2, v3, r1, r2
into ``o.inj`` (:data:`INJ`); it may bring its own ``deriv(o, Q_L, dX)`` and a sampled-mode
``discrete_step(o, Q_L, T)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, NamedTuple

from ehss.core import layout as L
from ehss.core.jit import inline_law
from ehss.core.slots import Block, Component, Registry, Slot, declare
from ehss.core.units import to_si_fields
from ehss.plant.model import accel, pressure_rate

#: The estimates every observer provides (what feed='observer' and use_estimates read).
EST = declare("X", "observer.common", "observer", (
    Slot("x_hat1", "m", "estimate of x_1"),
    Slot("x_hat2", "m/s", "estimate of x_2"),
    Slot("x_hat3", "Pa", "estimate of x_3 = p_L"),
    Slot("Delta_hat1", "m/s^2", "estimate of the mismatched lumped uncertainty Delta_1"),
    Slot("Delta_hat2", "Pa/s", "estimate of the matched lumped uncertainty Delta_2"),
))
#: Output injections (logged).
INJ = declare("O", "observer.common", "observer", (
    Slot("inj1", "m/s", "injection v_1 into x_hat_1-dot", logged=True),
    Slot("inj2", "m/s^2", "injection v_2 into x_hat_2-dot", logged=True),
    Slot("inj3", "Pa/s", "injection v_3 into x_hat_3-dot", logged=True),
    Slot("inj_rate1", "m/s^3", "r_1 = Delta_hat_1-dot", logged=True),
    Slot("inj_rate2", "Pa/s^2", "r_2 = Delta_hat_2-dot", logged=True),
))
COMMON_I = declare("I", "observer.common", "observer", (
    Slot("kind", "", "dispatch code of the observer (0: none)"),
))
E = EST.at
J = INJ.at
D = L.DESIGN_P.at
CIA = COMMON_I.at

REGISTRY = Registry("observer", "injections")


class Readings(NamedTuple):
    """What an observer is given to correct its estimates with."""

    y1: float  #: measured position x_1 [m]
    y2: float  #: velocity signal [m/s] (the true x_2, or differentiated x_1 on a bench)
    y3: float  #: measured load pressure p_L [Pa]


class ObserverContext(NamedTuple):
    """Everything the loop hands an observer's laws (a numba named tuple: free when inlined)."""

    X: Any  #: joint state (the estimates at ``EST``, the observer's own states)
    y: Readings  #: the readings
    P: Any  #: parameters (``P[GAINS.name]``, the design model's ``P[DESIGN_P.at.m_th1]``)
    I: Any  #: switches
    inj: Any  #: output injections (:data:`INJ`): written by ``injections``, read by ``deriv``


@inline_law
def observer_deriv(o, Q_L, dX):
    """Time derivative of the estimates given the injections ``o.inj`` and the load flow Q_L the
    observer believes was applied (the design model (5) with the nominal theta)."""
    X = o.X
    P = o.P
    inj = o.inj
    xh2 = X[E.x_hat2]
    xh3 = X[E.x_hat3]
    dX[E.x_hat1] = xh2 + inj[J.inj1]
    dX[E.x_hat2] = accel(P[D.m_th1], P[D.m_th2], xh2, xh3) + inj[J.inj2] + X[E.Delta_hat1]
    dX[E.x_hat3] = (pressure_rate(P[D.m_th3], P[D.m_th4], xh2, xh3) + P[D.m_th5] * Q_L
                    + inj[J.inj3] + X[E.Delta_hat2])
    dX[E.Delta_hat1] = inj[J.inj_rate1]
    dX[E.Delta_hat2] = inj[J.inj_rate2]


@dataclass(frozen=True)
class Observer(Component):
    """Base of every observer. A subclass declares, as class attributes, ``type_name``,
    ``params`` (its gains in the observer region of P, filled from its dataclass fields of the
    same names), optionally ``switches`` (a Block in I with values from :meth:`switch_values`)
    and ``states`` (extra states beyond the estimates), and the compiled ``injections`` (and
    optionally ``deriv``, ``discrete_step``); :func:`register` gives it its dispatch code."""

    type_name: ClassVar[str] = "none"
    kind: ClassVar[int] = 0
    params: ClassVar[Block | None] = None
    switches: ClassVar[Block | None] = None
    states: ClassVar[Block | None] = None
    injections: ClassVar = None
    deriv: ClassVar = None
    discrete_step: ClassVar = None
    _registry: ClassVar = REGISTRY

    def __post_init__(self):
        to_si_fields(self, {"omega": "rad/s", "omega_p": "rad/s"})
        self._check_component()

    def state_rows(self) -> tuple[int, ...]:
        rows = tuple(EST.offsets)
        if self.states is not None:
            rows += tuple(self.states.offsets)
        return rows

    def pack(self, P, I):
        I[CIA.kind] = self.kind
        if self.params is not None:
            self.params.pack(P, self.gains())
        if self.switches is not None:
            self.switches.pack(I, self.switch_values())


def register(cls):
    """Give observer class ``cls`` its dispatch code and make it known by ``type_name``."""
    return REGISTRY.register(cls)


def registered() -> list:
    """The registered observer classes by dispatch code (index 0: none)."""
    return list(REGISTRY.by_code)
