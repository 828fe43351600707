"""The EHSS plant: parameters (Table 1), the load-pressure model (5), the valve pair (3)-(4) and
the uncertainty sources, plus bench-realism pieces (signal chain, two-chamber model)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ehss import _layout as L
from ehss._validate import choice, nonnegative, positive
from ehss.errors import ParameterError
from ehss.plant.parameters import HydraulicParameters
from ehss.plant.realistic import EndStops, Friction, SpoolDynamics, TwoChamberParameters
from ehss.plant.signal_chain import (
    BENCH_DISPLACEMENT_SENSOR,
    BENCH_PRESSURE_SENSOR_P1,
    BENCH_PRESSURE_SENSOR_P2,
    BENCH_VALVE_ACTUATOR,
    Actuator,
    Sensor,
)
from ehss.plant.valve import valve_flow, valve_voltage
from ehss.signals import Signal, as_signal

MISMATCH_FIELDS = ("B_p", "beta_e", "C_il", "m", "A_p", "V_t")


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
    """The simulated actuator.

    Parameters
    ----------
    params : HydraulicParameters
        Nominal parameters: what the controllers and observers know (Table 1).
    mismatch : Mismatch
        True/nominal factors; the simulated plant uses ``mismatch.apply(params)``.
    friction : Friction or None
        Coulomb + Stribeck + viscous friction F_F (none by default, as in the paper's simulation).
    input : {'flow', 'valve'}
        'flow': Q_L is the plant input directly (the paper's simulation study); 'valve': the
        controller's Q_L is turned into a voltage by (4) and the valve delivers (3).
    model : {'load_pressure', 'two_chamber'}
        The load-pressure model (5), or two chambers with p1, p2 states, rod-dependent volumes
        and a four-edge valve (needs input='valve'); see :mod:`ehss.plant.realistic`.
    chambers : TwoChamberParameters
        V_0, return pressure and external leakage of the two-chamber model.
    spool : SpoolDynamics or None
        Servo-valve spool dynamics between the command and the opening (needs input='valve').
    end_stops : EndStops or None
        Stiff spring-dampers at the stroke limits.
    limits : Limits
        Bounds beyond which a run stops as diverged.
    """

    params: HydraulicParameters = field(default_factory=HydraulicParameters)
    mismatch: Mismatch = field(default_factory=Mismatch)
    friction: Friction | None = None
    input: str = "flow"
    model: str = "load_pressure"
    chambers: TwoChamberParameters = field(default_factory=TwoChamberParameters)
    spool: SpoolDynamics | None = None
    end_stops: EndStops | None = None
    limits: Limits = field(default_factory=Limits)

    def __post_init__(self):
        choice("input", self.input, ("flow", "valve"))
        choice("model", self.model, ("load_pressure", "two_chamber"))
        if not isinstance(self.params, HydraulicParameters):
            raise ParameterError("params must be HydraulicParameters", field="params")
        if self.model == "two_chamber" and self.input != "valve":
            raise ParameterError(
                "model='two_chamber' is driven through its valve: set input='valve'",
                field="input", value=self.input,
            )
        if self.spool is not None and self.input != "valve":
            raise ParameterError(
                "spool dynamics need input='valve' (the spool sits between voltage and flow)",
                field="spool",
            )

    @property
    def true_params(self) -> HydraulicParameters:
        return self.mismatch.apply(self.params)

    def initial_pressures(self, p_L: float) -> tuple[float, float]:
        """Chamber pressures that realise p_L around mid supply: p1,2 = (p_s + p_r +- p_L)/2."""
        ps = self.true_params.p_s
        pr = self.chambers.p_r
        return 0.5 * (ps + pr + p_L), 0.5 * (ps + pr - p_L)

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
        P[L.P_BETA] = true.beta_e
        P[L.P_CIL] = true.C_il
        P[L.P_KQ] = true.valve_gain
        P[L.P_V0] = self.chambers.resolved_V0(true.V_t)
        P[L.P_PR] = self.chambers.p_r
        P[L.P_CEL] = self.chambers.C_el
        fr = self.friction
        if fr is not None:
            P[L.P_FC] = fr.coulomb
            P[L.P_FS] = fr.static
            P[L.P_FSV] = fr.stribeck_velocity
            P[L.P_FV] = fr.viscous
            P[L.P_FVS] = fr.smoothing_velocity
        I[L.I_FRICTION] = int(fr is not None)
        if self.spool is not None:
            P[L.P_SP_TAU] = self.spool.tau
            P[L.P_SP_W] = self.spool.omega
            P[L.P_SP_Z] = self.spool.zeta
            I[L.I_SPOOL] = int(self.spool.order)
        if self.end_stops is not None:
            e = self.end_stops
            P[L.P_XMIN], P[L.P_XMAX] = e.x_min, e.x_max
            P[L.P_KSTOP], P[L.P_CSTOP] = e.stiffness, e.damping
            I[L.I_ENDSTOP] = 1
        P[L.P_X1LIM] = self.limits.stroke
        P[L.P_X2LIM] = self.limits.velocity
        P[L.P_X3LIM] = self.limits.pressure
        I[L.I_VALVE] = 1 if self.input == "valve" else 0
        I[L.I_PLANT] = L.PLANT_TWO_CHAMBER if self.model == "two_chamber" else 0


@dataclass(frozen=True)
class Bench:
    """The bench's signal chain for sampled-data runs (Sect. 4.2): the displacement and the two
    pressure sensors (4-20 mA, 2-10 V, 16-bit A/D), the valve command through the 12-bit D/A
    (+-10 V, -40..40 mA), and the controller's computation delay (0 <= delay <= T_s). Sensor
    noise is drawn from the scenario's seed."""

    displacement: Sensor = field(default_factory=lambda: BENCH_DISPLACEMENT_SENSOR)
    pressure_1: Sensor = field(default_factory=lambda: BENCH_PRESSURE_SENSOR_P1)
    pressure_2: Sensor = field(default_factory=lambda: BENCH_PRESSURE_SENSOR_P2)
    actuator: Actuator | None = field(default_factory=lambda: BENCH_VALVE_ACTUATOR)
    delay: float = 0.0

    def __post_init__(self):
        nonnegative("delay", self.delay, "s")

    def pack(self, P, I, seed: int, dt: float, Ts: float):
        from ehss.plant.rng import seed_state

        if self.delay > Ts * (1 + 1e-12):
            raise ParameterError(
                f"bench.delay = {self.delay!r} s exceeds the control period T_s = {Ts!r} s; "
                "use a delay of at most one sample", field="bench.delay", value=self.delay,
            )
        P[L.P_SENS_X : L.P_SENS_X + L.SENSOR_LEN] = self.displacement.to_array()
        P[L.P_SENS_P1 : L.P_SENS_P1 + L.SENSOR_LEN] = self.pressure_1.to_array()
        P[L.P_SENS_P2 : L.P_SENS_P2 + L.SENSOR_LEN] = self.pressure_2.to_array()
        I[L.I_SENSORS] = 1
        if self.actuator is not None:
            P[L.P_ACT : L.P_ACT + 4] = self.actuator.to_array()
            I[L.I_ACTUATOR] = 1
        P[L.P_DELAY] = self.delay
        I[L.I_DELAY] = int(round(self.delay / dt))
        for idx, stream in ((L.I_KEY_X, 1), (L.I_KEY_P1, 2), (L.I_KEY_P2, 3)):
            I[idx] = int(seed_state(seed, stream)[0].astype(np.int64))


__all__ = [
    "Actuator", "Bench", "EndStops", "Sensor", "SpoolDynamics", "TwoChamberParameters",
    "Friction", "HydraulicParameters", "Limits", "Mismatch", "Plant", "Uncertainty",
    "valve_flow", "valve_voltage",
]
