"""ehss: electro-hydraulic servo systems toolkit.

Model the actuator (Table 1, (3)-(5)), estimate its states and lumped uncertainties (ESMO (8),
(29)/(57), linear ESO), control it (BC, OCNCS (31), ESMO-RABC (57)-(58), PID), simulate, score
(Tables 2-3 metrics) and reproduce the paper's study.

>>> import ehss
>>> result = ehss.simulate(ehss.paper_setup("ESMO-OCNCS", sim=ehss.SimSettings(duration=0.1)))
>>> result.status
'ok'
"""

import ehss.core.jit  # noqa: F401  (first: sets the compiled-code cache before any law is defined)
from ehss._version import __version__
from ehss.controllers import BC, OCNCS, PID, RABC
from ehss.errors import (
    ConfigError,
    ConstraintViolationError,
    DivergenceError,
    EhssError,
    ParameterError,
    SimulationError,
)
from ehss.metrics import compute_metrics
from ehss.observers import ESMO, ESO, ESMOSign
from ehss.paper.published import CONTROLLERS, PAPER_TABLES
from ehss.paper.scenarios import paper_setup
from ehss.plant import Friction, HydraulicParameters, Limits, Mismatch, Plant, Uncertainty
from ehss.signals import BandLimitedNoise, Chirp, Constant, Ramp, Signal, Sine, Step
from ehss.simulation import (
    InitialState,
    Result,
    Scenario,
    SimSettings,
    debug,
    dev_laws,
    load_batch,
    load_metrics,
    load_result,
    simulate,
    simulate_batch,
)
from ehss.study import load_study

__all__ = [
    "BC", "CONTROLLERS", "ESMO", "ESO", "OCNCS", "PAPER_TABLES", "PID", "RABC",
    "BandLimitedNoise", "Chirp", "ConfigError", "Constant", "ConstraintViolationError",
    "DivergenceError", "ESMOSign", "EhssError", "Friction", "HydraulicParameters",
    "InitialState", "Limits", "Mismatch", "ParameterError", "Plant", "Ramp", "Result",
    "Scenario", "Signal", "SimSettings", "simulate", "Sine", "SimulationError", "Step",
    "Uncertainty", "__version__", "compute_metrics", "load_batch", "load_metrics", "load_result",
    "load_study",
    "debug", "dev_laws", "paper_setup", "simulate_batch",
]
