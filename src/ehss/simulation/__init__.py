"""Closed-loop simulation: scenarios, the compiled kernel, the single-run API, results."""

from ehss.simulation.result import SIGNAL_UNITS, Result, load_result
from ehss.simulation.scenario import InitialState, Scenario, SimSettings
from ehss.simulation.simulator import simulate

__all__ = [
    "SIGNAL_UNITS", "InitialState", "Result", "Scenario", "SimSettings", "load_result", "simulate",
]
