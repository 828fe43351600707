"""The EHSS plant: parameters (Table 1), the load-pressure model (5), the valve pair (3)-(4) and
the uncertainty sources, plus bench-realism pieces (signal chain, two-chamber model)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ehss.core.slots import Slot, codes, declare
from ehss.core.units import to_si_fields
from ehss.core.validate import choice, nonnegative, positive
from ehss.errors import ParameterError
from ehss.plant.model import DESIGN_P
from ehss.plant.parameters import HydraulicParameters
from ehss.plant.realistic import (
    P_ATM,
    EndStops,
    Fluid,
    Friction,
    SpoolDynamics,
    TwoChamberParameters,
)
from ehss.plant.signal_chain import (
    ACTUATOR_SLOTS,
    BENCH_DISPLACEMENT_SENSOR,
    BENCH_PRESSURE_SENSOR_P1,
    BENCH_PRESSURE_SENSOR_P2,
    BENCH_VALVE_ACTUATOR,
    SENSOR_SLOTS,
    Actuator,
    Sensor,
)
from ehss.plant.valve import valve_flow, valve_voltage
from ehss.signals import (
    CHANNEL_UNITS,
    SIG_DELTA1,
    SIG_DELTA2,
    SIG_FL,
    SIG_MU,
    Signal,
    as_signal,
)

# ----------------------------------------------------------------------------- slots
#: The true plant's parameters, as :meth:`Plant.pack` writes them (the laws read them at the
#: ``ehss.core.layout.P_*`` constants generated from these names).
PLANT_P = declare("P", "plant", "plant", (
    Slot("th1", "m/(s^2 Pa)", "theta_1 = A_p/m of (5), true plant"),
    Slot("th2", "1/s", "theta_2 = B_p/m of (5), true plant"),
    Slot("th3", "Pa/m", "theta_3 = 4 beta_e A_p/V_t of (5), true plant"),
    Slot("th4", "1/s", "theta_4 = 4 beta_e C_tl/V_t of (5), true plant"),
    Slot("th5", "Pa s/m^3", "theta_5 = 4 beta_e/V_t of (5), true plant"),
    Slot("mass", "kg", "true load mass m"),
    Slot("ap", "m^2", "true effective area A_p"),
    Slot("ps", "Pa", "supply pressure p_s"),
    Slot("qr", "m^3/s", "rated flow Q_r"),
    Slot("umax", "V", "maximum control voltage u_max"),
    Slot("dpr", "Pa", "rated valve pressure drop Delta p_r"),
    Slot("fc", "N", "Coulomb friction force F_c"),
    Slot("fv", "N s/m", "viscous friction coefficient (beyond B_p)"),
    Slot("fvs", "m/s", "velocity scale of the smoothed Coulomb sign tanh(v/v_s)"),
    Slot("x1lim", "m", "|x1| limit (stroke)"),
    Slot("x2lim", "m/s", "|x2| limit"),
    Slot("x3lim", "Pa", "|x3| limit"),
    Slot("beta", "Pa", "true effective bulk modulus beta_e (two-chamber model)"),
    Slot("cil", "m^3/(s Pa)", "true internal leakage C_il (two-chamber model)"),
    Slot("v0", "m^3", "chamber volume at the centred rod V_0"),
    Slot("pr", "Pa", "return pressure p_r"),
    Slot("cel", "m^3/(s Pa)", "external leakage C_el"),
    Slot("kq", "m^3/(s V Pa^0.5)", "valve gain K_q = Q_r/(u_max sqrt(dp_r)) of the true valve"),
    Slot("sp_tau", "s", "spool: first-order time constant"),
    Slot("sp_w", "rad/s", "spool: second-order natural frequency"),
    Slot("sp_z", "-", "spool: second-order damping"),
    Slot("fs", "N", "static (breakaway) friction force F_s"),
    Slot("fsv", "m/s", "Stribeck velocity v_s"),
    Slot("xmin", "m", "end stop at the retracted end"),
    Slot("xmax", "m", "end stop at the extended end"),
    Slot("kstop", "N/m", "end-stop stiffness"),
    Slot("cstop", "N s/m", "end-stop damping"),
    Slot("sp_umax", "V", "spool: saturation of the opening (SpoolDynamics.u_max)"),
    Slot("ptr", "Pa", "valve lands: transition pressure of the regularised orifice root"),
    Slot("ulap", "V", "valve lands: underlap (0: zero-lap)"),
    Slot("air", "-", "entrained air volume fraction at atmospheric pressure"),
    Slot("patm", "Pa", "atmospheric pressure (the plant's pressures are gauge)"),
    Slot("pvap", "Pa", "cavitation floor: the vapour pressure, gauge"),
))

#: The true plant's switches.
PLANT_I = declare("I", "plant", "plant", (
    Slot("valve", "", "0: the plant input is Q_L; 1: the valve voltage through (3)-(4)"),
    Slot("friction", "", "1: friction F_F enters the true plant"),
    Slot("plant", "", "PLANT_LOAD_PRESSURE (5) or PLANT_TWO_CHAMBER"),
    Slot("spool", "", "0: no spool dynamics; 1 or 2: first/second-order spool"),
    Slot("endstop", "", "1: end stops at the stroke limits"),
    Slot("fluid", "", "two-chamber bulk modulus: 0 constant beta_e, 1 entrained air"),
    Slot("cavitation", "", "1: chambers held at or above the vapour pressure"),
))
PLANT_LOAD_PRESSURE, PLANT_TWO_CHAMBER = codes("plant_model", ("load_pressure", "two_chamber"))

#: The bench's signal chain (:class:`Bench`): three sensors (:data:`SENSOR_SLOTS` each), the
#: valve command's D/A and amplifier, the computation delay.
BENCH_P = declare("P", "bench", "bench", tuple(
    Slot(f"sens_{which}_{s.name}", s.unit, f"{which} sensor: {s.doc}")
    for which in ("x", "p1", "p2") for s in SENSOR_SLOTS
) + tuple(Slot(f"act_{s.name}", s.unit, s.doc) for s in ACTUATOR_SLOTS) + (
    Slot("delay", "s", "computation delay of the sampled controller"),
))
BENCH_I = declare("I", "bench", "bench", (
    Slot("sensors", "", "1: sampled measurements go through the sensor chain"),
    Slot("actuator", "", "1: the command goes through the D/A (sampled mode)"),
    Slot("delay", "", "computation delay in integration steps (sampled mode, 0..m)"),
    Slot("key_x", "", "noise key of the displacement sensor (counter-based RNG)"),
    Slot("key_p1", "", "noise key of the chamber-1 pressure sensor"),
    Slot("key_p2", "", "noise key of the chamber-2 pressure sensor"),
))
_PA, _IA, _DA, _BP, _BI = PLANT_P.at, PLANT_I.at, DESIGN_P.at, BENCH_P.at, BENCH_I.at

MISMATCH_FIELDS = ("B_p", "beta_e", "C_il", "m", "A_p", "V_t")


@dataclass(frozen=True)
class Mismatch:
    """Factors true/nominal per parameter: the true plant uses ``nominal * factor`` while the
    controller and observer keep the nominal model (Sect. 2, Remark 4).

    Parameters
    ----------
    B_p, beta_e, C_il, m, A_p, V_t : float
        True/nominal factor of that parameter of :class:`HydraulicParameters` (> 0; 1: the
        true plant has the nominal value).
    """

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
    """Physical limits beyond which a run is stopped as diverged.

    ``stroke`` bounds |x1| [m]; ``None`` (the default) means the cylinder's stroke for the
    two-chamber model (the rod half a stroke past its end stop has broken through it) and 1 m
    for the load-pressure model (5), which has no geometry.

    Parameters
    ----------
    stroke : float or None
        Largest |x1| [m] before the run stops as diverged (``None``: see above).
    velocity : float
        Largest |x2| [m/s].
    pressure : float
        Largest |x3| = |p_L| [Pa].
    """

    stroke: float | None = None  # |x1| [m]
    velocity: float = 10.0  # |x2| [m/s]
    pressure: float = 1.0e9  # |x3| [Pa]

    def __post_init__(self):
        to_si_fields(self, {"stroke": "m", "velocity": "m/s", "pressure": "Pa"})
        if self.stroke is not None:
            positive("limits.stroke", self.stroke, "m")
        positive("limits.velocity", self.velocity, "m/s")
        positive("limits.pressure", self.pressure, "Pa")


@dataclass(frozen=True)
class Uncertainty:
    """Uncertainty sources of (5), each optional and composable (sums of signal terms).

    delta1 [m/s^2] and delta2 [Pa/s] are injected directly as the lumped Delta_1, Delta_2 (the
    paper's simulation: ``Sine(2, 1)`` and ``Sine(2e9, 1)``); load_force F_L [N] and mu [m/s^2]
    enter (1)/(5) physically; friction and parameter mismatch are part of :class:`Plant`.

    Parameters
    ----------
    delta1 : Signal
        Lumped uncertainty Delta_1 of (5) [m/s^2], injected directly.
    delta2 : Signal
        Lumped uncertainty Delta_2 of (5) [Pa/s], injected directly.
    load_force : Signal
        External load force F_L of (1) [N] (enters Delta_1 of (5) as -F_L/m).
    mu : Signal
        Structural vibration and unmodelled characteristics mu of (5) [m/s^2] (part of
        Delta_1).
    """

    delta1: Signal = field(default_factory=Signal)
    delta2: Signal = field(default_factory=Signal)
    load_force: Signal = field(default_factory=Signal)
    mu: Signal = field(default_factory=Signal)

    def __post_init__(self):
        for n in ("delta1", "delta2", "load_force", "mu"):  # levels with units: to SI
            object.__setattr__(self, n, as_signal(getattr(self, n), CHANNEL_UNITS[n], n))

    def rows(self):
        return (
            self.delta1.rows(SIG_DELTA1)
            + self.delta2.rows(SIG_DELTA2)
            + self.load_force.rows(SIG_FL)
            + self.mu.rows(SIG_MU)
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
        Stiff spring-dampers at the stroke limits. ``None``: for the two-chamber model, hard
        stops at +-stroke/2 of the cylinder (:meth:`TwoChamberParameters.resolved_stroke`,
        :meth:`EndStops.from_stroke`) unless ``chambers.end_stops`` is False; none for the
        load-pressure model (5). See :attr:`resolved_end_stops`.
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

    @property
    def stroke(self) -> float | None:
        """The cylinder's stroke [m] (two-chamber model), None for the load-pressure model."""
        if self.model != "two_chamber":
            return None
        t = self.true_params
        return self.chambers.resolved_stroke(t.V_t, t.A_p)

    @property
    def resolved_end_stops(self) -> EndStops | None:
        """The end stops the plant runs with (see ``end_stops``)."""
        if self.end_stops is not None:
            return self.end_stops
        if self.model == "two_chamber" and self.chambers.end_stops:
            return EndStops.from_stroke(self.stroke)
        return None

    @property
    def resolved_stroke_limit(self) -> float:
        """|x1| beyond which a run is stopped as diverged [m] (see :class:`Limits`)."""
        if self.limits.stroke is not None:
            return self.limits.stroke
        return self.stroke if self.model == "two_chamber" else 1.0

    def initial_pressures(self, p_L: float) -> tuple[float, float]:
        """Chamber pressures that realise p_L around mid supply: p1,2 = (p_s + p_r +- p_L)/2."""
        ps = self.true_params.p_s
        pr = self.chambers.p_r
        return 0.5 * (ps + pr + p_L), 0.5 * (ps + pr - p_L)

    def pack(self, P, I):
        true = self.true_params
        nom = self.params
        P[_PA.th1 : _PA.th5 + 1] = true.thetas
        P[_DA.m_th1 : _DA.m_th5 + 1] = nom.thetas
        P[_PA.mass] = true.m
        P[_PA.ap] = true.A_p
        P[_PA.ps] = true.p_s
        P[_PA.qr] = true.Q_r
        P[_PA.umax] = true.u_max
        P[_PA.dpr] = true.dp_r
        P[_PA.beta] = true.beta_e
        P[_PA.cil] = true.C_il
        P[_PA.kq] = true.valve_gain
        P[_PA.v0] = self.chambers.resolved_V0(true.V_t)
        P[_PA.pr] = self.chambers.p_r
        P[_PA.cel] = self.chambers.C_el
        fr = self.friction
        if fr is not None:
            P[_PA.fc] = fr.coulomb
            P[_PA.fs] = fr.static
            P[_PA.fsv] = fr.stribeck_velocity
            P[_PA.fv] = fr.viscous
            P[_PA.fvs] = fr.smoothing_velocity
        I[_IA.friction] = int(fr is not None)
        if self.spool is not None:
            P[_PA.sp_tau] = self.spool.tau
            P[_PA.sp_w] = self.spool.omega
            P[_PA.sp_z] = self.spool.zeta
            P[_PA.sp_umax] = self.spool.u_max
            I[_IA.spool] = int(self.spool.order)
        ch = self.chambers
        P[_PA.ptr] = ch.transition_pressure
        P[_PA.ulap] = ch.underlap
        P[_PA.air] = ch.fluid.air_fraction
        P[_PA.patm] = P_ATM
        P[_PA.pvap] = ch.fluid.floor_gauge
        I[_IA.fluid] = int(ch.fluid.bulk_modulus == "entrained_air")
        I[_IA.cavitation] = int(ch.fluid.cavitation)
        e = self.resolved_end_stops
        if e is not None:
            P[_PA.xmin], P[_PA.xmax] = e.x_min, e.x_max
            P[_PA.kstop], P[_PA.cstop] = e.stiffness, e.damping
            I[_IA.endstop] = 1
        P[_PA.x1lim] = self.resolved_stroke_limit
        P[_PA.x2lim] = self.limits.velocity
        P[_PA.x3lim] = self.limits.pressure
        I[_IA.valve] = 1 if self.input == "valve" else 0
        I[_IA.plant] = PLANT_TWO_CHAMBER if self.model == "two_chamber" else 0


@dataclass(frozen=True)
class Bench:
    """The bench's signal chain for sampled-data runs (Sect. 4.2): the displacement and the two
    pressure sensors (4-20 mA, 2-10 V, 16-bit A/D), the valve command through the 12-bit D/A
    (+-10 V, -40..40 mA), and the controller's computation delay (0 <= delay <= T_s). Sensor
    noise is drawn from the scenario's seed.

    Parameters
    ----------
    displacement : Sensor
        The displacement transmitter and its A/D channel (x1).
    pressure_1, pressure_2 : Sensor
        The chamber pressure transmitters and their A/D channels (p1, p2; p_L = p1 - p2).
    actuator : Actuator or None
        The valve command's D/A and current amplifier (``None``: the command reaches the valve
        exactly).
    delay : float
        Computation delay of the controller [s], 0 <= delay <= T_s.
    """

    displacement: Sensor = field(default_factory=lambda: BENCH_DISPLACEMENT_SENSOR)
    pressure_1: Sensor = field(default_factory=lambda: BENCH_PRESSURE_SENSOR_P1)
    pressure_2: Sensor = field(default_factory=lambda: BENCH_PRESSURE_SENSOR_P2)
    actuator: Actuator | None = field(default_factory=lambda: BENCH_VALVE_ACTUATOR)
    delay: float = 0.0

    def __post_init__(self):
        to_si_fields(self, {"delay": "s"})
        nonnegative("delay", self.delay, "s")

    def pack(self, P, I, seed: int, dt: float, Ts: float):
        from ehss.plant.rng import seed_state

        if self.delay > Ts * (1 + 1e-12):
            raise ParameterError(
                f"bench.delay = {self.delay!r} s exceeds the control period T_s = {Ts!r} s; "
                "use a delay of at most one sample", field="bench.delay", value=self.delay,
            )
        P[_BP.sens_x_lo : _BP.sens_x_lo + len(SENSOR_SLOTS)] = self.displacement.to_array()
        P[_BP.sens_p1_lo : _BP.sens_p1_lo + len(SENSOR_SLOTS)] = self.pressure_1.to_array()
        P[_BP.sens_p2_lo : _BP.sens_p2_lo + len(SENSOR_SLOTS)] = self.pressure_2.to_array()
        I[_BI.sensors] = 1
        if self.actuator is not None:
            P[_BP.act_dac_vmin : _BP.act_dac_vmin + len(ACTUATOR_SLOTS)] = self.actuator.to_array()
            I[_BI.actuator] = 1
        P[_BP.delay] = self.delay
        I[_BI.delay] = int(round(self.delay / dt))
        for idx, stream in ((_BI.key_x, 1), (_BI.key_p1, 2), (_BI.key_p2, 3)):
            I[idx] = int(seed_state(seed, stream)[0].astype(np.int64))


__all__ = [
    "Actuator", "Bench", "EndStops", "Fluid", "Sensor", "SpoolDynamics", "TwoChamberParameters",
    "Friction", "HydraulicParameters", "Limits", "Mismatch", "Plant", "Uncertainty",
    "valve_flow", "valve_voltage",
]
