"""Errors say what is wrong and name the field and value: invalid parameters and settings
(ParameterError), invalid configuration mappings (ConfigError), and runs that stop early
(DivergenceError / ConstraintViolationError carrying time, state and the partial Result).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import ehss
from ehss.controllers import BC, OCNCS, PID, RABC
from ehss.errors import ConfigError, EhssError, ParameterError
from ehss.observers import ESMO, ESO, ESMOSign
from ehss.paper.scenarios import paper_setup
from ehss.plant import HydraulicParameters, Limits, Mismatch, Plant
from ehss.signals import Chirp, Sine, Step
from ehss.simulation import InitialState, Scenario, SimSettings, simulate


def test_hierarchy():
    for cls in (ParameterError, ConfigError, ehss.SimulationError):
        assert issubclass(cls, EhssError)
    assert issubclass(ParameterError, ValueError) and issubclass(ConfigError, ValueError)
    assert issubclass(ehss.DivergenceError, ehss.SimulationError)
    assert issubclass(ehss.ConstraintViolationError, ehss.SimulationError)


# ----------------------------------------------------------------------------- parameters
def test_negative_mass():
    with pytest.raises(ParameterError, match=r"^m must be > 0 kg, got -1") as ei:
        HydraulicParameters(m=-1)
    assert ei.value.field == "m" and ei.value.value == -1


@pytest.mark.parametrize("name", ["A_p", "B_p", "V_t", "beta_e", "p_s", "Q_r"])
def test_nan_parameter(name):
    with pytest.raises(ParameterError, match=rf"^{name} must be finite, got nan") as ei:
        HydraulicParameters(**{name: float("nan")})
    assert ei.value.field == name and math.isnan(ei.value.value)


def test_leakage_may_be_zero_but_not_negative():
    assert HydraulicParameters(C_il=0.0).theta4 == 0.0
    with pytest.raises(ParameterError, match=r"C_il must be >= 0"):
        HydraulicParameters(C_il=-1e-13)


def test_non_numeric_parameter():
    # a string is read as a quantity with a unit (ehss.core.units): one that is none is
    # refused naming the field and what it takes
    with pytest.raises(ParameterError, match=r"beta_e: expected a number \[Pa\] or a quantity "
                                             r"such as '1 Pa', got 'stiff'"):
        HydraulicParameters(beta_e="stiff")
    with pytest.raises(ParameterError, match=r"beta_e must be a number, got \[1\]"):
        HydraulicParameters(beta_e=[1])


@pytest.mark.parametrize("kb", [0.0, -1e-3])
@pytest.mark.parametrize("cls", [OCNCS, BC, RABC, PID])
def test_kb_must_be_positive(cls, kb):
    with pytest.raises(ParameterError, match=rf"kb must be a finite number > 0 m, got {kb!r}"):
        cls(kb=kb)


def test_negative_gain_and_mismatch_factor():
    with pytest.raises(ParameterError, match=r"k2 must be > 0, got -5"):
        BC(k2=-5)
    with pytest.raises(ParameterError, match=r"L3 must be > 0"):
        ESMO(L3=0.0)
    with pytest.raises(ParameterError, match=r"omega_p must be > 0 rad/s"):
        ESO(omega_p=-1.0)
    with pytest.raises(ParameterError, match=r"mismatch\.beta_e must be > 0"):
        Mismatch(beta_e=0.0)


def test_ocncs_refuses_to_start_outside_the_barrier():
    sc = Scenario(controller=OCNCS(kb=0.001), initial=InitialState(x1=0.01),
                  sim=SimSettings(duration=0.01, dt=1e-6))
    with pytest.raises(ParameterError, match=r"0\.01\)? m is not below k_b = 0\.001 m") as ei:
        simulate(sc)
    assert ei.value.field == "initial.x1" and ei.value.value == 0.01
    assert "initial.x1" in str(ei.value) and "kb" in str(ei.value)
    # exactly on the bound is outside too (|z1| < k_b is required)
    with pytest.raises(ParameterError, match=r"not below k_b"):
        simulate(sc.replace(initial=InitialState(x1=0.001)))
    # the non-barrier laws start anywhere
    assert simulate(sc.replace(controller=BC())).status == "ok"


def test_barrier_start_message_shows_plain_numbers():
    sc = Scenario(controller=OCNCS(kb=0.001), initial=InitialState(x1=0.01),
                  sim=SimSettings(duration=0.01, dt=1e-6))
    with pytest.raises(ParameterError) as ei:
        simulate(sc)
    assert "np.float64" not in str(ei.value)
    assert "|0.01 - 0.0| = 0.01 m is not below k_b = 0.001 m" in str(ei.value)


@pytest.mark.parametrize("dt", [0.0, -1e-6])
def test_dt_must_be_positive(dt):
    with pytest.raises(ParameterError, match=rf"dt must be > 0 s, got {dt!r}"):
        SimSettings(dt=dt)


def test_sampled_period_must_be_a_multiple_of_dt():
    with pytest.raises(ParameterError, match=r"Ts = 0\.001 s is not a whole multiple of "
                       r"dt = 0\.0003 s; choose dt = Ts/n") as ei:
        SimSettings(mode="sampled", dt=3e-4, Ts=1e-3)
    assert ei.value.field == "Ts"
    # the suggestion is a valid choice
    suggestion = float(str(ei.value).rsplit("dt = ", 1)[1])
    assert SimSettings(mode="sampled", dt=suggestion, Ts=1e-3).steps_per_sample == 4
    with pytest.raises(ParameterError, match=r"mode 'sampled' needs Ts"):
        SimSettings(mode="sampled", dt=1e-4)


def test_unknown_choices_name_the_options():
    with pytest.raises(ParameterError, match=r"derivative must be one of 'analytic', "
                       r"'numeric', 'filter', 'simulink'; got 'spline'"):
        BC(derivative="spline")
    with pytest.raises(ParameterError, match=r"feed must be one of .*; got 'psychic'"):
        OCNCS(feed="psychic")
    with pytest.raises(ParameterError, match=r"signs must be one of 'corrected', 'paper'"):
        ESMOSign(signs="printed")
    with pytest.raises(ParameterError, match=r"on_violation must be one of 'raise', 'record'"):
        OCNCS(on_violation="ignore")
    with pytest.raises(ParameterError, match=r"mode must be one of 'continuous', 'sampled'"):
        SimSettings(mode="hybrid")
    with pytest.raises(ParameterError, match=r"input must be one of 'flow', 'valve'"):
        Plant(input="voltage")
    with pytest.raises(ParameterError, match=r"unknown controller 'LQR'; choose one of BC"):
        paper_setup("LQR")


def test_use_estimates_without_observer():
    with pytest.raises(ParameterError, match=r"OCNCS has use_estimates=True but the scenario "
                       r"has no observer") as ei:
        Scenario(controller=OCNCS(use_estimates=True))
    assert ei.value.field == "observer"
    with pytest.raises(ParameterError, match=r"RABC has use_estimates=True"):
        Scenario(controller=RABC())  # the RABC compensates by default
    with pytest.raises(ParameterError, match=r"feed='observer' needs an observer"):
        Scenario(controller=BC(feed="observer"))


def test_reference_must_be_smooth():
    for bad in (Step(0.01, 0.1), Chirp(0.01, 1.0, 5.0, 1.0)):
        with pytest.raises(ParameterError, match=r"reference must be smooth .*Assumption 1"):
            Scenario(reference=bad)


def test_misspelled_option_is_rejected():
    with pytest.raises(TypeError, match=r"unexpected keyword argument 'k_1'"):
        BC(k_1=100.0)
    with pytest.raises(ParameterError, match=r"unknown parameter\(s\) \['mass'\]"):
        HydraulicParameters().scaled(mass=2.0)
    with pytest.raises(ParameterError, match=r"use_estimates must be true or false, got 1"):
        OCNCS(use_estimates=1)


# ----------------------------------------------------------------------------- configuration
def test_config_errors_name_the_path():
    good = paper_setup("ESMO-OCNCS").to_dict()
    bad = dict(good, controller=dict(good["controller"], k9=1.0))
    with pytest.raises(ConfigError, match=r"scenario\.controller\.k9: unknown field") as ei:
        Scenario.from_dict(bad)
    assert ei.value.path == "scenario.controller.k9"
    bad = dict(good, controller=dict(good["controller"], type="LQR"))
    with pytest.raises(ConfigError, match=r"scenario\.controller\.type: unknown 'LQR'"):
        Scenario.from_dict(bad)
    bad = dict(good, sim=dict(good["sim"], dt="fast"))
    with pytest.raises(ConfigError, match=r"scenario\.sim\.dt: expected float, got 'fast'"):
        Scenario.from_dict(bad)
    bad = dict(good, controller=dict(good["controller"], k1=-200.0))
    with pytest.raises(ConfigError, match=r"scenario\.controller\.k1: k1 must be > 0") as ei:
        Scenario.from_dict(bad)
    assert ei.value.path == "scenario.controller.k1"
    bad = dict(good, plant=dict(good["plant"], params=dict(good["plant"]["params"], m=-1.0)))
    with pytest.raises(ConfigError, match=r"scenario\.plant\.params\.m: m must be > 0 kg"):
        Scenario.from_dict(bad)


# ----------------------------------------------------------------------------- divergence
def test_printed_bc_signs_diverge_with_the_partial_result():
    sc = paper_setup("BC", sim=SimSettings(duration=0.5, dt=1e-6), signs="paper")
    with pytest.raises(ehss.DivergenceError, match=r"physical limits \(plant\.limits\)") as ei:
        simulate(sc)
    e = ei.value
    # measured: stops at t = 18.5 ms with |x2| beyond the 10 m/s limit
    assert 0.0 < e.time < 0.1
    assert abs(e.state["x2"]) > 10.0 or abs(e.state["x3"]) > 1e9 or abs(e.state["x1"]) > 1.0
    r = e.result
    assert r.status == "diverged" and r.message == str(e)
    assert len(r) >= 2 and r.t[-1] <= e.time
    assert np.all(np.isfinite(r["x1"]))
    assert f"{len(r)} logged samples" in str(e)


def test_tight_limits_stop_a_stable_run():
    # y_d = 0.01 sin(2 pi t) needs 0.063 m/s; a 0.02 m/s velocity limit stops the run
    sc = Scenario(controller=BC(), plant=Plant(limits=Limits(velocity=0.02)),
                  sim=SimSettings(duration=0.2, dt=1e-6))
    with pytest.raises(ehss.DivergenceError) as ei:
        simulate(sc)
    e = ei.value
    assert 0.0 < e.time < 0.2
    assert abs(e.state["x2"]) > 0.02
    assert e.result.status == "diverged"
    with pytest.raises(ParameterError, match=r"limits\.velocity must be > 0 m/s"):
        Limits(velocity=0.0)


def test_simulate_rejects_non_scenarios():
    with pytest.raises(ParameterError, match=r"simulate\(\) expects a Scenario"):
        simulate(dataclasses.asdict(SimSettings()))
    with pytest.raises(ParameterError, match=r"controller must be a Controller"):
        Scenario(controller="BC")
    with pytest.raises(ParameterError, match=r"Sine\.frequency must be >= 0 Hz"):
        Sine(1.0, -1.0)
