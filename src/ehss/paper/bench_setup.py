"""The SIMULATED bench of the paper's experimental study (Sect. 4.2, Tables 4-5, Figs 9-13).

This is not the paper's bench: it is the two-chamber plant driven through its servo valve, read
through the bench signal chain (Sect. 4.2) and controlled at T_s = 1 ms by the four
controllers with their *experimental* gains of Sect. 4 i-iv, each fed only by what the sensors
give (``feed='measured'``: x_1 and p_L from the sensors, x_2 by backward difference of x_1).

Bench uncertainties (defaults of :func:`bench_plant` / :func:`bench_signal_chain`, listed in
:data:`BENCH_UNCERTAINTIES` and written into every report):

* parameter mismatch (Remark 4: B_p, beta_e, C_il are estimates): true/nominal B_p x1.3,
  beta_e x0.85, C_il x2.0 (the controllers and the ESMO keep Table 1);
* friction F_F (Remark 4): Coulomb 150 N, static 250 N, Stribeck velocity 5 mm/s;
* load force F_L of the loading cylinder (Remark 4, "a 2 V control signal"): a constant
  800 N opposing force. The paper gives no force; 800 N is chosen so that the BC's mean error
  comes close to Table 5's -3.1e-4 m (a calibration against one published number, stated as such);
* sensor noise: displacement 5 um std (about 2.6 LSB of the 16-bit A/D over the +-50 mm span),
  chamber pressures 20 kPa std each; 4-20 mA -> 2-10 V -> 16-bit A/D as in Sect. 4.2;
* 12-bit D/A (+-10 V) in front of the valve;
* computation delay 0.2 ms (inside T_s = 1 ms);
* oil: 0.5 % entrained air (pressure-dependent bulk modulus) and a cavitation floor at the
  vapour pressure (:func:`bench_fluid`); cylinder end stops at +-stroke/2 (stroke V0/A_p);
* spool dynamics: second order, 1000 Hz, zeta 0.7. Measured (2 s runs, all other uncertainties
  on): with a 200 Hz or 400 Hz second-order spool (or a 300 Hz first-order one) the OCNCS and
  the ESMO-OCNCS violate k_b (their barrier loop with k_2 = 400 is faster than the spool);
  from 1000 Hz on they stay bounded (the OCNCS holds k_b; the ESMO-OCNCS still exceeds it in
  the start-up transient). 1000 Hz is therefore the slowest tested spool at which all four stay
  stable (no divergence, bounded error). The paper's valve is not named, so this is a modelling
  choice, not a fact;
* the ESMO steps at T_s by the semi-implicit discretisation of
  :func:`ehss.observers.esmo.esmo_discrete_step` (``sim.observer_discretisation``); with
  plain forward Euler the experimental gains (L_5 = 4e9) make it chatter and drift.

The study's own conditions (seeds, start perturbations, what counts as saturated) are here too,
so that the study (:mod:`ehss.paper.bench_study`) and its report
(:mod:`ehss.paper.bench_report`) read them from one place.
"""

from __future__ import annotations

from ehss.controllers import BC, OCNCS, RABC
from ehss.errors import ParameterError
from ehss.observers import ESMO
from ehss.paper.published import CONTROLLERS
from ehss.paper.scenarios import check_fields
from ehss.plant import (
    Bench,
    Fluid,
    Friction,
    Mismatch,
    Plant,
    SpoolDynamics,
    TwoChamberParameters,
    Uncertainty,
)
from ehss.plant.signal_chain import Sensor
from ehss.signals import Constant, Sine
from ehss.simulation.scenario import Scenario, SimSettings

__all__ = [
    "BENCH_UNCERTAINTIES", "CONTROLLERS", "EXTRA_KEYS", "EXTRA_LABELS", "PERTURBATIONS",
    "SATURATION_LEVEL", "SCATTER_NEGLIGIBLE", "SEEDS", "bench_fluid", "bench_plant",
    "bench_signal_chain", "experiment_setup",
]

KB = 0.001
TS = 1e-3
DT = 1e-4
LOAD_FORCE = 800.0  # [N], see the module docstring
DELAY = 2e-4  # [s]
#: The valve lands' orifice transition pressure of the bench's plant [Pa]: the regularisation
#: of :func:`ehss.plant.realistic.orifice_root` the bench keeps (the library's default is 1 Pa,
#: the textbook orifice to 4e-8). Why 1e4 Pa here: the bench's plant runs by RK4 at DT =
#: 1e-4 s, and a fully open land's pressure chain has the rate K a beta_e/V / (2 sqrt(dp))
#: (4.8e5/(2 sqrt(dp)) 1/s with the bench's parameters), beyond RK4's stability (2.8/DT) for
#: drops below 73 Pa; inside the band the cubic's rate is 1.25 (4.8e5)/sqrt(p_tr), times DT
#: 0.6 at 1e4 Pa (the step resolves every land at every drop) but 59 at 1 Pa (the step would
#: chatter within ~70 Pa of a zero drop). The band's 1e4 Pa is below the pressure sensors'
#: noise (P_NOISE = 2e4 Pa); its pressure error bound is in orifice_root.
TRANSITION_PRESSURE = 1e4
X_NOISE = 5e-6  # [m]
P_NOISE = 2e4  # [Pa]
AIR_FRACTION = 0.005  # entrained air at atmospheric pressure [-], see bench_fluid

#: The bench uncertainties and their magnitudes (what the reports list).
BENCH_UNCERTAINTIES = {
    "parameter_mismatch": {"B_p": 1.3, "beta_e": 0.85, "C_il": 2.0,
                           "note": "true/nominal factors (Remark 4); controllers keep Table 1"},
    "friction": {"coulomb_N": 150.0, "static_N": 250.0, "stribeck_velocity_m_s": 0.005},
    "load_force": {"F_L_N": LOAD_FORCE, "profile": "constant",
                   "note": "loading cylinder on a constant 2 V command (Remark 4); magnitude "
                           "chosen so that the BC's mean error is near Table 5"},
    "sensor_noise": {"displacement_std_m": X_NOISE, "pressure_std_Pa": P_NOISE,
                     "chain": "4-20 mA -> 2-10 V -> 16-bit A/D"},
    "actuator": {"dac_bits": 12, "range_V": [-10.0, 10.0]},
    "computation_delay_s": DELAY,
    "fluid": {"bulk_modulus": "entrained_air", "air_fraction": AIR_FRACTION,
              "cavitation": True, "vapour_pressure_Pa_abs": 2e3,
              "note": "isothermal entrained-air modulus; chambers held at or above vapour "
                      "pressure (cavity volume model)"},
    "cylinder": {"stroke_m": "V0/A_p = 0.101 (derived: half of each centred chamber volume "
                             "is dead volume)", "end_stops": "+-stroke/2, k = 1e8 N/m, "
                                                              "c = 1e4 N s/m"},
    "spool": {"order": 2, "bandwidth_hz": 1000.0, "zeta": 0.7,
              "note": "OCNCS/ESMO-OCNCS violate k_b with 200-400 Hz spools; 1000 Hz is the "
                      "slowest tested at which all four stay stable"},
}


def bench_fluid() -> Fluid:
    """The bench's oil: 0.5 % entrained air at atmospheric pressure and the cavitation floor.

    Chosen over the constant modulus because the bench runs where the constant modulus is
    least right: the sealed chamber of a reversal and the rebound from an end stop drive a
    chamber towards vacuum, where entrained air makes the oil far softer (and a constant
    modulus would let the pressure fall below absolute vacuum without the floor). 0.5 % is the
    lower half of the 0.5-2 % (sometimes quoted up to 5 %) of entrained air reported for
    industrial systems (Gholizadeh et al. 2011); at the bench's mid-supply pressure (4 MPa) it
    lowers the modulus by 2 %, within the mismatch the study already assumes."""
    return Fluid(bulk_modulus="entrained_air", air_fraction=AIR_FRACTION, cavitation=True)


def bench_plant(**overrides) -> Plant:
    """The two-chamber plant, valve input, with the bench's mismatch, friction, spool and oil
    (:func:`bench_fluid`); end stops at +-stroke/2 of the cylinder (the default)."""
    kw = dict(
        model="two_chamber", input="valve",
        mismatch=Mismatch(B_p=1.3, beta_e=0.85, C_il=2.0),
        friction=Friction(coulomb=150.0, static=250.0, stribeck_velocity=0.005),
        spool=SpoolDynamics(order=2, bandwidth_hz=1000.0, zeta=0.7),
        chambers=TwoChamberParameters(fluid=bench_fluid(),
                                      transition_pressure=TRANSITION_PRESSURE),
    )
    kw.update(overrides)
    return Plant(**kw)


def bench_signal_chain(*, x_noise: float = X_NOISE, p_noise: float = P_NOISE,
                       delay: float = DELAY) -> Bench:
    """Sensors (4-20 mA, 2-10 V, 16-bit A/D, seeded noise), 12-bit D/A and the delay."""
    return Bench(
        displacement=Sensor(lo=-0.05, hi=0.05, unit="m", noise_std=x_noise),
        pressure_1=Sensor(lo=0.0, hi=25e6, unit="Pa", noise_std=p_noise),
        pressure_2=Sensor(lo=0.0, hi=25e6, unit="Pa", noise_std=p_noise),
        delay=delay,
    )


def _controller(name: str, derivative: str, velocity_tau: float, esmo_feed: str = "measured"):
    opts = dict(feed="measured", kb=KB, derivative=derivative, velocity_tau=velocity_tau)
    if name.startswith("ESMO-"):  # Remark 6: measured + differentiated, or the ESMO's states
        opts["feed"] = esmo_feed
    if name == "BC":
        return BC.paper_experiment(**opts), None
    if name == "OCNCS":
        return OCNCS.paper_experiment(on_violation="record", **opts), None
    if name == "ESMO-RABC":
        return RABC.paper_experiment(**opts), ESMO.paper_experiment()
    if name == "ESMO-OCNCS":
        return (OCNCS.paper_experiment(use_estimates=True, on_violation="record", **opts),
                ESMO.paper_experiment())
    raise ParameterError(f"unknown controller {name!r}; choose one of {', '.join(CONTROLLERS)}",
                         field="controller", value=name)


def experiment_setup(name: str, *, duration: float = 5.0, seed: int = 0,
                     derivative: str = "analytic", velocity_tau: float = 0.0,
                     esmo_feed: str = "measured", **overrides) -> Scenario:
    """The simulated-bench scenario of controller ``name`` (one of
    :data:`~ehss.paper.published.CONTROLLERS`).

    ``esmo_feed`` is what the ESMO-based laws are fed (Remark 6): 'measured' (x1 and p_L from
    the sensors, x2 by differentiating x1, as the BC and the OCNCS) or 'observer' (the ESMO's
    estimates x_hat1..3); their Delta estimates come from the ESMO either way.

    ``overrides`` replace Scenario fields (``plant``, ``bench``, ``uncertainty``, ``sim``,
    ``controller``, ``observer``, ``reference``, ``initial``); any other key raises
    :class:`~ehss.errors.ParameterError` naming the valid ones.
    """
    check_fields(Scenario, overrides, "scenario", settings=False)
    ctrl, obs = _controller(name, derivative, velocity_tau, esmo_feed)
    kw = dict(
        controller=ctrl, observer=obs, plant=bench_plant(),
        uncertainty=Uncertainty(load_force=Constant(LOAD_FORCE)),
        reference=Sine(0.01, 1.0), bench=bench_signal_chain(),
        sim=SimSettings(duration=duration, dt=DT, mode="sampled", Ts=TS, log_rate=1000.0),
        name=name, seed=seed,
    )
    kw.update(overrides)
    return Scenario(**kw)


# ----------------------------------------------------------------------------- study
#: Noise seeds of the study (seeds ``seed .. seed + SEEDS - 1``).
SEEDS = 16
#: Start perturbations of x1 [m] for the numerical scatter (added to y_d(0), seed ``seed``).
PERTURBATIONS = (1e-9, -1e-9, 2e-9)
#: A row's numerical scatter is shown where its relative spread exceeds this.
SCATTER_NEGLIGIBLE = 1e-3
#: |u| at or above this share of u_max counts as saturated.
SATURATION_LEVEL = 0.999
#: Per-run values beyond Tables 4-5 (what each seed adds to the summary).
EXTRA_KEYS = ("saturation_share", "reversals_per_s", "kb_violations", "pe_true_x1",
              "rmse_true_x1")
EXTRA_LABELS = {"saturation_share": "share of samples with |u| >= 0.999 u_max",
                "reversals_per_s": "sign reversals of u per second",
                "kb_violations": "samples with |z1| >= k_b", "pe_true_x1": "PE of true x1 [m]",
                "rmse_true_x1": "RMSE of true x1 [m]"}
