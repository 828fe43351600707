"""Controllers of the paper's comparison (Sect. 4 i-iv) and a PID baseline.

Each class is a frozen, validated set of gains and options; the maths lives once in
:mod:`ehss.controllers.laws`. Presets: ``BC.paper_simulation()``, ``BC.paper_experiment()``,
``OCNCS.paper_simulation()`` ... (gains of Sect. 4). The proposed ESMO-based OCNCS is
``OCNCS(use_estimates=True)`` fed by :class:`ehss.observers.ESMO`; see
:func:`ehss.studies.paper.paper_setup` for the four configurations of the paper.

Common options
--------------
derivative : {'analytic', 'numeric', 'filter'}
    How alpha_1-dot and alpha_2-dot are obtained (see :mod:`ehss.controllers.laws`).
feed : {'true', 'observer', 'measured'}
    The signals the law is given: the true states (the paper's simulation), the observer
    estimates x_hat_1..3, or measurements (x_1 and p_L measured, velocity by differentiating x_1,
    optionally low-pass filtered with time constant ``velocity_tau``).
signs : {'corrected', 'paper'}
    'paper' uses the printed signs of the BC (Sect. 4 i), which are unstable, and of Q_L in (58),
    whose +theta_1 z2 leaves an uncancelled 2 theta_1 z2 z3 in V-dot (harmless in practice since
    theta_1^2 << k2 k3, but not what the Lyapunov argument needs).
kb : float
    Output-constraint bound k_b [m]. For the OCNCS it is the barrier of (33); for the others it
    is only the bound against which violations are counted.
use_estimates : bool
    Compensate with Delta_hat_1, Delta_hat_2 from the observer.
estimate_rate : bool
    In mode 'analytic', include d(Delta_hat_1)/dt (the observer's own injection L_4 v_2) in
    alpha_2-dot; without it the chain rule treats Delta_hat_1 as piecewise constant.
"""

from __future__ import annotations

from dataclasses import dataclass

from ehss import _layout as L
from ehss._validate import choice, finite, nonnegative, positive

DERIVATIVES = {"analytic": L.DERIV_ANALYTIC, "numeric": L.DERIV_NUMERIC, "filter": L.DERIV_FILTER}
FEEDS = {"true": L.FEED_TRUE, "observer": L.FEED_OBSERVER, "measured": L.FEED_MEASURED}
SIGNS = {"corrected": 0, "paper": 1}


@dataclass(frozen=True)
class Controller:
    """Options shared by every controller (see the module docstring)."""

    derivative: str = "analytic"
    feed: str = "true"
    signs: str = "corrected"
    kb: float = 0.001
    use_estimates: bool = False
    estimate_rate: bool = True
    filter_omega: float = 1.0e4
    filter_zeta: float = 0.9
    velocity_tau: float = 0.0

    kind = L.CTRL_NONE
    type_name = "none"
    barrier = False

    def __post_init__(self):
        choice("derivative", self.derivative, tuple(DERIVATIVES))
        choice("feed", self.feed, tuple(FEEDS))
        choice("signs", self.signs, tuple(SIGNS))
        positive("kb", self.kb, "m")
        positive("filter_omega", self.filter_omega, "rad/s")
        positive("filter_zeta", self.filter_zeta)
        nonnegative("velocity_tau", self.velocity_tau, "s")
        for name in ("use_estimates", "estimate_rate"):
            if not isinstance(getattr(self, name), bool):
                from ehss.errors import ParameterError

                raise ParameterError(
                    f"{name} must be true or false, got {getattr(self, name)!r}",
                    field=name, value=getattr(self, name),
                )
        self._validate()

    def _validate(self):
        pass

    @staticmethod
    def registry() -> dict[str, type]:
        return {c.type_name: c for c in (BC, OCNCS, RABC, PID)}

    def pack(self, P, I):
        """Write gains into the parameter vector P and switches into I."""
        I[L.I_CTRL] = self.kind
        I[L.I_DERIV] = DERIVATIVES[self.derivative]
        I[L.I_FEED] = FEEDS[self.feed]
        I[L.I_SIGNS] = SIGNS[self.signs]
        I[L.I_USE_EST] = int(self.use_estimates)
        I[L.I_EST_RATE] = int(self.estimate_rate)
        I[L.I_BARRIER] = int(self.barrier)
        P[L.P_KB] = self.kb
        P[L.P_WF] = self.filter_omega
        P[L.P_ZF] = self.filter_zeta
        P[L.P_VTAU] = self.velocity_tau


def _gains(obj, names):
    for n in names:
        positive(n, getattr(obj, n))


@dataclass(frozen=True)
class BC(Controller):
    """Backstepping controller (Sect. 4 i), with the signs corrected (see
    :mod:`ehss.controllers.laws`). Simulation gains k1 = 319, k2 = 300, k3 = 300."""

    k1: float = 319.0
    k2: float = 300.0
    k3: float = 300.0
    kind = L.CTRL_BC
    type_name = "BC"

    def _validate(self):
        _gains(self, ("k1", "k2", "k3"))

    @classmethod
    def paper_simulation(cls, **kw) -> BC:
        return cls(k1=319.0, k2=300.0, k3=300.0, **kw)

    @classmethod
    def paper_experiment(cls, **kw) -> BC:
        return cls(k1=130.0, k2=125.0, k3=110.0, **kw)

    def pack(self, P, I):
        super().pack(P, I)
        P[L.P_K1], P[L.P_K2], P[L.P_K3] = self.k1, self.k2, self.k3


@dataclass(frozen=True)
class OCNCS(Controller):
    """Output-constraint nonlinear control scheme (31) on the barrier Lyapunov function (33).

    ``use_estimates=False`` is the OCNCS of Sect. 4 ii (Delta_hat = 0); with ``True`` and an
    ESMO it is the proposed ESMO-based OCNCS of Sect. 4 iv. ``on_violation`` says what happens
    when |z_1| reaches k_b during a run: 'raise' (stop with an error naming time and state) or
    'record' (continue with the barrier saturated and count the violation).
    """

    k1: float = 200.0
    k2: float = 2000.0
    k3: float = 200.0
    on_violation: str = "raise"
    barrier_eps: float = 1e-6
    kind = L.CTRL_OCNCS
    type_name = "OCNCS"
    barrier = True

    def _validate(self):
        _gains(self, ("k1", "k2", "k3"))
        choice("on_violation", self.on_violation, ("raise", "record"))
        positive("barrier_eps", self.barrier_eps)

    @classmethod
    def paper_simulation(cls, **kw) -> OCNCS:
        return cls(k1=200.0, k2=2000.0, k3=200.0, **kw)

    @classmethod
    def paper_experiment(cls, **kw) -> OCNCS:
        return cls(k1=130.0, k2=400.0, k3=130.0, **kw)

    def pack(self, P, I):
        super().pack(P, I)
        P[L.P_K1], P[L.P_K2], P[L.P_K3] = self.k1, self.k2, self.k3
        P[L.P_BARRIER_EPS] = self.barrier_eps
        I[L.I_ONVIOL] = 0 if self.on_violation == "raise" else 1


@dataclass(frozen=True)
class RABC(Controller):
    """ESMO-based robust adaptive backstepping controller (57)-(58), reconstructed as documented
    in :mod:`ehss.controllers.laws`. Gains of Sect. 4 iii: k1 = 130, k2 = 125, k3 = 120,
    tau_2 = tau_3 = tau_4 = 1e-15; ``projection`` bounds theta_hat_i to nominal (1 +- projection).
    """

    k1: float = 130.0
    k2: float = 125.0
    k3: float = 120.0
    tau2: float = 1e-15
    tau3: float = 1e-15
    tau4: float = 1e-15
    projection: float = 0.5
    use_estimates: bool = True
    kind = L.CTRL_RABC
    type_name = "RABC"

    def _validate(self):
        _gains(self, ("k1", "k2", "k3"))
        for n in ("tau2", "tau3", "tau4", "projection"):
            nonnegative(n, getattr(self, n))

    @classmethod
    def paper_simulation(cls, **kw) -> RABC:
        return cls(**kw)

    paper_experiment = paper_simulation

    def pack(self, P, I):
        super().pack(P, I)
        P[L.P_K1], P[L.P_K2], P[L.P_K3] = self.k1, self.k2, self.k3
        P[L.P_TAU2], P[L.P_TAU3], P[L.P_TAU4] = self.tau2, self.tau3, self.tau4
        P[L.P_THPROJ] = self.projection


@dataclass(frozen=True)
class PID(Controller):
    """PID position controller on the load flow, the industrial baseline:
    Q_L = kp e + ki int e + kd e-dot + kff A_p y_d-dot with e = y_d - x_1.

    Default gains: kp = A_p * 10 rad/s, ki = 1 m^2/s^2, velocity feed-forward. Pure P
    control of the flow closes s^3 + (theta_2 + theta_4) s^2 + (theta_1 theta_3 + theta_2
    theta_4) s + theta_1 theta_5 k_p, stable (Routh) only for
    k_p < (theta_2 + theta_4)(theta_1 theta_3 + theta_2 theta_4)/(theta_1 theta_5), i.e.
    kp/A_p < 20 rad/s on Table 1's lightly damped cylinder, so higher gains need damping
    (``kd`` acts on the velocity error).
    """

    kp: float = 0.0188
    ki: float = 1.0
    kd: float = 0.0
    kff: float = 1.0
    kind = L.CTRL_PID
    type_name = "PID"

    def _validate(self):
        for n in ("kp", "ki", "kd", "kff"):
            nonnegative(n, getattr(self, n))
        finite("kp", self.kp)

    def pack(self, P, I):
        super().pack(P, I)
        P[L.P_KP], P[L.P_KI], P[L.P_KD], P[L.P_KFF] = self.kp, self.ki, self.kd, self.kff


__all__ = ["BC", "OCNCS", "PID", "RABC", "Controller", "DERIVATIVES", "FEEDS"]
