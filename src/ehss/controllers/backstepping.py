"""The three-step backstepping design shared by the BC (Sect. 4 i), the OCNCS (31) and the
ESMO-based RABC (57)-(58), and the virtual-control derivative modes.

Each law (:mod:`~ehss.controllers.bc`, :mod:`~ehss.controllers.ocncs`,
:mod:`~ehss.controllers.rabc`) computes its first step (its Lyapunov function: quadratic or the
barrier (33)) and hands alpha_1 and its derivatives to :func:`backstep`, which forms alpha_2
and Q_L the same way for all three.

Virtual-control derivatives (``I[COMMON_I.derivative]``)
---------------------------------------------------------
``analytic``
    Chain rule on the design model (5) with the available estimates: x1-dot = x2,
    x2-dot = theta_1 x3 - theta_2 x2 + Delta_hat_1 (and, when ``estimate_rate`` is set,
    Delta_hat_1-dot from the observer's own injection (29); in sampled mode the rate its
    discrete step applies, see :func:`ehss.observers.esmo.esmo_discrete_step`). Implementable
    on a bench because everything it uses is measured or estimated.
``numeric``
    Backward differences taken once per control instant and held in between: in continuous
    mode at each major step t_k, alpha_1-dot = (alpha_1(t_k) - alpha_1(t_{k-1}))/dt, alpha_2
    built from it, alpha_2-dot = (alpha_2(t_k) - alpha_2(t_{k-1}))/dt, and the RK4 stages of
    the step use these held values (kernel memory ``M_DA1``, ``M_DA2`` while ``M_HOLD`` is set);
    in sampled mode the same differences over T_s. Both quotients are backward differences of
    the same kind, so the error against the true alpha-dot is O(dt) (tests/test_derivatives.py
    measures it). At the first instant there is nothing to difference against: the analytic
    value is used (``numeric_start='analytic'``, the default), or zero
    (``numeric_start='zero'``); with the analytic start the second instant's alpha_2-dot is
    analytic too (its difference would pair an alpha_2 built from an analytic alpha_1-dot with
    one built from a difference).
``simulink``
    Chained Simulink Derivative blocks: the difference of the virtual control against its
    value at the last control instant, evaluated at every RK4 stage; zero at the first instant.
    In continuous mode the half-step stages' inner quotient is a forward difference over dt/2
    while the stored alpha_2 came from a backward one, and the RK4 average of alpha_2-dot is
    alpha_2-dot + alpha_1-ddot/(3 theta_1): a bias that does not shrink with dt. The paper
    reproduction uses it by default, as a Simulink model of the paper's study would (README,
    "Defaults of the reproduction").
``filter``
    A second-order command filter alpha_c'' = w_f^2 (alpha - alpha_c) - 2 zeta_f w_f alpha_c'
    whose output rate alpha_c' replaces alpha-dot (command-filtered backstepping). The tracking
    errors z_2, z_3 still use the unfiltered alpha_1, alpha_2. Its four states
    (:data:`ehss.controllers.base.FILTER_X`) come first in the state block of every
    backstepping law.

Sign corrections (``signs='corrected'``, the default)
-----------------------------------------------------
The BC of Sect. 4 i is printed as alpha_2 = (k2 z2 + z1 + theta_2 x2 + alpha_1-dot)/theta_1 and
Q_L = (theta_1 z2 + k3 z3 + alpha_2-dot + theta_3 x2 + theta_4 x3)/theta_5. With V = (z1^2 + z2^2 +
z3^2)/2 these signs give z2-dot = +k2 z2 + ... and z3-dot = +k3 z3 + 2 theta_1 z2 + ..., an
unstable loop. The standard backstepping law that makes V-dot = -k1 z1^2 - k2 z2^2 - k3 z3^2 is

    alpha_1 = -k1 z1 + y_d-dot
    alpha_2 = (theta_2 x2 - k2 z2 - z1 + alpha_1-dot) / theta_1
    Q_L     = (theta_3 x2 + theta_4 x3 + alpha_2-dot - k3 z3 - theta_1 z2) / theta_5

i.e. (31) with the barrier replaced by the quadratic function. (58) prints +theta_1 z2 in Q_L; the
cross term theta_1 z2 z3 left by step 2 is cancelled only by -theta_1 z2, so that sign is corrected
too. ``signs='paper'`` reproduces the printed formulas.
"""

from __future__ import annotations

from typing import NamedTuple

from ehss.controllers.base import COMMON_I, COMMON_P, DERIV, FILTER_X, TERMS
from ehss.core import layout as L
from ehss.core.jit import inline_law
from ehss.plant.model import accel

TA = TERMS.at
CPA = COMMON_P.at
CIA = COMMON_I.at

F = FILTER_X.at
D = L.DESIGN_P.at

#: Forms of steps 2 and 3 in :func:`backstep`: (31); Sect. 4 i as printed (alpha_2 and Q_L);
#: (58) as printed (Q_L only).
Q_STANDARD, Q_PAPER_BC, Q_PAPER_RABC = 0, 1, 2


class Theta(NamedTuple):
    """theta_1 ... theta_5 of the design model (5) as a law uses them (the nominal ones, or
    the RABC's adaptive estimates of theta_2 ... theta_4)."""

    th1: float
    th2: float
    th3: float
    th4: float
    th5: float


class FirstStep(NamedTuple):
    """Step 1 of the design, what steps 2 and 3 need from it."""

    alpha1: float  #: virtual control alpha_1 [m/s]
    da1: float  #: its analytic rate alpha_1-dot [m/s^2]
    dda1: float  #: alpha_1-ddot [m/s^3]
    bar: float  #: the z_1 term of step 2 (z_1, or the barrier z_1/(k_b^2 - z_1^2) of (31))
    dbar: float  #: its rate


@inline_law
def design_theta(P):
    """The nominal theta of the design model (5), from P."""
    return Theta(P[D.m_th1], P[D.m_th2], P[D.m_th3], P[D.m_th4], P[D.m_th5])


@inline_law
def virtual_derivative(c, alpha, analytic, xf, prev, held, inv_h, valid):
    """alpha-dot by the selected mode (``c.I[derivative]``) for the loop record ``c``
    (:class:`~ehss.controllers.base.Context`): ``inv_h`` = 1/h, h the time since the last
    control instant; ``prev``: alpha then; ``held``: the value mode 'numeric' took at that
    instant, used while ``c.mem[M_HOLD]`` is set; without a ``valid`` instant mode 'numeric'
    gives the analytic value (``numeric_start='analytic'``) or zero. In mode 'filter' also
    writes the derivative of the filter states X[xf], X[xf + 1] into dX."""
    mode = c.I[CIA.derivative]
    if mode == DERIV.analytic:
        return analytic
    if mode == DERIV.numeric:
        if c.mem[L.M_HOLD] > 0.5:
            return held
        if valid:
            return (alpha - prev) * inv_h
        return analytic if c.I[CIA.numeric_start] == 0 else 0.0
    if mode == DERIV.simulink:
        if valid:
            return (alpha - prev) * inv_h
        return 0.0
    wf = c.P[CPA.filter_omega]
    zf = c.P[CPA.filter_zeta]
    ac = c.X[xf]
    dac = c.X[xf + 1]
    c.dX[xf] = dac
    c.dX[xf + 1] = wf * wf * (alpha - ac) - 2.0 * zf * wf * dac
    return dac


@inline_law
def inverse_step(c):
    """1/h for the numeric derivatives (0 when they are not used). Divisions are the slowest
    arithmetic of the loop, so each divisor is inverted once and multiplied."""
    mode = c.I[CIA.derivative]
    return 1.0 / c.h if (c.valid and (mode == DERIV.numeric or mode == DERIV.simulink)) else 0.0


@inline_law
def first_error(c, th1, th2):
    """z_1, its rate and second derivative on the design model (5) with the estimates:
    (z1, z1-dot, x2-dot, z1-ddot)."""
    x1, x2, x3 = c.x
    z1 = x1 - c.ref[L.SV_YD]
    z1d = x2 - c.ref[L.SV_DYD]
    x2d = accel(th1, th2, x2, x3) + c.est.d1  # design model with the available estimates
    z1dd = x2d - c.ref[L.SV_DDYD]
    return z1, z1d, x2d, z1dd


@inline_law
def quadratic_first_step(k1, z1, z1d, z1dd, sv):
    """Step 1 on V_1 = z_1^2/2: alpha_1 = -k_1 z_1 + y_d-dot and its analytic derivatives;
    the z_1 term of step 2 is z_1 itself."""
    alpha1 = -k1 * z1 + sv[L.SV_DYD]
    da1_an = -k1 * z1d + sv[L.SV_DDYD]
    dda1_an = -k1 * z1dd + sv[L.SV_DDDYD]
    return FirstStep(alpha1, da1_an, dda1_an, z1, z1d)


@inline_law
def backstep(c, th, s1, x2d, k2, k3, dth2, form):
    """Steps 2 and 3 of (31) for the loop record ``c`` given the design model's ``th``
    (:class:`Theta`; ``dth2`` the rate of an adaptive theta_2) and step 1 (``s1``, a
    :class:`FirstStep`; ``x2d`` the design model's x_2-dot): alpha_2 = (theta_2 x2 - k2 z2 +
    alpha_1-dot - bar - Delta_hat_1)/theta_1 and Q_L (``form``: Q_STANDARD, Q_PAPER_BC or
    Q_PAPER_RABC). Writes the common terms to ``c.aux`` (the barrier term is the law's) and
    returns (Q_L, z2, z3)."""
    th1, th2, th3, th4, th5 = th
    x2 = c.x.x2
    x3 = c.x.x3
    d1h, d2h, dd1h = c.est
    alpha1, da1_an, dda1_an, bar, dbar = s1
    mem = c.mem
    valid = c.valid
    inv_h = inverse_step(c)
    inv1 = 1.0 / th1
    da1 = virtual_derivative(c, alpha1, da1_an, F.alpha1_c, mem[L.M_A1], mem[L.M_DA1], inv_h,
                             valid)
    z2 = x2 - alpha1
    if form == Q_PAPER_BC:  # Sect. 4 i as printed
        alpha2 = (k2 * z2 + bar + th2 * x2 + da1) * inv1
        da2_an = (th2 * x2d + k2 * (x2d - da1_an) + dda1_an + dbar) * inv1
    else:
        alpha2 = (th2 * x2 - k2 * z2 + da1 - bar - d1h) * inv1  # (31)
        da2_an = (th2 * x2d + dth2 * x2 - k2 * (x2d - da1_an) + dda1_an - dbar - dd1h) * inv1
    # (the analytic start: the second instant's alpha_2-dot is analytic as well)
    mode = c.I[CIA.derivative]
    start = c.I[CIA.numeric_start] == 0
    valid2 = valid and not (start and mode == DERIV.numeric and mem[L.M_N] < 1.5)
    da2 = virtual_derivative(c, alpha2, da2_an, F.alpha2_c, mem[L.M_A2], mem[L.M_DA2], inv_h,
                             valid2)
    z3 = x3 - alpha2
    if form == Q_PAPER_BC:
        Q = (th1 * z2 + k3 * z3 + da2 + th3 * x2 + th4 * x3) / th5
    elif form == Q_PAPER_RABC:
        Q = (-k3 * z3 + th1 * z2 + th3 * x2 + th4 * x3 - d2h + da2) / th5
    else:
        Q = (th3 * x2 + th4 * x3 - d2h + da2 - k3 * z3 - th1 * z2) / th5  # (31)
    aux = c.aux
    aux[TA.z2] = z2
    aux[TA.z3] = z3
    aux[TA.alpha1] = alpha1
    aux[TA.alpha2] = alpha2
    aux[TA.dalpha1] = da1
    aux[TA.dalpha2] = da2
    aux[TA.Q_cmd] = Q
    return Q, z2, z3
