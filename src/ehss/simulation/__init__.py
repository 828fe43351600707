"""Closed-loop simulation: scenarios, the compiled kernel, the single-run API, results."""

from ehss.simulation.batch import simulate_batch
from ehss.simulation.batch_store import load_batch, load_metrics
from ehss.simulation.family import explain
from ehss.simulation.law_pointer import dev_laws
from ehss.simulation.result import SIGNAL_UNITS, Result, load_result
from ehss.simulation.scenario import InitialState, Scenario, SimSettings
from ehss.simulation.simulator import debug, simulate

__all__ = [
    "SIGNAL_UNITS", "InitialState", "Result", "Scenario", "SimSettings", "debug", "dev_laws",
    "explain",
    "load_batch",
    "load_metrics", "load_result", "simulate", "simulate_batch",
]
