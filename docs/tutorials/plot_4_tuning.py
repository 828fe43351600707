"""
Tuning gains with optuna
========================

The paper gives the OCNCS's gains k_1, k_2, k_3 without saying how they were found. A ``tune``
study searches them with optuna (TPE or CMA-ES, seeded) for a weighted sum of metrics averaged
over a scenario set, subject to :math:`|z_1| < k_b` in every run and the valve voltage (4) staying
within +-u_max. Infeasible trials are penalised and never chosen. The result is a scenario
file with the best gains that ``ehss simulate`` runs.

Tiny here (two draws, a few trials, 0.3 s runs); ``examples/studies/tune.toml`` is the file
form (``ehss study run examples/studies/tune.toml --out DIR``).
"""

# %%
# The tuning problem
# ------------------
# The scenario set is two Monte Carlo draws of the true bulk modulus and damping around a
# scenario with three quarters of the paper's pressure disturbance Delta_2: at the paper's
# 2e9 Pa/s the OCNCS with its published gains already asks the valve for more than u_max at
# the disturbance's peaks (computed below), so a handful of trials finds nothing feasible.
# The gains are searched on log scales around the paper's simulation gains (k1 = 200,
# k2 = 2000, k3 = 200).
import json
import math
import tempfile
import tomllib
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import ehss
from ehss.study import Parameter, StudySpec
from ehss.study.tune import run_tune

#
# The plant starts moving with the reference (x2(0) = dy_d(0), x3(0) the pressure that holds
# that velocity against the damping): started at rest, every law asks the valve for more than
# +-u_max in the first milliseconds, and no trial would be feasible.
sim = ehss.SimSettings(duration=0.3, dt=2e-6, log_rate=1000.0)
p = ehss.HydraulicParameters.table1()
v0 = 2 * math.pi * 0.01 * 1.0  # dy_d(0) of 0.01 sin(2 pi t) [m/s]
base = ehss.paper_setup("OCNCS", sim=sim, derivative="simulink").replace(
    initial=ehss.InitialState(x2=v0, x3=p.B_p * v0 / p.A_p),
    uncertainty=ehss.Uncertainty(delta1=ehss.Sine(2.0, 1.0), delta2=ehss.Sine(1.5e9, 1.0)))


def demanded_voltage(r):
    """Peak |u| that the law's Q_L asks of the valve, the inverse of (4), unclamped [V]."""
    Q, pL = r["Q_L"], r["x3"]
    u = p.u_max * np.sqrt(p.dp_r / (p.p_s - np.sign(Q) * pL)) * Q / p.Q_r
    return float(np.abs(u).max())


for amp in (2.0e9, 1.5e9):
    sc = base.replace(uncertainty=ehss.Uncertainty(delta1=ehss.Sine(2.0, 1.0),
                                                   delta2=ehss.Sine(amp, 1.0)))
    print(f"Delta_2 amplitude {amp:.2g} Pa/s: the paper's gains ask for up to "
          f"{demanded_voltage(ehss.simulate(sc)):.2f} V (u_max = {p.u_max:g} V)")

spec = StudySpec(
    kind="tune",
    scenarios={"OCNCS": base.to_dict()},
    parameters=(Parameter("plant.mismatch.beta_e", dist="uniform", low=0.8, high=1.2),
                Parameter("plant.mismatch.B_p", dist="uniform", low=0.7, high=1.5)),
    n=2, seed=5, window=(0.1, 0.3), name="tutorial-tune",
    tune={"trials": 12, "sampler": "tpe", "objective": {"pe": 1.0, "rmse": 1.0},
          "gains": [{"path": "controller.k1", "low": 50.0, "high": 1000.0, "log": True},
                    {"path": "controller.k2", "low": 200.0, "high": 20000.0, "log": True},
                    {"path": "controller.k3", "low": 50.0, "high": 1000.0, "log": True}]},
)

# %%
# Run it
# ------
# Each trial runs the whole set in one :func:`ehss.simulate_batch` call. The folder gets
# ``tune.json`` (every trial), ``history.png`` and ``best.toml``.
out = Path(tempfile.mkdtemp(prefix="ehss-tune-"))
best_toml = run_tune(spec, out / "tune")
history = json.loads((out / "tune" / "tune.json").read_text())
trials = history["trials"]
for t in trials:
    gains = ", ".join(f"{k.split('.')[-1]} {v:7.1f}" for k, v in t["gains"].items())
    print(f"trial {t['trial']}: {gains}  objective {t['objective']:.3e}  "
          f"feasible {t['feasible']}")

# %%
# The history: the objective of each trial and the best feasible so far.
values = [t["objective"] for t in trials]
best_so_far = [min((v for v, t in zip(values[: i + 1], trials[: i + 1], strict=True)
                    if t["feasible"]), default=float("nan")) for i in range(len(values))]
fig, ax = plt.subplots(figsize=(6, 2.8))
ax.semilogy(values, "o", label="trial")
ax.semilogy(best_so_far, "-", label="best feasible so far")
ax.set_xlabel("trial")
ax.set_ylabel("objective [m]")
ax.legend(fontsize=8)
fig.tight_layout()

# %%
# The best gains as a scenario
# ----------------------------
# ``best.toml`` is the base scenario with the best gains; :meth:`ehss.Scenario.from_dict`
# reads it back. Against the paper's gains on the nominal scenario:
with open(best_toml, "rb") as fh:
    tuned = ehss.Scenario.from_dict(tomllib.load(fh))
c = tuned.controller
print(f"best gains: k1 = {c.k1:.1f}, k2 = {c.k2:.1f}, k3 = {c.k3:.1f}")
for label, sc in (("paper gains", base), ("tuned gains", tuned)):
    m = ehss.simulate(sc).metrics(window=(0.1, 0.3))
    print(f"{label}: PE {m['pe']:.3e} m, RMSE {m['rmse']:.3e} m")
