"""The ESMO with sign functions (8).

Injections: :math:`v_1 = L_1\\,\\mathrm{sign}(\\tilde y_1)`,
:math:`v_2 = L_2\\,\\mathrm{sign}(\\tilde y_2)`, :math:`v_3 = L_3\\,\\mathrm{sign}(\\tilde y_3)`,
:math:`r_1 = L_4 v_2`, :math:`r_2 = L_5 v_3`.

**Sign choice.** (8) prints :math:`-L_i\\,\\mathrm{sign}(\\cdot)` in the state equations, which is
inconsistent with its own error dynamics (9) (that require +) and with (29); with the printed
minus the estimation error is pushed away from zero. We use + (``signs='corrected'``); the
printed signs remain selectable (``signs='paper'``) to show that they diverge. (8) needs the
velocity error :math:`\\tilde x_2`; it is taken from the velocity signal the observer is given
(the true x_2 in the paper's simulation, or differentiated x_1 on a bench).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from ehss.core.jit import inline_law, law
from ehss.core.slots import Slot, declare
from ehss.core.validate import choice
from ehss.observers.base import EST, INJ, Observer, register

GAINS = declare("P", "observer", "ESMOSign", tuple(
    Slot(f"L{i}", u, f"gain L_{i} of (8)", default=d, check="positive")
    for i, (u, d) in enumerate((("m/s", 70.0), ("m/s^2", 5.0e3), ("Pa/s", 9.0e9),
                                ("1/s", 400.0), ("1/s", 200.0)), start=1)
))
SWITCHES = declare("I", "observer", "ESMOSign", (
    Slot("paper_signs", "", "1: the printed -L_i sign(.) of (8)"),
))
G = GAINS.at
SWA = SWITCHES.at
E = EST.at
J = INJ.at


@law
def _sign(v):
    if v > 0.0:
        return 1.0
    if v < 0.0:
        return -1.0
    return 0.0


@inline_law
def esmo_sign_injections(o):
    """Injections of (8) (corrected signs unless paper_signs)."""
    X = o.X
    P = o.P
    inj = o.inj
    e1 = o.y.y1 - X[E.x_hat1]
    e3 = o.y.y3 - X[E.x_hat3]
    e2 = o.y.y2 - X[E.x_hat2]
    s = -1.0 if o.I[SWA.paper_signs] == 1 else 1.0
    inj[J.inj1] = s * P[G.L1] * _sign(e1)
    inj[J.inj2] = s * P[G.L2] * _sign(e2)
    inj[J.inj3] = s * P[G.L3] * _sign(e3)
    inj[J.inj_rate1] = P[G.L4] * P[G.L2] * _sign(e2)
    inj[J.inj_rate2] = P[G.L5] * P[G.L3] * _sign(e3)


@register
@dataclass(frozen=True)
class ESMOSign(Observer):
    """ESMO with sign functions (8), signs corrected to agree with (9) unless
    ``signs='paper'``; needs a velocity signal (the true x_2 or differentiated x_1).

    Parameters
    ----------
    L1, L2, L3, L4, L5 : float
        Gains L_1..L_5 of (8).
    signs : {'corrected', 'paper'}
        'corrected': injections of the sign that agrees with (9); 'paper': the printed
        -L_i sign(.) of (8), which diverges.
    """

    L1: float = GAINS.field("L1")
    L2: float = GAINS.field("L2")
    L3: float = GAINS.field("L3")
    L4: float = GAINS.field("L4")
    L5: float = GAINS.field("L5")
    signs: str = "corrected"

    type_name: ClassVar[str] = "ESMOSign"
    params: ClassVar = GAINS
    switches: ClassVar = SWITCHES
    injections: ClassVar = esmo_sign_injections

    def _validate(self):
        choice("signs", self.signs, ("corrected", "paper"))

    def switch_values(self) -> dict:
        return {"paper_signs": int(self.signs == "paper")}
