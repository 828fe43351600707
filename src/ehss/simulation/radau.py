"""The stiff integrator: Radau IIA of order 5 with error control and dense output, compiled
over the kernel's closed-loop right-hand side in mode 'continuous', and over the plant between
the samples in mode 'sampled' (``SimSettings(method='radau')``).

Why. The saturation injections of the ESMO (29) give the observer a boundary layer whose rate
is L_3/delta_3 (1.8e11 1/s with the simulation gains), and the hydraulic plant itself is stiff
(bulk modulus over small chamber volumes). Fixed-step RK4 cannot resolve such a layer at any
practical step, so it chatters numerically and converges only to first order in dt. An
L-stable implicit method steps over the layer: it answers "what does this continuous-time design
do" to the requested tolerance. (The fixed-step RK4 of :mod:`ehss.simulation.kernel` stays the
default: it is what the paper's Simulink ode4 study computes.)

The method (Hairer & Wanner, *Solving Ordinary Differential Equations II*, 2nd ed., Springer
1996, Sect. IV.8, and their Fortran code RADAU5; the iteration and step control follow the
port in scipy's ``scipy/integrate/_ivp/radau.py``):

* the 3-stage Radau IIA collocation method, order 5, stiffly accurate and L-stable; nodes
  c = ((4 - sqrt 6)/10, (4 + sqrt 6)/10, 1);
* the stage equations solved by simplified Newton iterations on the transformed system
  (IV.8.17)-(IV.8.19): T^-1 A^-1 T = diag(gamma, alpha +- i beta) splits the 3n system into one
  real n x n system (gamma/h I - J) and one complex one ((alpha - i beta)/h I - J), which is
  solved here in its real 2n x 2n form; both are LU-factorised with partial pivoting (n <= 24
  here, so the dense factorisation is the whole cost model). Starting values from the previous
  step's collocation polynomial; the iteration stops when the contraction-rate estimate says
  the remaining error is below kappa = max(10 eps/rtol, min(0.03, sqrt rtol)) (IV.8.10);
* the Jacobian J of the closed loop by forward differences of the compiled right-hand side with
  adaptive increments (those of MATLAB's ``numjac`` and scipy's ``num_jac``, not RADAU5's
  fixed sqrt(eps max(1e-5, |y_j|)), which measure the ESMO's thin boundary layer instead of the
  slope Newton's iterates meet: :func:`fd_jacobian`); it is re-evaluated after a step whose
  Newton iteration needed more than two iterations at a rate above 1e-3, or when the
  iteration fails;
* the embedded error estimate (IV.8.19)-(IV.8.20) err = (gamma/h I - J)^-1 (f(y_0) + (e_1 Z_1 +
  e_2 Z_2 + e_3 Z_3)/h), with the extra solve after a rejected step (IV.8.21), in the RMS norm
  of err_i/(atol_i + rtol max(|y_i|, |y_new,i|));
* Gustafsson's predictive step-size controller (IV.8.25): the new step is h times
  safety min(err^-1/4, (h/h_acc) (err_acc^1/4 / err^1/2)), safety = 0.9 (2 k_max + 1)/(2 k_max +
  k), bounded to [0.2, 10]; a step kept when the factor is in [1, 1.2] (no new factorisation);
* dense output by the collocation polynomial u(t_old + x h) = y_old + Q_1 x + Q_2 x^2 + Q_3 x^3
  (IV.8, "continuous output" of RADAU5), which gives the log at ``log_rate`` without changing
  the steps;
* the barrier crossing as an event: g(t) = k_b - |x_1(t) - y_d(t)| is watched at the nodes of
  every step, and a sign change is located on the collocation polynomial by bisection (to a few
  ulps of t), so the run stops (or, in 'record' mode, counts the violation time) at the crossing
  and not at the end of the step that overshot it.

What a run reports (``Result.stats``): ``method``, ``rtol``, ``atol`` (per state or scalar),
``integrated_rows`` (n: the Jacobian is n x n), accepted and rejected steps, Jacobian
evaluations, LU factorisations (each of the real and complex pair counts one), right-hand-side
evaluations and Newton iterations.

The rows integrated (mode 'continuous'): the rows of X the scenario's blocks use,
:meth:`ehss.simulation.scenario.Scenario.live_rows`, the leading rows [0, I[I_LIVE_FRONT])
and, on the two-chamber plant or with a spool, the plant's extra rows [X_PLANT_EXTRA,
I[I_NXA]), gathered into a compact state of n = :func:`live_count` entries (:func:`live_row`,
:func:`live_rhs` scatters it into the full X the loop reads). The unused component capacity
between the two ranges (derivative zero) is not integrated: the Jacobian, the LU factors, the
Newton iteration and the error norm are over the n integrated rows, and the RMS norms divide
by n, so a row that is not integrated does not count (before, the two-chamber runs integrated
all NX = 30 rows and their norms divided by 30, which made a step's error look sqrt(30/n)
smaller). Without the plant's extra rows the compact state is the first I[I_NXA] rows of X
itself, as before.

The pieces, each compiled on its own (the driver :func:`radau_run` calls them once per step):
:func:`start` (f, :func:`initial_step`, the first Jacobian), :func:`attempt_step` (the
starting values, :func:`solve_stages`: the LU factors :func:`factor_pair` and the Newton
iteration :func:`newton`, a fresh Jacobian :func:`fd_jacobian` where it fails; the error
estimate :func:`error_norm`; the step-size control :func:`predicted_factor`),
:func:`accept_step` (the next step's factor, the collocation polynomial), :func:`next_step`
(f, a stale Jacobian renewed, the next trial step), and in continuous mode
:func:`watch_barrier` and :func:`log_grid`. Their scalar state between calls is the vector
``w.q`` (:data:`RQ`).

In mode 'continuous' only pure ODEs can be integrated this way: the derivative mode 'numeric'
and the measured-velocity feed difference the loop against its value at the last major step of
a fixed-step solver, a memory that does not exist between adaptive steps (:func:`refusal`).

Mode 'sampled' (:func:`radau_sampled_run`): the sampled-data loop of
:func:`ehss.simulation.kernel.run_template` with its plant integrated by Radau between the
samples instead of RK4 at dt, everything discrete unchanged: the sensors read at the sample
instants (hit exactly, the same seeded noise sample n), the kernel's
:func:`~ehss.simulation.kernel.control_sample` (the one definition of the controller's and
the observer's sampled step), the command held and switched after the computation delay at
the same grid step as the RK4 loop. The integrator runs the plant alone (:func:`plant_rhs`,
the compact plant state x1..x3 and the plant extras, :func:`plant_row`) and restarts without
its polynomial where the held command jumps; the log, the post-step check and its violation
counts are taken on the RK4 loop's grid of dt from the dense output. Its difference to the
RK4 run is the plant's integration error at dt (the converged rows of the bench study,
:func:`ehss.paper.bench_study.converged_rows`); ``atol`` in the statistics is then per entry
of the compact plant state.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np

from ehss.constraint import at_barrier
from ehss.controllers.base import COMMON_I, COMMON_P
from ehss.core import layout as L
from ehss.core.jit import inline_law, law
from ehss.core.slots import codes
from ehss.plant.dynamics import lumped_uncertainty, plant_deriv_call
from ehss.signals import eval_signals as _eval_signals_call
from ehss.simulation.kernel import (
    WS,
    X_OBS,
    LoopVectors,
    closed_loop_rhs_call,
    control_sample,
    controller_project,
    init_command_filters,
    loop_of,
    sample_sensors,
    workspace,
    write_log,
)
from ehss.simulation.step import check, state_fault

CI = COMMON_I.at
CP = COMMON_P.at

# ----------------------------------------------------------------------------- the tableau
S6 = math.sqrt(6.0)
C1 = (4.0 - S6) / 10.0
C2 = (4.0 + S6) / 10.0
# error estimate weights (Hairer & Wanner IV.8.20; RADAU5's DD1..DD3)
E1 = (-13.0 - 7.0 * S6) / 3.0
E2 = (-13.0 + 7.0 * S6) / 3.0
E3 = -1.0 / 3.0
# eigenvalues of A^-1: gamma (real) and alpha - i beta (the complex pair)
MU_REAL = 3.0 + 3.0 ** (2.0 / 3.0) - 3.0 ** (1.0 / 3.0)
MU_CRE = 3.0 + 0.5 * (3.0 ** (1.0 / 3.0) - 3.0 ** (2.0 / 3.0))
MU_CIM = -0.5 * (3.0 ** (5.0 / 6.0) + 3.0 ** (7.0 / 6.0))
# T and T^-1 of the transformation (RADAU5's T11..T33, TI11..TI33)
T11, T12, T13 = 0.09443876248897524, -0.14125529502095421, 0.03002919410514742
T21, T22, T23 = 0.25021312296533332, 0.20412935229379994, -0.38294211275726192
T31, T32, T33 = 1.0, 1.0, 0.0
TI11, TI12, TI13 = 4.17871859155190428, 0.32768282076106237, 0.52337644549944951
TI21, TI22, TI23 = -4.17871859155190428, -0.32768282076106237, 0.47662355450055044
TI31, TI32, TI33 = 0.50287263494578682, -2.57192694985560522, 0.59603920482822492
# dense output: Q_j = sum_s Z_s P_sj (the collocation polynomial in powers of x = (t - t_old)/h)
P11, P12, P13 = 13.0 / 3.0 + 7.0 * S6 / 3.0, -23.0 / 3.0 - 22.0 * S6 / 3.0, 10.0 / 3.0 + 5.0 * S6
P21, P22, P23 = 13.0 / 3.0 - 7.0 * S6 / 3.0, -23.0 / 3.0 + 22.0 * S6 / 3.0, 10.0 / 3.0 - 5.0 * S6
P31, P32, P33 = 1.0 / 3.0, -8.0 / 3.0, 10.0 / 3.0

NEWTON_MAXITER = 6
MIN_FACTOR = 0.2
MAX_FACTOR = 10.0
EPS = 2.220446049250313e-16
SQRT_EPS = math.sqrt(EPS)
#: The numerical Jacobian's increments (:func:`fd_jacobian`; scipy's ``num_jac`` constants).
JAC_DIFF_REJECT = EPS ** 0.875
JAC_DIFF_SMALL = EPS ** 0.75
JAC_DIFF_BIG = EPS ** 0.25
JAC_MIN_FACTOR = 1e3 * EPS
JAC_FACTOR_INCREASE = 10.0
JAC_FACTOR_DECREASE = 0.1

#: Options vector (``opts``): relative tolerance, first step (0: automatic), largest step,
#: the most steps, and 1 for fixed steps of h0 without error control (convergence tests).
RO = codes("radau_options", ("rtol", "h0", "hmax", "max_steps", "fixed"))
NRO = len(RO)
#: Statistics vector (``rstats``).
RS = codes("radau_stats", ("accepted", "rejected", "jac", "lu", "fev", "newton", "t_stop",
                           "viol_time", "event", "viol_entries"))
NRS = len(RS)
#: Rows of the vector workspace (``V``, each of length 2 NX).
RV = codes("radau_vectors", ("y", "ynew", "f", "z1", "z2", "z3", "w1", "w2", "w3", "f1", "f2",
                             "f3", "xs", "fx", "scale", "err", "ze", "q1", "q2", "q3", "yold",
                             "b1", "b2", "b3", "jf"))
NRV = len(RV)
#: The integrator's scalar state between its pieces (``w.q``, float64; flags as 0/1): the time
#: and the next trial step; the step attempted ([t, tn] of length hh); the last accepted step
#: (t_old, hs: its collocation polynomial in rows q1..q3, yold of V) and its error (h_acc,
#: err_acc: Gustafsson's predictor); the LU factors' step (lu_h) and validity (lu_ok); whether
#: J is fresh at y (cur_jac); whether a polynomial exists (have_poly); the first step (first);
#: the last Newton iteration count and rate; the error norm and the step-size safety factor
#: of the step accepted; its step factor (fac) and whether J is stale (recompute_jac); and the
#: barrier event's state (at_prev, inside, t_in).
RQ = codes("radau_state", ("t", "h", "hh", "tn", "t_old", "hs", "h_acc", "err_acc", "lu_h",
                           "lu_ok", "cur_jac", "have_poly", "first", "niter", "rate", "en",
                           "safety", "fac", "recompute_jac", "at_prev", "inside", "t_in"))
NRQ = len(RQ)
NX2 = 2 * L.NX


#: The loop the integrator integrates: the signal table, the parameter and switch vectors, the
#: kernel workspace (:func:`loop_rhs`) and, for the plant of sampled mode (:func:`plant_rhs`),
#: the held rows ``H`` (:data:`RH`, :func:`hold_arrays`); None in continuous mode, where
#: :func:`rhs` then compiles the closed loop alone (numba prunes the plant's branch by type).
RadauLoop = namedtuple("RadauLoop", ("S", "P", "I", "Wk", "H"), defaults=(None,))
#: The integrator's scratch memory (:func:`work_arrays`): the vectors V (rows :data:`RV`), the
#: Jacobian J, the LU factors of the real (LR) and complex (LC) systems and their pivots, the
#: scalar state q of the step (:data:`RQ`).
RadauWork = namedtuple("RadauWork", ("V", "J", "LR", "LC", "pr", "pc", "q"))
#: What a run is told and reports: the options (:data:`RO`), the absolute tolerance per row
#: of X, the statistics (:data:`RS`).
RadauControl = namedtuple("RadauControl", ("opts", "atol", "rs"))


def work_arrays() -> RadauWork:
    """The integrator's scratch memory (it never allocates); the rows of V are 2 NX long (the
    complex system's right-hand side in its real form)."""
    return RadauWork(np.zeros((NRV, NX2)), np.zeros((L.NX, L.NX)), np.zeros((L.NX, L.NX)),
                     np.zeros((NX2, NX2)), np.zeros(L.NX, dtype=np.int64),
                     np.zeros(NX2, dtype=np.int64), np.zeros(NRQ))


#: Rows of the held arrays ``H`` of sampled mode (:func:`plant_rhs`): the held command
#: (cmd[0] = Q_L [m^3/s], cmd[1] = u [V]), the joint state the plant is evaluated in (its
#: observer and controller rows as the last sample left them), its derivative (scratch).
RH = codes("radau_hold", ("cmd", "x", "dx"))
NRH = len(RH)


def hold_arrays() -> np.ndarray:
    """The held rows of sampled mode (:data:`RH`, NX wide)."""
    return np.zeros((NRH, L.NX))


# ----------------------------------------------------------------------------- linear algebra
@law
def lu_factor(A, piv, n):
    """In-place LU factorisation with partial pivoting of A[:n, :n] (rows swapped whole, as
    LAPACK's getrf); False when a pivot is zero."""
    for k in range(n):
        p = k
        amax = abs(A[k, k])
        for i in range(k + 1, n):
            if abs(A[i, k]) > amax:
                amax = abs(A[i, k])
                p = i
        piv[k] = p
        if amax == 0.0 or not math.isfinite(amax):
            return False
        if p != k:
            for j in range(n):
                tmp = A[k, j]
                A[k, j] = A[p, j]
                A[p, j] = tmp
        inv = 1.0 / A[k, k]
        for i in range(k + 1, n):
            a = A[i, k] * inv
            A[i, k] = a
            if a != 0.0:
                for j in range(k + 1, n):
                    A[i, j] -= a * A[k, j]
    return True


@law
def lu_solve(A, piv, b, n):
    """Solve (LU) x = b in place for the factors of :func:`lu_factor`."""
    for k in range(n):
        p = piv[k]
        if p != k:
            tmp = b[k]
            b[k] = b[p]
            b[p] = tmp
    for i in range(n):
        s = b[i]
        for j in range(i):
            s -= A[i, j] * b[j]
        b[i] = s
    for i in range(n - 1, -1, -1):
        s = b[i]
        for j in range(i + 1, n):
            s -= A[i, j] * b[j]
        b[i] = s / A[i, i]


@law
def factor_pair(J, LR, LC, pr, pc, h, n):
    """LU of gamma/h I - J (real) and of the real form of (alpha - i beta)/h I - J."""
    mr = MU_REAL / h
    ar = MU_CRE / h
    ai = MU_CIM / h
    for i in range(n):
        for j in range(n):
            LR[i, j] = -J[i, j]
            LC[i, j] = -J[i, j]
            LC[n + i, n + j] = -J[i, j]
            LC[i, n + j] = 0.0
            LC[n + i, j] = 0.0
        LR[i, i] += mr
        LC[i, i] += ar
        LC[n + i, n + i] += ar
        LC[i, n + i] = -ai
        LC[n + i, i] = ai
    return lu_factor(LR, pr, n) and lu_factor(LC, pc, 2 * n)


# ----------------------------------------------------------------------------- the loop's RHS
@law
def loop_rhs(t, Xs, lp, dX):
    """The closed loop ``lp`` (a :data:`RadauLoop`) at (t, Xs) into dX: the signals at t (into
    Wk[WS.sv0]), then the kernel's :func:`~ehss.simulation.kernel.closed_loop_rhs_call` (the
    one definition of the loop)."""
    Wk = lp.Wk
    sv = Wk[WS.sv0]
    _eval_signals_call(lp.S, t, sv, Wk[WS.tmp])
    closed_loop_rhs_call(t, Xs, sv, dX, loop_of(lp.P, lp.I, Wk))


@inline_law
def live_count(nxa, front):
    """How many rows of X the closed loop integrates (the integrator's n): [0, ``front``)
    (I[I_LIVE_FRONT]) and the plant's extra rows [X_PLANT_EXTRA, ``nxa``) (I[I_NXA]) when it
    has them."""
    return front + (nxa - L.X_PLANT_EXTRA if nxa > L.X_PLANT_EXTRA else 0)


@inline_law
def live_row(i, front):
    """The row of X of entry i of the integrated state (:func:`live_count`): row i in the
    leading rows, then the plant's extra rows (the identity when it has none)."""
    return i if i < front else L.X_PLANT_EXTRA + i - front


@law
def gather_live(X, y, n, front):
    """y[i] = X[live_row(i)] for the n integrated rows."""
    for i in range(n):
        y[i] = X[live_row(i, front)]


@law
def scatter_live(y, X, n, front):
    """X[live_row(i)] = y[i] for the n integrated rows (the other rows of X as they are)."""
    for i in range(n):
        X[live_row(i, front)] = y[i]


@law
def live_rhs(t, ys, lp, dy):
    """The closed loop over the rows it integrates (continuous mode): where they are the
    leading rows of X (I[I_NXA] <= I[I_LIVE_FRONT]), :func:`loop_rhs` at ys itself, as the
    rows of X; else ys is compact (:func:`live_row`): scattered into the full state Wk[WS.xt]
    (whose other rows, the unused component capacity, hold their values from the start of the
    run), :func:`loop_rhs` there into Wk[WS.k4], and the integrated rows of it into dy."""
    I = lp.I  # noqa: E741
    front = I[L.I_LIVE_FRONT]
    nxa = I[L.I_NXA]
    if nxa <= front:
        loop_rhs(t, ys, lp, dy)
        return
    Wk = lp.Wk
    Xf = Wk[WS.xt]
    dXf = Wk[WS.k4]
    n = live_count(nxa, front)
    scatter_live(ys, Xf, n, front)
    loop_rhs(t, Xf, lp, dXf)
    gather_live(dXf, dy, n, front)


@law
def rms(v, scale, n):
    s = 0.0
    for i in range(n):
        q = v[i] / scale[i]
        s += q * q
    return math.sqrt(s / n)


@law
def _column_peak(fx, f, n):
    """(largest |fx_i - f_i|, max(|f_k|, |fx_k|) at its first index k): a difference column's
    size and the size of the values it was taken between."""
    k = 0
    big = -1.0
    for i in range(n):
        d = abs(fx[i] - f[i])
        if d > big:
            big = d
            k = i
    return big, max(abs(f[k]), abs(fx[k]))


@law
def fd_jacobian(t, y, f, lp, w, n, ctl):
    """J = df/dy by forward differences with adaptive increments (Salane's scheme as in MATLAB's
    ``numjac`` and scipy's ``num_jac``, which scipy's Radau uses) of the loop ``lp`` at (t, y)
    with f = f(t, y), into w.J (scratch rows xs, fx of w.V): column j steps y_j by
    factor_j max(atol_j, |y_j|) in the direction of f_j; a column whose largest difference is
    roundoff (below eps^(7/8) of the values) is tried again with a ten times larger factor and
    kept if that is better; then the factor grows tenfold where the difference was below
    eps^(3/4) of the values, shrinks tenfold where it was above eps^(1/4), and stays at least
    1000 eps. The factors (w.V[RV.jf], sqrt(eps) at the start of a run) carry over from one
    Jacobian to the next; ``ctl`` gives atol and counts the evaluations.

    Why not RADAU5's fixed increments sqrt(eps max(1e-5, |y_j|)): the ESMO's saturation
    injection has a boundary layer of delta_3 = 5e-4 Pa (ESMO-RABC gains) on pressures of
    1e6 Pa, and those increments (1.5e-5 Pa there) measure the layer's slope, 1e14 1/s^2 in
    the Delta_hat_2 row, which the Newton iterates, moving across the layer, do not see: the
    ESMO-RABC's converged run took 121,000 steps and 383,000 Newton failures with a fresh
    Jacobian (4.5 s). Scipy's Radau on the same compiled loop with the same increments took
    152,000 steps; with its adaptive ones 1,600 (first 0.01 s)."""
    J = w.J
    xs = w.V[RV.xs]
    fx = w.V[RV.fx]
    factor = w.V[RV.jf]
    atol = ctl.atol
    rs = ctl.rs
    for i in range(L.NX):
        xs[i] = y[i]
    for j in range(n):
        yj = y[j]
        ys = max(atol[j], abs(yj))
        if f[j] < 0.0:  # step the way the solution moves
            ys = -ys
        hj = (yj + factor[j] * ys) - yj
        while hj == 0.0:
            factor[j] *= JAC_FACTOR_INCREASE
            hj = (yj + factor[j] * ys) - yj
        xs[j] = yj + hj
        rhs(t, xs, lp, fx)
        rs[RS.fev] += 1.0
        big, size = _column_peak(fx, f, n)
        for i in range(n):
            J[i, j] = fx[i] - f[i]
        if big < JAC_DIFF_REJECT * size:  # roundoff: try a larger increment
            fac = JAC_FACTOR_INCREASE * factor[j]
            hn = (yj + fac * ys) - yj
            xs[j] = yj + hn
            rhs(t, xs, lp, fx)
            rs[RS.fev] += 1.0
            big2, size2 = _column_peak(fx, f, n)
            if big * size2 < big2 * size:
                factor[j] = fac
                hj = hn
                big = big2
                size = size2
                for i in range(n):
                    J[i, j] = fx[i] - f[i]
        xs[j] = yj
        inv = 1.0 / hj
        for i in range(n):
            J[i, j] *= inv
        if big < JAC_DIFF_SMALL * size:
            factor[j] *= JAC_FACTOR_INCREASE
        if big > JAC_DIFF_BIG * size:
            factor[j] *= JAC_FACTOR_DECREASE
        factor[j] = max(factor[j], JAC_MIN_FACTOR)
    rs[RS.jac] += 1.0


@law
def dense_at(V, t, t_old, hs, n, out):
    """The last accepted step's collocation polynomial at t (rows >= n are left as they are)."""
    x = (t - t_old) / hs
    q1 = V[RV.q1]
    q2 = V[RV.q2]
    q3 = V[RV.q3]
    yo = V[RV.yold]
    for i in range(n):
        out[i] = yo[i] + x * (q1[i] + x * (q2[i] + x * q3[i]))


@law
def starting_values(V, t, hh, tn, t_old, hs, n):
    """Newton's starting values (rows z1..z3 of V) for the step [t, tn] of length hh: the last
    accepted step's collocation polynomial, extrapolated to the three nodes, minus y (V[RV.y])."""
    y = V[RV.y]
    z1 = V[RV.z1]
    z2 = V[RV.z2]
    z3 = V[RV.z3]
    dense_at(V, t + C1 * hh, t_old, hs, n, z1)
    dense_at(V, t + C2 * hh, t_old, hs, n, z2)
    dense_at(V, tn, t_old, hs, n, z3)
    for i in range(n):
        z1[i] -= y[i]
        z2[i] -= y[i]
        z3[i] -= y[i]


@law
def newton(t, h, lp, w, n, tol, rs):
    """Simplified Newton iterations on the transformed collocation system (IV.8.17) of the loop
    ``lp`` with the factors of ``w``: returns (converged, iterations, rate). Z (rows z1..z3 of
    w.V) holds the starting values on entry and the solution on exit."""
    V = w.V
    LR = w.LR
    LC = w.LC
    pr = w.pr
    pc = w.pc
    y = V[RV.y]
    z1 = V[RV.z1]
    z2 = V[RV.z2]
    z3 = V[RV.z3]
    w1 = V[RV.w1]
    w2 = V[RV.w2]
    w3 = V[RV.w3]
    f1 = V[RV.f1]
    f2 = V[RV.f2]
    f3 = V[RV.f3]
    xs = V[RV.xs]
    scale = V[RV.scale]
    b1 = V[RV.b1]
    b2 = V[RV.b2]
    b3 = V[RV.b3]
    mr = MU_REAL / h
    ar = MU_CRE / h
    ai = MU_CIM / h
    for i in range(n):
        w1[i] = TI11 * z1[i] + TI12 * z2[i] + TI13 * z3[i]
        w2[i] = TI21 * z1[i] + TI22 * z2[i] + TI23 * z3[i]
        w3[i] = TI31 * z1[i] + TI32 * z2[i] + TI33 * z3[i]
    for i in range(L.NX):
        xs[i] = y[i]
    old = -1.0
    rate = -1.0
    converged = False
    k = 0
    for k in range(NEWTON_MAXITER):
        for i in range(n):
            xs[i] = y[i] + z1[i]
        rhs(t + C1 * h, xs, lp, f1)
        for i in range(n):
            xs[i] = y[i] + z2[i]
        rhs(t + C2 * h, xs, lp, f2)
        for i in range(n):
            xs[i] = y[i] + z3[i]
        rhs(t + h, xs, lp, f3)
        rs[RS.fev] += 3.0
        rs[RS.newton] += 1.0
        finite = True
        for i in range(n):
            if not (math.isfinite(f1[i]) and math.isfinite(f2[i]) and math.isfinite(f3[i])):
                finite = False
        if not finite:
            break
        for i in range(n):
            b1[i] = TI11 * f1[i] + TI12 * f2[i] + TI13 * f3[i] - mr * w1[i]
            b2[i] = TI21 * f1[i] + TI22 * f2[i] + TI23 * f3[i] - (ar * w2[i] - ai * w3[i])
            b3[i] = TI31 * f1[i] + TI32 * f2[i] + TI33 * f3[i] - (ar * w3[i] + ai * w2[i])
        lu_solve(LR, pr, b1, n)
        for i in range(n):  # the complex system in its real form: [Re; Im] in one 2n vector
            b2[n + i] = b3[i]
        lu_solve(LC, pc, b2, 2 * n)
        s = 0.0
        for i in range(n):
            q = b1[i] / scale[i]
            s += q * q
            q = b2[i] / scale[i]
            s += q * q
            q = b2[n + i] / scale[i]
            s += q * q
        dn = math.sqrt(s / (3 * n))
        if not math.isfinite(dn):
            break
        if old > 0.0:
            rate = dn / old
        if rate >= 0.0 and (rate >= 1.0 or rate ** (NEWTON_MAXITER - k) / (1.0 - rate) * dn
                            > tol):
            break
        for i in range(n):
            w1[i] += b1[i]
            w2[i] += b2[i]
            w3[i] += b2[n + i]
            z1[i] = T11 * w1[i] + T12 * w2[i] + T13 * w3[i]
            z2[i] = T21 * w1[i] + T22 * w2[i] + T23 * w3[i]
            z3[i] = T31 * w1[i] + T32 * w2[i] + T33 * w3[i]
        if dn == 0.0 or (rate >= 0.0 and rate / (1.0 - rate) * dn < tol):
            converged = True
            break
        old = dn
    return converged, k + 1, rate


@law
def barrier_z1(t, X, S, Wk):
    """|z_1| = |x_1 - y_d(t)| (the signals at t into Wk[WS.svh])."""
    sv = Wk[WS.svh]
    _eval_signals_call(S, t, sv, Wk[WS.tmp])
    return abs(X[L.X_X1] - sv[L.SV_YD])


@law
def locate_crossing(a, b, at_a, lp, V, t_old, hs, n):
    """The time in [a, b] where the state changes between below the barrier and at it
    (:func:`ehss.constraint.at_barrier`; at_a: its value at a, b on the other side), on the
    step's collocation polynomial, by bisection to a few ulps of t."""
    xs = V[RV.xs]
    for i in range(L.NX):
        xs[i] = V[RV.y][i]
    for _ in range(200):
        if b - a <= 4.0 * EPS * max(abs(a), abs(b)) + 1e-300:
            break
        m = 0.5 * (a + b)
        dense_at(V, m, t_old, hs, n, xs)
        if at_barrier(barrier_z1(m, xs, lp.S, lp.Wk), lp.P[CP.count_bound]) == at_a:
            a = m
        else:
            b = m
    return b


@law
def log_row(row, t, Xl, lp, fx):
    """One log row at (t, Xl): the loop evaluated there (its derivative into fx), then the
    kernel's write_log."""
    loop_rhs(t, Xl, lp, fx)
    Wk = lp.Wk
    io = Wk[WS.io]
    d1, d2 = lumped_uncertainty(Xl, fx, io[L.IO_Q_APPLIED], lp.P)
    write_log(row, t, Xl, LoopVectors(Wk[WS.sv0], Wk[WS.mem], Wk[WS.aux], Wk[WS.inj], io),
              d1, d2, lp.P, lp.I)




# ----------------------------------------------------------------------------- one step
@inline_law
def initial_step(t, t_end, lp, w, n, ctl):
    """The first trial step from (t, y) with f = f(t, y) in V: opts[h0] when given, else the
    estimate of Hairer, Norsett & Wanner I, Sect. II.4 (scipy's ``select_initial_step``, order
    3), at most hmax and t_end - t."""
    V = w.V
    y = V[RV.y]
    f = V[RV.f]
    xs = V[RV.xs]
    fx = V[RV.fx]
    err = V[RV.err]
    scale = V[RV.scale]
    opts = ctl.opts
    atol = ctl.atol
    rtol = opts[RO.rtol]
    for i in range(n):
        scale[i] = atol[i] + rtol * abs(y[i])
    if opts[RO.h0] > 0.0:
        h = opts[RO.h0]
    else:
        d0 = rms(y, scale, n)
        d1 = rms(f, scale, n)
        h0 = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
        h0 = min(h0, t_end - t)
        for i in range(L.NX):
            xs[i] = y[i]
        for i in range(n):
            xs[i] = y[i] + h0 * f[i]
        rhs(t + h0, xs, lp, fx)
        ctl.rs[RS.fev] += 1.0
        for i in range(n):
            err[i] = fx[i] - f[i]
        d2 = rms(err, scale, n) / h0
        if d1 <= 1e-15 and d2 <= 1e-15:
            h1 = max(1e-6, h0 * 1e-3)
        else:
            h1 = (0.01 / max(d1, d2)) ** 0.25
        h = min(100.0 * h0, h1)
    return min(h, opts[RO.hmax], t_end - t)


@inline_law
def start(t, t_end, lp, w, n, ctl):
    """Start the integrator at (t, y = V[RV.y]): f, the first trial step, a fresh Jacobian,
    no LU factors and no polynomial yet (the state ``w.q``)."""
    q = w.q
    rhs(t, w.V[RV.y], lp, w.V[RV.f])
    ctl.rs[RS.fev] += 1.0
    for i in range(NRQ):
        q[i] = 0.0
    q[RQ.t] = t
    q[RQ.t_old] = t
    q[RQ.hs] = 1.0
    q[RQ.h_acc] = -1.0
    q[RQ.err_acc] = -1.0
    q[RQ.first] = 1.0
    q[RQ.rate] = -1.0
    q[RQ.h] = initial_step(t, t_end, lp, w, n, ctl)
    fd_jacobian(t, w.V[RV.y], w.V[RV.f], lp, w, n, ctl)
    q[RQ.cur_jac] = 1.0


@inline_law
def solve_stages(t, hh, tn, lp, w, n, ctl, tol):
    """The stage equations of the step [t, tn] (hh = tn - t) from the starting values in
    rows z1..z3 of V: LU factors for hh (kept while hh and J are unchanged), then
    :func:`newton`; where it fails on a Jacobian that is not fresh, a fresh one and again.
    Returns whether the iteration converged (its count and rate into w.q)."""
    q = w.q
    V = w.V
    rs = ctl.rs
    converged = False
    while True:
        if q[RQ.lu_ok] == 0.0 or q[RQ.lu_h] != hh:
            q[RQ.lu_ok] = 1.0 if factor_pair(w.J, w.LR, w.LC, w.pr, w.pc, hh, n) else 0.0
            q[RQ.lu_h] = hh
            rs[RS.lu] += 1.0
        if q[RQ.lu_ok] != 0.0:
            converged, niter, rate = newton(t, hh, lp, w, n, tol, rs)
            q[RQ.niter] = niter
            q[RQ.rate] = rate
        if converged or q[RQ.cur_jac] != 0.0:
            return converged
        fd_jacobian(t, V[RV.y], V[RV.f], lp, w, n, ctl)
        q[RQ.cur_jac] = 1.0
        q[RQ.lu_ok] = 0.0
        if q[RQ.have_poly] != 0.0:  # fresh starting values for the new iteration
            starting_values(V, t, hh, tn, q[RQ.t_old], q[RQ.hs], n)


@inline_law
def error_norm(t, hh, rejected, lp, w, n, ctl):
    """The embedded error estimate of the solved step (IV.8.19)-(IV.8.20) in the RMS norm of
    err_i/(atol_i + rtol max(|y_i|, |ynew_i|)) over the n integrated rows (the mean over n:
    rows that are not integrated do not count, module docstring), with the extra solve
    (IV.8.21) after a rejected step or on the first step when it is at least 1; 1e10 where it
    is not finite."""
    V = w.V
    y = V[RV.y]
    ynew = V[RV.ynew]
    f = V[RV.f]
    z1 = V[RV.z1]
    z2 = V[RV.z2]
    z3 = V[RV.z3]
    ze = V[RV.ze]
    err = V[RV.err]
    scale = V[RV.scale]
    xs = V[RV.xs]
    fx = V[RV.fx]
    atol = ctl.atol
    rtol = ctl.opts[RO.rtol]
    inv = 1.0 / hh
    for i in range(n):
        ze[i] = (E1 * z1[i] + E2 * z2[i] + E3 * z3[i]) * inv
        err[i] = f[i] + ze[i]
    lu_solve(w.LR, w.pr, err, n)
    for i in range(n):
        scale[i] = atol[i] + rtol * max(abs(y[i]), abs(ynew[i]))
    en = rms(err, scale, n)
    if (rejected or w.q[RQ.first] != 0.0) and en >= 1.0:  # (IV.8.21)
        for i in range(L.NX):
            xs[i] = y[i]
        for i in range(n):
            xs[i] = y[i] + err[i]
        rhs(t, xs, lp, fx)
        ctl.rs[RS.fev] += 1.0
        for i in range(n):
            err[i] = fx[i] + ze[i]
        lu_solve(w.LR, w.pr, err, n)
        en = rms(err, scale, n)
    if not math.isfinite(en):
        en = 1e10
    return en


@inline_law
def predicted_factor(e, hh, h_acc, err_acc):
    """Gustafsson's predictive step factor (IV.8.25) before the safety factor and bounds:
    min(e^-1/4, (hh/h_acc) err_acc^1/4 / e^1/2), the second term only after an accepted step
    (h_acc > 0)."""
    fac = e ** -0.25
    if h_acc > 0.0:
        fac = min(fac, hh / h_acc * err_acc ** 0.25 / math.sqrt(e))
    return fac


@inline_law
def attempt_step(t_end, lp, w, n, ctl, tol):
    """Try steps from (q[t], y) of the trial length q[h] (the last one cut to end on t_end)
    until one is accepted: starting values, :func:`solve_stages`, :func:`error_norm`; a
    failed iteration halves the step, an error above 1 shrinks it by the controller. Leaves
    the accepted step in ynew and w.q (hh, tn, en, safety); returns ST_OK, or ST_STEPSIZE
    when the step falls below 10 eps |t| (or a fixed step fails)."""
    q = w.q
    V = w.V
    y = V[RV.y]
    ynew = V[RV.ynew]
    z1 = V[RV.z1]
    z2 = V[RV.z2]
    z3 = V[RV.z3]
    scale = V[RV.scale]
    atol = ctl.atol
    rs = ctl.rs
    rtol = ctl.opts[RO.rtol]
    fixed = ctl.opts[RO.fixed] != 0.0
    t = q[RQ.t]
    h = q[RQ.h]
    min_step = 10.0 * EPS * max(abs(t), abs(t_end))
    rejected = False
    safety = 0.9
    en = 0.0
    while True:
        if h < min_step:
            return L.ST_STEPSIZE
        tn = t + h
        if tn >= t_end or (t_end - tn) < min_step:
            tn = t_end
        hh = tn - t
        # starting values: the last step's collocation polynomial, extrapolated
        if q[RQ.have_poly] != 0.0:
            starting_values(V, t, hh, tn, q[RQ.t_old], q[RQ.hs], n)
        else:
            for i in range(n):
                z1[i] = 0.0
                z2[i] = 0.0
                z3[i] = 0.0
        for i in range(n):
            scale[i] = atol[i] + rtol * abs(y[i])
        if not solve_stages(t, hh, tn, lp, w, n, ctl, tol):
            if fixed:
                return L.ST_STEPSIZE
            h = 0.5 * hh
            q[RQ.lu_ok] = 0.0
            rs[RS.rejected] += 1.0
            rejected = True
            continue
        for i in range(n):
            ynew[i] = y[i] + z3[i]
        if fixed:
            en = 0.0
            break
        en = error_norm(t, hh, rejected, lp, w, n, ctl)
        safety = 0.9 * (2 * NEWTON_MAXITER + 1) / (2 * NEWTON_MAXITER + q[RQ.niter])
        if en > 1.0:
            if q[RQ.first] != 0.0:
                h = 0.1 * hh
            else:
                h = hh * max(MIN_FACTOR,
                             safety * predicted_factor(en, hh, q[RQ.h_acc], q[RQ.err_acc]))
            q[RQ.lu_ok] = 0.0
            rejected = True
            rs[RS.rejected] += 1.0
        else:
            break
    q[RQ.hh] = hh
    q[RQ.tn] = tn
    q[RQ.en] = en
    q[RQ.safety] = safety
    return L.ST_OK


@law
def accept_step(w, n, fixed, rs):
    """Take the step :func:`attempt_step` left: the next step's factor (Gustafsson's
    controller, bounded to [0.2, 10], 1 when in [1, 1.2] and J stays), the step's collocation
    polynomial (Q_j = sum_s Z_s P_sj into rows q1..q3, y_old), y = ynew, t = tn."""
    q = w.q
    V = w.V
    y = V[RV.y]
    ynew = V[RV.ynew]
    z1 = V[RV.z1]
    z2 = V[RV.z2]
    z3 = V[RV.z3]
    yold = V[RV.yold]
    rs[RS.accepted] += 1.0
    q[RQ.first] = 0.0
    recompute_jac = q[RQ.niter] > 2 and q[RQ.rate] > 1e-3
    hh = q[RQ.hh]
    en = q[RQ.en]
    if fixed:
        fac = 1.0
    else:
        ev = max(en, 1e-10)
        fac = predicted_factor(ev, hh, q[RQ.h_acc], q[RQ.err_acc])
        fac = min(MAX_FACTOR, max(MIN_FACTOR, q[RQ.safety] * fac))
        q[RQ.h_acc] = hh
        q[RQ.err_acc] = max(1e-2, en)
        if not recompute_jac and 1.0 <= fac <= 1.2:
            fac = 1.0
    q[RQ.fac] = fac
    q[RQ.recompute_jac] = 1.0 if recompute_jac else 0.0
    q1 = V[RV.q1]
    q2 = V[RV.q2]
    q3 = V[RV.q3]
    for i in range(n):
        q1[i] = P11 * z1[i] + P21 * z2[i] + P31 * z3[i]
        q2[i] = P12 * z1[i] + P22 * z2[i] + P32 * z3[i]
        q3[i] = P13 * z1[i] + P23 * z2[i] + P33 * z3[i]
        yold[i] = y[i]
    q[RQ.have_poly] = 1.0
    q[RQ.t_old] = q[RQ.t]
    q[RQ.hs] = hh
    for i in range(n):
        y[i] = ynew[i]
    q[RQ.t] = q[RQ.tn]


@inline_law
def next_step(lp, w, n, ctl):
    """Before the step after an accepted one: f at (t, y), a fresh Jacobian where the last
    iteration was slow (more than two iterations at a rate above 1e-3), the next trial step
    (hh fac, at most hmax; h0 for fixed steps)."""
    q = w.q
    V = w.V
    t = q[RQ.t]
    rhs(t, V[RV.y], lp, V[RV.f])
    ctl.rs[RS.fev] += 1.0
    recompute = q[RQ.recompute_jac] != 0.0
    if recompute:
        fd_jacobian(t, V[RV.y], V[RV.f], lp, w, n, ctl)
        q[RQ.cur_jac] = 1.0
    else:
        q[RQ.cur_jac] = 0.0
    if ctl.opts[RO.fixed] != 0.0:
        q[RQ.h] = ctl.opts[RO.h0]
        return
    if recompute:
        q[RQ.lu_ok] = 0.0
    q[RQ.h] = min(q[RQ.hh] * q[RQ.fac], ctl.opts[RO.hmax])


# ----------------------------------------------------------------------------- continuous mode
@law
def watch_barrier(lp, w, n, stats, rs, stop_at_barrier):
    """The barrier as an event over the step just accepted: g = k_b - |x_1 - y_d| at its
    interior nodes and its end, a sign change located on the collocation polynomial
    (:func:`locate_crossing`); counts entries, violation time, the first violation and the
    largest |z_1|. Returns (status, t_cut): ST_BARRIER and the crossing where the run ends on
    it ('raise' mode), else ST_OK and the step's end."""
    q = w.q
    V = w.V
    y = V[RV.y]
    xs = V[RV.xs]
    P = lp.P
    t_old = q[RQ.t_old]
    hs = q[RQ.hs]
    t_cut = q[RQ.t]
    at_prev = q[RQ.at_prev] != 0.0
    inside = q[RQ.inside] != 0.0
    status = L.ST_OK
    ta = t_old
    for s in range(3):
        tb = t_old + (C1 if s == 0 else (C2 if s == 1 else 1.0)) * hs
        if s < 2:
            dense_at(V, tb, t_old, hs, n, xs)
            zb = barrier_z1(tb, xs, lp.S, lp.Wk)
        else:
            zb = barrier_z1(tb, y, lp.S, lp.Wk)
        at_b = at_barrier(zb, P[CP.count_bound])
        if at_b != at_prev:
            tc = locate_crossing(ta, tb, at_prev, lp, V, t_old, hs, n)
            if not at_prev:  # entering |z1| >= k_b
                inside = True
                q[RQ.t_in] = tc
                rs[RS.viol_entries] += 1.0
                if stats[L.S_FIRSTVIOL] < 0.0:
                    stats[L.S_FIRSTVIOL] = tc
                    rs[RS.event] = tc
                if stop_at_barrier:  # the run ends on the crossing: |z1| = k_b
                    t_cut = tc
                    status = L.ST_BARRIER
                    if P[CP.count_bound] > stats[L.S_MAXZ1]:
                        stats[L.S_MAXZ1] = P[CP.count_bound]
                    at_prev = at_b
                    break
            else:
                inside = False
                rs[RS.viol_time] += tc - q[RQ.t_in]
        if zb > stats[L.S_MAXZ1]:  # (after the stop: not past the crossing)
            stats[L.S_MAXZ1] = zb
        at_prev = at_b
        ta = tb
    if inside:
        stats[L.S_NVIOL] += 1.0
    q[RQ.at_prev] = 1.0 if at_prev else 0.0
    q[RQ.inside] = 1.0 if inside else 0.0
    return status, t_cut


@inline_law
def log_grid(log, g, span, lp, w, n, stats, rs):
    """Log rows on the grid t0 + k dt (every I_LOG_EVERY steps, the last at the end) up to
    t_cut from the accepted step's dense output, ``g`` = (rows logged, next grid index) and
    ``span`` = (t_cut, t0); returns (rows logged, next grid index)."""
    nlog, klog = g
    t_cut, t0 = span
    P = lp.P
    I = lp.I  # noqa: E741
    V = w.V
    y = V[RV.y]
    xs = V[RV.xs]
    fx = V[RV.fx]
    q = w.q
    t = q[RQ.t]
    dt = P[L.P_DT]
    nsteps = I[L.I_NSTEPS]
    every = I[L.I_LOG_EVERY]
    t_end = t0 + nsteps * dt
    while nlog < log.shape[0] and klog <= nsteps:
        tl = t0 + klog * dt
        if klog == nsteps:
            tl = t_end
        if tl > t_cut:
            break
        for i in range(L.NX):
            xs[i] = y[i]
        if tl != t:
            dense_at(V, tl, q[RQ.t_old], q[RQ.hs], n, xs)
        Xl = lp.Wk[WS.xt]  # the full state (radau_run: its other rows as at the start)
        scatter_live(xs, Xl, n, I[L.I_LIVE_FRONT])
        log_row(log[nlog], tl, Xl, lp, fx)
        rs[RS.fev] += 1.0
        gl = P[CP.count_bound] - abs(Xl[L.X_X1] - lp.Wk[WS.sv0][L.SV_YD])
        if P[CP.count_bound] - gl > stats[L.S_MAXZ1]:
            stats[L.S_MAXZ1] = P[CP.count_bound] - gl
        nlog += 1
        if klog == nsteps:
            klog = nsteps + 1
        else:
            klog = klog + every if klog + every < nsteps else nsteps
    return nlog, klog


@law
def radau_run(t0, X, log, stats, lp, w, ctl):
    """Integrate the closed loop from (t0, X) to t0 + I[I_NSTEPS] P[P_DT] with Radau IIA (5)
    (see the module docstring); log rows at the fixed grid of the RK4 loop (every
    I[I_LOG_EVERY] steps of P[P_DT], the last at the final time) from the dense output.

    ``lp`` the closed loop (:data:`RadauLoop`), ``w`` the scratch memory
    (:func:`work_arrays`), ``ctl`` the options (:data:`RO`), atol (per integrated row, in the
    order of :func:`live_row`: the rows of X themselves without the plant's extra rows) and
    the statistics (:data:`RS`) (:data:`RadauControl`); ``X`` holds the final (or failing)
    state on exit (the rows not integrated as they were); ``stats`` as for the RK4 loop, with
    stats[S_STEP] the accepted steps.

    The driver of the pieces: :func:`start`, then per step :func:`attempt_step` (Newton on
    the stage equations, the error estimate, the step-size control), :func:`accept_step`, the
    projection and the post-step check, :func:`watch_barrier`, :func:`log_grid` and
    :func:`next_step`."""
    P = lp.P
    I = lp.I  # noqa: E741 (the switch vector's name throughout ehss)
    Wk = lp.Wk
    V = w.V
    q = w.q
    opts = ctl.opts
    rs = ctl.rs
    nxa = I[L.I_NXA]
    front = I[L.I_LIVE_FRONT]
    n = live_count(nxa, front)
    t_end = t0 + I[L.I_NSTEPS] * P[L.P_DT]
    fixed = opts[RO.fixed] != 0.0
    status = reset(X, stats, lp, w, ctl)
    y = V[RV.y]
    Xf = Wk[WS.xt]  # the full state: the rows not integrated keep their start values
    for i in range(L.NX):
        Xf[i] = X[i]
    gather_live(X, y, n, front)  # y: the integrated rows (live_rhs)
    gather_live(X, V[RV.ynew], n, front)
    gather_live(X, V[RV.yold], n, front)
    tol = newton_tolerance(opts[RO.rtol])
    stop_at_barrier = I[CI.barrier] == 1 and I[CI.on_violation] == 0
    start(t0, t_end, lp, w, n, ctl)
    # the first log row, and the barrier function at the start (x1 is row 0 of y); Xf anew
    # from y (live_rhs left the Jacobian's last difference point in it)
    scatter_live(y, Xf, n, front)
    log_row(log[0], t0, Xf, lp, V[RV.fx])
    nlog = 1
    every = I[L.I_LOG_EVERY]
    klog = every if every < I[L.I_NSTEPS] else I[L.I_NSTEPS]  # grid index of the next row
    zabs = barrier_z1(t0, y, lp.S, Wk)
    stats[L.S_MAXZ1] = zabs
    at_b = at_barrier(zabs, P[CP.count_bound])
    q[RQ.at_prev] = 1.0 if at_b else 0.0
    q[RQ.inside] = q[RQ.at_prev]
    q[RQ.t_in] = t0
    if at_b:
        stats[L.S_FIRSTVIOL] = t0
        rs[RS.event] = t0
        rs[RS.viol_entries] += 1.0
    while q[RQ.t] < t_end:
        if Wk[WS.ctl, 0] != 0.0:
            status = L.ST_INTERRUPTED
            break
        if rs[RS.accepted] >= opts[RO.max_steps]:
            status = L.ST_STEPSIZE
            break
        status = attempt_step(t_end, lp, w, n, ctl, tol)
        if status != L.ST_OK:
            break
        accept_step(w, n, fixed, rs)
        scatter_live(y, Xf, n, front)
        controller_project(I[CI.kind], Xf, P, I)
        gather_live(Xf, y, n, front)
        # the post-step check's first part (ehss.simulation.step: finite, physical limits);
        # the constraint is the event below
        status = state_fault(Xf, nxa, P)
        if status != L.ST_OK:
            break
        t_cut = q[RQ.t]  # the run ends here (a located crossing in 'raise' mode)
        if P[CP.count_bound] > 0.0:
            status, t_cut = watch_barrier(lp, w, n, stats, rs, stop_at_barrier)
        nlog, klog = log_grid(log, (nlog, klog), (t_cut, t0), lp, w, n, stats, rs)
        if status == L.ST_BARRIER:
            dense_at(V, t_cut, q[RQ.t_old], q[RQ.hs], n, y)
            q[RQ.t] = t_cut
            break
        if q[RQ.t] >= t_end:
            break
        next_step(lp, w, n, ctl)
    if q[RQ.inside] != 0.0:
        rs[RS.viol_time] += q[RQ.t] - q[RQ.t_in]
    scatter_live(y, X, n, front)
    rs[RS.t_stop] = q[RQ.t]
    stats[L.S_STATUS] = status
    stats[L.S_STEP] = rs[RS.accepted]
    stats[L.S_NLOG] = nlog


@inline_law
def newton_tolerance(rtol):
    """The Newton iteration's stopping tolerance kappa = max(10 eps/rtol, min(0.03, sqrt
    rtol)) (IV.8.10)."""
    return max(10.0 * EPS / rtol, min(0.03, math.sqrt(rtol)))


@inline_law
def reset(X, stats, lp, w, ctl):
    """Clear the statistics, the kernel workspace (not its stop request) and the vectors; y
    (and ynew, y_old) from X; the Jacobian's increment factors at sqrt(eps). Returns ST_OK."""
    Wk = lp.Wk
    V = w.V
    rs = ctl.rs
    for i in range(L.NS):
        stats[i] = 0.0
    stats[L.S_FIRSTVIOL] = -1.0
    for i in range(NRS):
        rs[i] = 0.0
    rs[RS.event] = -1.0
    for r in range(WS.ctl):
        for c in range(Wk.shape[1]):
            Wk[r, c] = 0.0
    for r in range(NRV):
        for c in range(L.NX):
            V[r, c] = 0.0
    jf = V[RV.jf]  # the Jacobian's increment factors (fd_jacobian), carried step to step
    for i in range(L.NX):
        jf[i] = SQRT_EPS
    for i in range(L.NX):
        V[RV.y][i] = X[i]
        V[RV.ynew][i] = X[i]
        V[RV.yold][i] = X[i]
    return L.ST_OK


# ----------------------------------------------------------------------------- sampled mode
@inline_law
def plant_rows(nxa):
    """How many states the plant has among the first ``nxa`` rows of X: x1..x3 and the plant
    extras from row X_PLANT_EXTRA (the compact plant state of sampled mode, :func:`plant_row`)."""
    return X_OBS + (nxa - L.X_PLANT_EXTRA if nxa > L.X_PLANT_EXTRA else 0)


@inline_law
def plant_row(i):
    """The row of X of entry i of the compact plant state (x1..x3, then the plant extras)."""
    return i if i < X_OBS else L.X_PLANT_EXTRA + i - X_OBS


@law
def plant_rhs(t, ys, lp, dy):
    """The plant alone between two samples: the compact plant state ``ys`` (:func:`plant_row`)
    into the held state lp.H[RH.x] (the observer and controller rows stay as the last sample
    left them), the signals at t, then :func:`~ehss.plant.dynamics.plant_deriv` under the held
    command lp.H[RH.cmd] = (Q_L [m^3/s], u [V]), the one definition the RK4 plant step uses;
    its plant rows into ``dy``."""
    H = lp.H
    Xh = H[RH.x]
    dXh = H[RH.dx]
    nc = plant_rows(lp.I[L.I_NXA])
    for i in range(nc):
        Xh[plant_row(i)] = ys[i]
    sv = lp.Wk[WS.sv1]
    _eval_signals_call(lp.S, t, sv, lp.Wk[WS.tmp])
    plant_deriv_call(Xh, H[RH.cmd, 0], H[RH.cmd, 1], sv, lp.P, lp.I, dXh)
    for i in range(nc):
        dy[i] = dXh[plant_row(i)]


@inline_law
def rhs(t, Xs, lp, dX):
    """What the integrator integrates: the closed loop (:func:`loop_rhs`, continuous mode,
    lp.H None) or the plant under the held command (:func:`plant_rhs`, sampled mode)."""
    _rhs(t, Xs, lp, dX, lp.H)


@law
def _rhs(t, Xs, lp, dX, H):
    # a branch on the type of an argument: numba compiles only the taken one
    if H is None:
        live_rhs(t, Xs, lp, dX)
    else:
        plant_rhs(t, Xs, lp, dX)


@law
def sampled_log_row(row, t, X, qh, uh, lp):
    """One log row of sampled mode at t, as the RK4 sampled loop writes it: the plant
    derivative under the held command (qh, uh) at X, the applied flow and the held voltage into
    the I/O block, the lumped uncertainties, then the kernel's write_log (signals at t into
    Wk[WS.sv0])."""
    Wk = lp.Wk
    P = lp.P
    sv0 = Wk[WS.sv0]
    _eval_signals_call(lp.S, t, sv0, Wk[WS.tmp])
    k1 = Wk[WS.k1]
    Qa = plant_deriv_call(X, qh, uh, sv0, P, lp.I, k1)
    io = Wk[WS.io]
    io[L.IO_Q_APPLIED] = Qa
    io[L.IO_U] = uh
    d1, d2 = lumped_uncertainty(X, k1, Qa, P)
    write_log(row, t, X, LoopVectors(sv0, Wk[WS.mem], Wk[WS.aux], Wk[WS.inj], io), d1, d2, P,
              lp.I)


@law
def plant_segment(seg, X, out, lp, w, ctl, tol, g):
    """Integrate the plant from grid step ``ka`` to ``kb`` (times t0 + k dt; ``seg`` = (t0, ka,
    kb)) into ``out`` = (log, stats) under the held
    command lp.H[RH.cmd], the integrator continuing from w.q. At every grid step in (ka, kb]
    the plant rows of X take the dense output and the RK4 loop's post-step check runs there
    (:func:`ehss.simulation.step.check`: the same violation counts); a log row is written at
    each grid step in (ka, kb) the log grid holds. ``g`` = (rows logged, step of the next log
    row); returns (status, rows logged, step of the next log row)."""
    P = lp.P
    I = lp.I  # noqa: E741
    Wk = lp.Wk
    V = w.V
    q = w.q
    y = V[RV.y]
    xs = V[RV.xs]
    rs = ctl.rs
    t0, ka, kb = seg
    log, stats = out
    nlog, next_log = g
    dt = P[L.P_DT]
    n = I[L.I_NSTEPS]
    every = I[L.I_LOG_EVERY]
    nxa = I[L.I_NXA]
    nc = plant_rows(nxa)
    qh = lp.H[RH.cmd, 0]
    uh = lp.H[RH.cmd, 1]
    fixed = ctl.opts[RO.fixed] != 0.0
    t_end = t0 + kb * dt
    kc = ka + 1  # the next grid step to check
    status = L.ST_OK
    while q[RQ.t] < t_end:
        if rs[RS.accepted] >= ctl.opts[RO.max_steps]:
            return L.ST_STEPSIZE, nlog, next_log
        status = attempt_step(t_end, lp, w, nc, ctl, tol)
        if status != L.ST_OK:
            return status, nlog, next_log
        accept_step(w, nc, fixed, rs)
        t = q[RQ.t]
        while kc <= kb:
            tk = t0 + kc * dt
            if kc == kb:
                tk = t_end
            if tk > t:
                break
            if tk == t:
                for i in range(nc):
                    xs[i] = y[i]
            else:
                dense_at(V, tk, q[RQ.t_old], q[RQ.hs], nc, xs)
            for i in range(nc):
                X[plant_row(i)] = xs[i]
            sv = Wk[WS.sv0]
            _eval_signals_call(lp.S, tk, sv, Wk[WS.tmp])
            status = check(X, tk, sv, P, I, stats, nxa)
            if status != L.ST_OK:
                return status, nlog, next_log
            if kc < kb and (kc == next_log or kc == n):
                next_log += every
                if nlog < log.shape[0]:
                    sampled_log_row(log[nlog], tk, X, qh, uh, lp)
                    nlog += 1
            kc += 1
        if t >= t_end:
            break
        next_step(lp, w, nc, ctl)
    return status, nlog, next_log


@law
def radau_sampled_run(t0, X, log, stats, lp, w, ctl):
    """The sampled-data loop of :func:`ehss.simulation.kernel.run_template` (mode 'sampled')
    with its plant integrated by Radau IIA (5) between the samples instead of RK4 at dt: at
    each sample instant the sensors are read at the exact state
    (:func:`~ehss.simulation.kernel.sample_sensors`, the same seeded noise sample n) and the
    kernel's :func:`~ehss.simulation.kernel.control_sample` steps the controller and the
    observer; the command is held (after the computation delay, exactly as the RK4 loop
    switches it at step ``I_DELAY`` of the period) while the plant alone (:func:`plant_rhs`)
    is integrated to the next sample or switch (:func:`plant_segment`), where the integrator
    restarts without its polynomial (the right-hand side jumps). Log rows, the post-step
    check and the stop request on the RK4 loop's grid of dt; stats[S_STEP] the accepted
    steps, rstats[t_stop] the time reached. ``lp``, ``w``, ``ctl`` as :func:`radau_run`, with
    ``ctl.atol`` per entry of the compact plant state."""
    P = lp.P
    I = lp.I  # noqa: E741
    Wk = lp.Wk
    V = w.V
    q = w.q
    H = lp.H
    rs = ctl.rs
    dt = P[L.P_DT]
    n = I[L.I_NSTEPS]
    every = I[L.I_LOG_EVERY]
    m = I[L.I_M]
    delay = I[L.I_DELAY]
    mem = Wk[WS.mem]
    nc = plant_rows(I[L.I_NXA])
    status = reset(X, stats, lp, w, ctl)
    for r in range(NRH):
        for c in range(L.NX):
            H[r, c] = 0.0
    for i in range(L.NX):
        H[RH.x, i] = X[i]
    y = V[RV.y]
    for i in range(L.NX):
        y[i] = 0.0
    for i in range(nc):
        y[i] = X[plant_row(i)]
    tol = newton_tolerance(ctl.opts[RO.rtol])
    klp = loop_of(P, I, Wk)
    qh = 0.0
    uh = 0.0
    k = 0
    n_sample = 0
    nlog = 0
    next_log = 0
    stop = False
    while True:
        t = t0 + k * dt
        j = k % m
        changed = k == 0
        if j == 0:
            if Wk[WS.ctl, 0] != 0.0:  # a stop request: log this instant and stop
                next_log = k
            if delay == m:  # a whole period's delay: the last instant's command now
                qh = mem[L.M_QP]
                uh = mem[L.M_UP]
                changed = True
            if I[L.I_SENSORS] == 1:
                sample_sensors(X, P, I, mem, stats, n_sample)
            tc = t0 + n_sample * P[L.P_TS]
            n_sample += 1
            _eval_signals_call(lp.S, tc, Wk[WS.svc], Wk[WS.tmp])
            control_sample(tc, X, Wk[WS.svc], Wk[WS.dxs], klp)
            for i in range(L.NX):  # the observer and controller rows the sample left
                H[RH.x, i] = X[i]
        if j == delay:  # the new command reaches the valve after the computation delay
            qh = mem[L.M_QP]
            uh = mem[L.M_UP]
            changed = True
        if k == next_log or k == n:
            next_log += every
            if nlog < log.shape[0]:
                sampled_log_row(log[nlog], t, X, qh, uh, lp)
                nlog += 1
            stop = Wk[WS.ctl, 0] != 0.0
        if k == n or stop:
            break
        # the next instant: a sample, the command's switch, or the end
        kb = (k // m + 1) * m
        if delay < m:
            kd = (k // m) * m + delay
            if kd <= k:
                kd += m
            kb = min(kb, kd)
        kb = min(kb, n)
        H[RH.cmd, 0] = qh
        H[RH.cmd, 1] = uh
        if k == 0:
            start(t, t0 + n * dt, lp, w, nc, ctl)
        else:  # on from the last step: f under this command, J where stale, the step
            next_step(lp, w, nc, ctl)
            if changed:  # the right-hand side jumped: no extrapolation across it
                q[RQ.have_poly] = 0.0
        status, nlog, next_log = plant_segment((t0, k, kb), X, (log, stats), lp, w, ctl, tol,
                                               (nlog, next_log))
        if status != L.ST_OK:
            break
        k = kb
    if stop and k < n:
        status = L.ST_INTERRUPTED
    rs[RS.t_stop] = q[RQ.t]
    stats[L.S_STATUS] = status
    stats[L.S_STEP] = rs[RS.accepted]
    stats[L.S_NLOG] = nlog


# ----------------------------------------------------------------------------- Python side
def refusal(scenario) -> str | None:
    """Why ``scenario`` cannot be integrated by the adaptive method (None: it can).

    Mode 'sampled' always can: the integrator runs the plant alone between the samples
    (:func:`radau_sampled_run`), and what differences the loop (mode 'numeric', the measured
    velocity) does so at the sample instants, which it hits exactly. In mode 'continuous' the
    closed loop must be a pure ODE."""
    c = scenario.controller
    if scenario.sim.mode == "sampled":
        return None
    if c.derivative in ("numeric", "simulink"):
        return (f"derivative={c.derivative!r} differences each virtual control against its "
                "value at a control instant of a fixed-step solver (the last major step), so "
                "the loop is not an ODE and its result depends on the step itself: it needs "
                "method='rk4'. Use derivative='analytic' or 'filter' (pure ODEs) with "
                "method='radau', or mode 'sampled' (the plant by Radau between the samples)")
    if c.feed == "measured":
        return ("feed='measured' differentiates the measured position over the last fixed "
                "step (velocity by backward difference), which an adaptive step does not "
                "have: it needs method='rk4' (or mode 'sampled', where it differences the "
                "samples)")
    return None


#: Typical magnitudes by unit (those of the paper's study, the scales bench_peers.py uses):
#: the default absolute tolerance of a state is rtol times the magnitude of its unit.
UNIT_SCALE = {"m": 1e-2, "m/s": 1e-1, "Pa": 1e6, "m/s^2": 1.0, "Pa/s": 1e9}


def state_units(scenario) -> list[str]:
    """The unit of each row of X this scenario integrates ('' where no block declares one)."""
    from ehss.controllers.base import FILTER_X
    from ehss.observers.base import EST
    from ehss.plant.model import PLANT_X
    from ehss.plant.realistic import PLANT_EXTRA_X

    units = [""] * L.NX
    c = scenario.controller
    blocks = [PLANT_X, EST, PLANT_EXTRA_X, c.states]
    if scenario.observer is not None:
        blocks.append(scenario.observer.states)
    if c.derivative == "filter" and c.uses_command_filter:
        blocks.append(FILTER_X)
    for b in blocks:
        if b is not None:
            for s, o in zip(b.slots, b.offsets, strict=True):
                units[o] = s.unit
    return units


def default_atol(scenario, rtol: float) -> np.ndarray:
    """Per-row absolute tolerances: rtol times the typical magnitude of each state's unit
    (:data:`UNIT_SCALE`; 1 in SI units for a unit not listed), so that each state is
    controlled to about rtol of its own scale while the relative part rtol |y| takes over
    where it grows."""
    return rtol * np.array([UNIT_SCALE.get(u, 1.0) for u in state_units(scenario)])


class ToleranceWarning(UserWarning):
    """The stiff integrator's tolerance is looser than a sliding layer of the loop."""


def boundary_layer_hint(scenario, rtol: float, atol) -> str | None:
    """Why ``rtol``/``atol`` may be too loose for the observer's saturation boundary layers
    (None when they are not): the saturation functions of (29) are linear only for
    |y_1 - x_hat_1| < delta_1 and |p_L - x_hat_3| < delta_3 (0.01 m... 0.05 Pa in the paper's
    simulation gains, against |x_3| ~ 1e7 Pa). An error allowance wider than the layer lets a
    step leave it, where the injection saturates and the loop switches at the step size: the
    steps can then collapse (measured over 5 s: the ESMO-RABC, delta_3 = 5e-4 Pa, took 309,000
    steps at rtol 1e-6 against 3,467 at 1e-9; the ESMO-OCNCS, delta_3 = 0.05 Pa, 729 at 1e-6,
    where the fixed Jacobian increments of RADAU5 had not reached t = 0.5 s in 600,000). The
    allowance of x_hat_i is taken as atol_i + rtol times the typical magnitude of its unit
    (:data:`UNIT_SCALE`)."""
    from ehss.observers.base import EST

    obs = scenario.observer
    if obs is None:
        return None
    atol = np.broadcast_to(np.asarray(atol, dtype=float), (L.NX,))
    out = []
    for i, (field, unit) in enumerate((("delta1", "m"), (None, None), ("delta3", "Pa"))):
        width = getattr(obs, field, None) if field else None
        if not isinstance(width, int | float) or width <= 0:
            continue
        row = EST.offsets[i]
        allow = float(atol[row]) + rtol * UNIT_SCALE[unit]
        if allow > 10.0 * width:
            out.append(f"x_hat{i + 1} is allowed errors of about {allow:.3g} {unit} against "
                       f"the observer's boundary layer {field} = {width:g} {unit}")
    if not out:
        return None
    return ("; ".join(out) + ": a step can leave the sliding layer, and the steps can collapse. "
            "Tighten rtol (1e-8 holds the paper's layers) or widen the layer")


def plant_state_rows(nxa: int) -> list[int]:
    """The rows of X of the compact plant state sampled mode integrates (:func:`plant_row`)."""
    return list(range(X_OBS)) + list(range(L.X_PLANT_EXTRA, max(nxa, L.X_PLANT_EXTRA)))


class RadauRun:
    """What :func:`ehss.simulation.simulator.simulate` runs for ``method='radau'``: the
    command filters' start (mode 'filter'), then :func:`radau_run` (mode 'continuous') or
    :func:`radau_sampled_run` (mode 'sampled': the plant between the samples) of the
    scenario's compiled family; ``rstats`` holds the statistics after the run."""

    def __init__(self, family, scenario):
        sim = scenario.sim
        self.family = family
        self.sampled = sim.mode == "sampled"
        self.opts = np.zeros(NRO)
        self.opts[RO.rtol] = sim.rtol
        self.opts[RO.hmax] = sim.duration
        self.opts[RO.max_steps] = sim.max_steps
        if sim.atol is None:
            self.atol = default_atol(scenario, sim.rtol)
        else:
            self.atol = np.full(L.NX, float(sim.atol))
        if self.sampled:  # per entry of the compact plant state
            rows = plant_state_rows(int(scenario.pack()[1][L.I_NXA]))
            full = self.atol
            self.atol = np.zeros(L.NX)
            self.atol[: len(rows)] = full[rows]
            self.run_atol = self.atol
        else:  # per integrated row (live_row), as the integrator reads it
            rows = scenario.live_rows()
            self.run_atol = np.zeros(L.NX)
            self.run_atol[: len(rows)] = self.atol[rows]
        #: how many states the integrator integrates: its Jacobian is rows x rows
        self.rows = len(rows)
        self.rstats = np.zeros(NRS)
        # (the observer's layers bind the integrator in mode 'continuous' only: in mode
        # 'sampled' the observer steps at the samples)
        self.hint = None if self.sampled else boundary_layer_hint(scenario, sim.rtol, self.atol)
        if self.hint is not None:
            import warnings

            warnings.warn(f"method 'radau' at rtol {sim.rtol:g}: {self.hint}",
                          ToleranceWarning, stacklevel=3)

    def simulate_into(self, t0, X, S, P, I, log, stats, W):
        from ehss.controllers.base import DERIV

        fns = self.family.fns
        if I[CI.derivative] == DERIV.filter:
            fns["init_command_filters"](t0, X, S, P, I, W)
        run = fns["radau_sampled_run"] if self.sampled else fns["radau_run"]
        run(t0, X, log, stats, RadauLoop(S, P, I, W, hold_arrays() if self.sampled else None),
            work_arrays(), RadauControl(self.opts, self.run_atol, self.rstats))

    def stats(self) -> dict:
        r = self.rstats
        return {
            "method": "radau",
            "rtol": float(self.opts[RO.rtol]),
            "atol": [float(v) for v in self.atol],
            "integrated_rows": self.rows,
            "accepted_steps": int(r[RS.accepted]),
            "rejected_steps": int(r[RS.rejected]),
            "jacobian_evaluations": int(r[RS.jac]),
            "lu_factorizations": int(r[RS.lu]),
            "rhs_evaluations": int(r[RS.fev]),
            "newton_iterations": int(r[RS.newton]),
            "barrier_event_time": None if r[RS.event] < 0 else float(r[RS.event]),
        }


# exported so the family mechanism rebinds them (a plug-in's loop gets its own copy)
__all__ = ["radau_run", "radau_sampled_run", "loop_rhs", "RadauRun", "ToleranceWarning",
           "boundary_layer_hint", "refusal", "workspace", "init_command_filters"]
