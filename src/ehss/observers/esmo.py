"""The extended sliding mode observer with saturation functions (29), also (57) (which equals
(29) with p_L measured as x_3, so it is the same law), and its discrete-time step for a sampled
target.

Injections (29): :math:`v_{2eq} = L_1 \\tilde y_1/(|\\tilde y_1| + \\delta_1)`,
:math:`v_1 = v_{2eq}`, :math:`v_2 = L_2 v_{2eq}/(|v_{2eq}| + \\delta_2)`,
:math:`v_3 = L_3 \\tilde y_3/(|\\tilde y_3| + \\delta_3)`, :math:`r_1 = L_4 v_2`,
:math:`r_2 = L_5 v_3`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from ehss.core import layout as L
from ehss.core.jit import inline_law, law
from ehss.core.slots import Slot, declare
from ehss.observers.base import EST, INJ, Observer, register
from ehss.plant.model import accel, pressure_rate

GAINS = declare("P", "observer", "ESMO", tuple(
    Slot(f"L{i}", u, f"gain L_{i} of (29)", default=d, check="positive")
    for i, (u, d) in enumerate((("m/s", 70.0), ("m/s^2", 5.0e3), ("Pa/s", 9.0e9),
                                ("1/s", 400.0), ("1/s", 200.0)), start=1)
) + tuple(
    Slot(f"delta{i}", u, f"saturation width delta_{i} of (29)", default=d, check="positive")
    for i, (u, d) in enumerate((("m", 0.01), ("m/s", 0.01), ("Pa", 0.05)), start=1)
))
G = GAINS.at
E = EST.at
J = INJ.at
D = L.DESIGN_P.at


@inline_law
def sat_injections(e1, e3, P, inj):
    """The injections (29) of the output errors e1 = y1 - x_hat1 [m], e3 = y3 - x_hat3 [Pa]."""
    v2eq = P[G.L1] * e1 / (abs(e1) + P[G.delta1])
    v2 = P[G.L2] * v2eq / (abs(v2eq) + P[G.delta2])
    v3 = P[G.L3] * e3 / (abs(e3) + P[G.delta3])
    inj[J.inj1] = v2eq
    inj[J.inj2] = v2
    inj[J.inj3] = v3
    inj[J.inj_rate1] = P[G.L4] * v2
    inj[J.inj_rate2] = P[G.L5] * v3


@inline_law
def esmo_injections(o):
    """(29) on the measured position y1 and load pressure y3."""
    sat_injections(o.y.y1 - o.X[E.x_hat1], o.y.y3 - o.X[E.x_hat3], o.P, o.inj)


@law
def implicit_sat(r, c, d):
    """The e that solves e + c e/(|e| + d) = r (c >= 0, d > 0): the backward-Euler step of a
    saturation injection, unique because the left side is strictly increasing and odd."""
    a = abs(r)
    b = d + c - a
    q = math.sqrt(b * b + 4.0 * a * d)
    e = 2.0 * a * d / (b + q) if b >= 0.0 else 0.5 * (q - b)
    return e if r >= 0.0 else -e


@law
def esmo_discrete_step(o, Q_L, T):
    """One sample of the ESMO (29) at period T for the observer record ``o`` (its readings
    y1, y3), semi-implicit: the design model by one RK4 step
    with the inputs held, the saturation injections by backward (implicit) Euler.

    Why. On a 1 ms target the experimental gains make the injections stiff far beyond T:
    the pressure chain linearises to s^2 + (L_3/delta_3) s + L_5 L_3/delta_3 (about 1.6e7 rad/s
    for L_3 = 30, L_5 = 4e9, delta_3 = 5e-4), so forward Euler turns the injection into a relay
    that pumps energy into x_hat_3, Delta_hat_2 and diverges. Evaluating the injections at the
    end of the step (Acary & Brogliato's implicit discretisation of sliding modes) makes each
    correction a monotone projection of the prediction onto the measurement, stable for any
    gain, and leaves the continuous-time law (29) unchanged as T -> 0. The model part is not
    stepped by forward Euler either: the design model's hydraulic resonance (sqrt(theta_1
    theta_3) ~ 227 rad/s, damping (theta_2 + theta_4)/2 ~ 10 1/s) grows by |1 + j w T| per
    step under forward Euler (about e^25 per second at 1 ms), faster than the weak velocity
    injection (L_2 = 0.8) can correct; RK4 is accurate there (w T ~ 0.23).

    Why this and not an exponential update or sub-steps. Each injection of (29) is a
    saturation L e/(|e| + delta): inside its layer (|e| << delta) a linear chain of rate
    L/delta (L_3/delta_3 = 1.8e11 1/s with the simulation gains), outside a relay of size L.
    An exponential update of the linear part is exact only while the error stays inside the
    layer; backward Euler of the injection is exact for the relay too (the step lands on the
    measurement's side of the layer instead of overshooting it), L-stable in the layer, and
    its error at T_s = dt is first order in the slow dynamics only. Measured over the issue's
    scenario family at T_s = dt = 1 us (tests/test_esmo_discrete.py), the sampled ESMO-OCNCS
    and ESMO-RABC are within 0.53 % in PE and 0.14 % in RMSE of the converged continuous loop
    (Radau) on 0.25 s runs (one RABC corner drifts by 13 % in RMSE over 1 s, where the loop
    has lost the reference: open, kept there as an expected failure). 10 sub-steps per
    sample (``SimSettings.observer_substeps``) move the worst corner from -0.53 % to -0.40 %:
    no need for them at T_s = dt. At the bench's T_s = 1 ms they matter
    (``benchmarks/bench_observer_substeps.py``).

    Steps: prediction x_hat^- = RK4 step of f(x_hat, Q_L) + Delta_hat; position chain
    e_1 + T L_1 s_1(e_1) = y_1 - x_hat_1^- gives e_1^+; pressure chain
    e_3 + T L_3 (1 + T L_5) s_3(e_3) = y_3 - x_hat_3^- gives e_3^+; the injections (29) of
    (e_1^+, e_3^+) (:func:`sat_injections`); then x_hat_1 = y_1 - e_1^+,
    x_hat_2 = x_hat_2^- + T v_2, Delta_hat_1 += T L_4 v_2, Delta_hat_2 += T L_5 v_3,
    x_hat_3 = y_3 - e_3^+ (= x_hat_3^- + T v_3 + T (Delta_hat_2^+ - Delta_hat_2)).

    The Delta_hat_1 rate the law uses. With ``estimate_rate`` the analytic alpha_2-dot of (31)
    contains -Delta_hat_1-dot/theta_1 (alpha_2 holds -Delta_hat_1/theta_1), and (29) gives
    Delta_hat_1-dot = L_4 v_2. This step advances Delta_hat_1 by T L_4 v_2(e_1^+), the implicit
    injection, so the sampled loop (:func:`ehss.simulation.kernel.control_sample`) feeds the
    law at sample k the rate this step applied over the last period,
    (Delta_hat_1[k] - Delta_hat_1[k-1])/T = L_4 v_2(e_1^+[k-1]): the backward difference of the
    very sequence Delta_hat_1[k] the law compensates with, which tends to (29)'s L_4 v_2 as
    T -> 0 (the first sample, with no step behind it, uses (29) at t_0). Not the explicit
    r_1 = L_4 v_2(y_1[k] - x_hat_1[k]): since x_hat_1[k] = y_1[k-1] - e_1^+[k-1], that error is
    e_1^+[k-1] + (y_1[k] - y_1[k-1]), one period of motion the observer's state never responds
    to, amplified by L_4 (L_2/delta_2)(L_1/delta_1) (1.4e12 1/s^3 with the simulation gains: a
    rate error of about 1.4e6 x_2 m/s^3 at T = 1 us, which put sampled ESMO-OCNCS at T = dt =
    1 us 3.5e-4 m away from continuous mode, PE 260 times larger). Not the forward difference
    (Delta_hat_1[k+1] - Delta_hat_1[k])/T either: it needs this step, whose prediction needs the
    law's Q_L, an algebraic loop. Mode 'numeric' differences alpha_2, which contains the same
    backward difference of Delta_hat_1, so both modes now treat Delta_hat_1 alike
    (tests/test_sampled_consistency.py).
    """
    X = o.X
    P = o.P
    inj = o.inj
    y1 = o.y.y1
    y3 = o.y.y3
    th1 = P[D.m_th1]
    th2 = P[D.m_th2]
    th3 = P[D.m_th3]
    th4 = P[D.m_th4]
    xh1 = X[E.x_hat1]
    xh2 = X[E.x_hat2]
    xh3 = X[E.x_hat3]
    dh1 = X[E.Delta_hat1]
    dh2 = X[E.Delta_hat2]
    # prediction: one RK4 step of the design model (5) with Delta_hat and Q_L held
    u3 = P[D.m_th5] * Q_L + dh2
    a1 = xh2
    a2 = accel(th1, th2, xh2, xh3) + dh1
    a3 = pressure_rate(th3, th4, xh2, xh3) + u3
    h = 0.5 * T
    b2 = accel(th1, th2, xh2 + h * a2, xh3 + h * a3) + dh1
    b3 = pressure_rate(th3, th4, xh2 + h * a2, xh3 + h * a3) + u3
    b1 = xh2 + h * a2
    c2 = accel(th1, th2, xh2 + h * b2, xh3 + h * b3) + dh1
    c3 = pressure_rate(th3, th4, xh2 + h * b2, xh3 + h * b3) + u3
    c1 = xh2 + h * b2
    q2 = accel(th1, th2, xh2 + T * c2, xh3 + T * c3) + dh1
    q3 = pressure_rate(th3, th4, xh2 + T * c2, xh3 + T * c3) + u3
    q1 = xh2 + T * c2
    p1 = xh1 + T / 6.0 * (a1 + 2.0 * b1 + 2.0 * c1 + q1)
    p2 = xh2 + T / 6.0 * (a2 + 2.0 * b2 + 2.0 * c2 + q2)
    p3 = xh3 + T / 6.0 * (a3 + 2.0 * b3 + 2.0 * c3 + q3)
    e1 = implicit_sat(y1 - p1, T * P[G.L1], P[G.delta1])
    e3 = implicit_sat(y3 - p3, T * P[G.L3] * (1.0 + T * P[G.L5]), P[G.delta3])
    sat_injections(e1, e3, P, inj)
    X[E.x_hat1] = y1 - e1
    X[E.x_hat2] = p2 + T * inj[J.inj2]
    X[E.x_hat3] = y3 - e3
    X[E.Delta_hat1] = dh1 + T * P[G.L4] * inj[J.inj2]
    X[E.Delta_hat2] = dh2 + T * P[G.L5] * inj[J.inj3]


@register
@dataclass(frozen=True)
class ESMO(Observer):
    """Extended sliding mode observer with saturation functions, (29); also (57)."""

    L1: float = GAINS.field("L1")
    L2: float = GAINS.field("L2")
    L3: float = GAINS.field("L3")
    L4: float = GAINS.field("L4")
    L5: float = GAINS.field("L5")
    delta1: float = GAINS.field("delta1")
    delta2: float = GAINS.field("delta2")
    delta3: float = GAINS.field("delta3")

    type_name: ClassVar[str] = "ESMO"
    params: ClassVar = GAINS
    injections: ClassVar = esmo_injections
    discrete_step: ClassVar = esmo_discrete_step

    @classmethod
    def paper_simulation(cls) -> ESMO:
        """Gains of the ESMO-based OCNCS in the simulation study (Sect. 4 iv)."""
        return cls()

    @classmethod
    def paper_rabc(cls) -> ESMO:
        """Gains of (57) for the ESMO-based RABC (Sect. 4 iii)."""
        return cls(L1=5.0, L2=0.8, L3=30.0, L4=45.0, L5=4e9, delta1=0.001, delta2=0.003,
                   delta3=0.0005)

    paper_experiment = paper_rabc
