"""The EHSS plant: parameters (Table 1), the load-pressure model (5), the valve pair (3)-(4) and
the uncertainty sources, plus bench-realism pieces (signal chain, two-chamber model)."""

from __future__ import annotations

from dataclasses import dataclass, field

from ehss import _layout as L
from ehss._validate import choice, nonnegative, positive
from ehss.errors import ParameterError
from ehss.plant.parameters import HydraulicParameters
from ehss.plant.valve import valve_flow, valve_voltage
from ehss.signals import Signal, as_signal

MISMATCH_FIELDS = ("B_p", "beta_e", "C_il", "m", "A_p", "V_t")


@dataclass(frozen=True)
class Friction:
    """F_F = coulomb * tanh(v / smoothing_velocity) + viscous * v [N] (enters (1) like F_L)."""

    coulomb: float = 0.0
    viscous: float = 0.0
    smoothing_velocity: float = 1e-3

    def __post_init__(self):
        nonnegative("coulomb", self.coulomb, "N")
        nonnegative("viscous", self.viscous, "N s/m")
        positive("smoothing_velocity", self.smoothing_velocity, "m/s")


@dataclass(frozen=True)
class Mismatch:
    """Factors true/nominal per parameter: the true plant uses ``nominal * factor`` while the
    controller and observer keep the nominal model (Sect. 2, Remark 4)."""

    B_p: float = 1.0
    beta_e: float = 1.0
    C_il: float = 1.0
    m: float = 1.0
    A_p: float = 1.0
    V_t: float = 1.0

    def __post_init__(self):
        for n in MISMATCH_FIELDS:
            positive(f"mismatch.{n}", getattr(self, n))

    def apply(self, params: HydraulicParameters) -> HydraulicParameters:
        return params.scaled(**{n: getattr(self, n) for n in MISMATCH_FIELDS})


@dataclass(frozen=True)
class Limits:
    """Physical limits beyond which a run is stopped as diverged."""

    stroke: float = 1.0  # |x1| [m]
    velocity: float = 10.0  # |x2| [m/s]
    pressure: float = 1.0e9  # |x3| [Pa]

    def __post_init__(self):
        positive("limits.stroke", self.stroke, "m")
        positive("limits.velocity", self.velocity, "m/s")
        positive("limits.pressure", self.pressure, "Pa")


@dataclass(frozen=True)
class Uncertainty:
    """Uncertainty sources of (5), each optional and composable (sums of signal terms).

    delta1 [m/s^2] and delta2 [Pa/s] are injected directly as the lumped Delta_1, Delta_2 (the
    paper's simulation: ``Sine(2, 1)`` and ``Sine(2e9, 1)``); load_force F_L [N] and mu [m/s^2]
    enter (1)/(5) physically; friction and parameter mismatch are part of :class:`Plant`.
    """

    delta1: Signal = field(default_factory=Signal)
    delta2: Signal = field(default_factory=Signal)
    load_force: Signal = field(default_factory=Signal)
    mu: Signal = field(default_factory=Signal)

    def __post_init__(self):
        for n in ("delta1", "delta2", "load_force", "mu"):
            object.__setattr__(self, n, as_signal(getattr(self, n)))

    def rows(self):
        return (
            self.delta1.rows(L.SIG_DELTA1)
            + self.delta2.rows(L.SIG_DELTA2)
            + self.load_force.rows(L.SIG_FL)
            + self.mu.rows(L.SIG_MU)
        )


@dataclass(frozen=True)
class Plant:
    """The simulated actuator: nominal parameters (what controllers know), the mismatch of the
    true plant, friction, the input (``'flow'``: Q_L directly as in the paper's simulation study;
    ``'valve'``: the voltage through (3)-(4)) and physical limits."""

    params: HydraulicParameters = field(default_factory=HydraulicParameters)
    mismatch: Mismatch = field(default_factory=Mismatch)
    friction: Friction = field(default_factory=Friction)
    input: str = "flow"
    limits: Limits = field(default_factory=Limits)

    def __post_init__(self):
        choice("input", self.input, ("flow", "valve"))
        if not isinstance(self.params, HydraulicParameters):
            raise ParameterError("params must be HydraulicParameters", field="params")

    @property
    def true_params(self) -> HydraulicParameters:
        return self.mismatch.apply(self.params)

    def pack(self, P, I):
        true = self.true_params
        nom = self.params
        P[L.P_TH1 : L.P_TH5 + 1] = true.thetas
        P[L.P_M_TH1 : L.P_M_TH5 + 1] = nom.thetas
        P[L.P_MASS] = true.m
        P[L.P_AP] = true.A_p
        P[L.P_PS] = true.p_s
        P[L.P_QR] = true.Q_r
        P[L.P_UMAX] = true.u_max
        P[L.P_DPR] = true.dp_r
        P[L.P_FC] = self.friction.coulomb
        P[L.P_FV] = self.friction.viscous
        P[L.P_FVS] = self.friction.smoothing_velocity
        P[L.P_X1LIM] = self.limits.stroke
        P[L.P_X2LIM] = self.limits.velocity
        P[L.P_X3LIM] = self.limits.pressure
        I[L.I_VALVE] = 1 if self.input == "valve" else 0
        I[L.I_FRICTION] = int(self.friction.coulomb > 0 or self.friction.viscous > 0)


__all__ = [
    "Friction", "HydraulicParameters", "Limits", "Mismatch", "Plant", "Uncertainty",
    "valve_flow", "valve_voltage",
]
