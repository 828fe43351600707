"""
Your own controller as a plug-in
================================

A controller of your own is one file of your code: nothing in ehss is edited. It declares its
parameters by name with units, defaults and checks, writes its law as a compiled function of
one record (the loop's context ``c``), and registers a frozen dataclass whose fields are made
from those declarations. ehss then compiles a copy of its closed loop with the law inlined, so
``simulate``, ``simulate_batch``, the sampled real-time controller and TOML files run it like a
built-in law. The full contract is in :doc:`/explanations/plugins`.

This tutorial writes a PD-plus-feedforward position law on the flow Q_L, step by step, runs it
against the paper's OCNCS, and shows the debugging path.
"""

# %%
# Step 1: declare the parameters
# ------------------------------
# Each :class:`ehss.plugins.Slot` is one parameter with its unit, meaning, default and check.
# ``controller_params`` reserves their places in the parameter vector ``P``; ``GAINS.at``
# holds their offsets, which the compiled law reads as constants. ``controller_terms``
# declares signals the law writes into the log.
from dataclasses import dataclass
from typing import ClassVar

import matplotlib.pyplot as plt

import ehss
import ehss.plugins as pl

GAINS = pl.controller_params("TutorialPD", [
    pl.Slot("kp", "1/s", "position gain: the velocity demanded per metre of error",
            default=200.0, check="positive"),
    pl.Slot("kf", "", "share of the reference velocity fed forward", default=1.0,
            check="nonnegative"),
    pl.Slot("kc", "m^3/(s Pa)", "pressure feedback: damps the oil column's resonance",
            default=3.0e-11, check="nonnegative"),
])
TERMS = pl.controller_terms("TutorialPD", [pl.Slot("v_cmd", "m/s", "demanded velocity")])
G, T, R = GAINS.at, TERMS.at, pl.REF

# %%
# Step 2: write the law
# ---------------------
# The law is a function of the loop's record ``c`` (:class:`ehss.plugins.Context`): ``c.x``
# holds the fed signals (``x1`` [m], ``x2`` [m/s], ``x3`` [Pa]), ``c.ref`` the reference and
# its derivatives at the offsets ``pl.REF``, ``c.P`` the parameters, ``c.aux`` the terms it
# writes. It returns the load flow Q_L [m^3/s]. ``@pl.law`` compiles it to be inlined into the
# loop, as the built-in laws are. Here: demand a velocity v and deliver the flow
# Q_L = A_p v, the piston area read off the nominal design model (5) as theta_3 / theta_5,
# less a pressure feedback k_c x_3 that damps the lightly damped oil column (a flow law
# without it rings at the hydraulic natural frequency and has a small gain margin, computed
# in :doc:`plot_7_python_control`).
D = pl.DESIGN


@pl.law
def tutorial_pd(c):
    P, sv = c.P, c.ref
    e = c.x.x1 - sv[R.yd]
    v = P[G.kf] * sv[R.dyd] - P[G.kp] * e
    A_p = P[D.m_th3] / P[D.m_th5]  # theta_3 / theta_5 = A_p (5)
    c.aux[pl.TERMS.z1], c.aux[T.v_cmd] = e, v
    Q = A_p * v - P[G.kc] * c.x.x3
    c.aux[pl.TERMS.Q_cmd] = Q
    return Q


# %%
# Step 3: register the dataclass
# ------------------------------
# The fields are made from the declarations (``GAINS.field``), so the default and the check
# are written once; the class attributes name the law, its parameters and its terms.
@pl.register_controller
@dataclass(frozen=True)
class TutorialPD(pl.Controller):
    kp: float = GAINS.field("kp")
    kf: float = GAINS.field("kf")
    kc: float = GAINS.field("kc")
    type_name: ClassVar[str] = "TutorialPD"
    params: ClassVar = GAINS
    terms: ClassVar = TERMS
    law: ClassVar = tutorial_pd


# %%
# Step 4: run it
# --------------
# The first run compiles the loop with the law inlined (cached on disk afterwards). The law is
# scored against the paper's OCNCS on the paper's conditions; ``result["v_cmd"]`` is the
# declared term, logged with its unit.
sim = ehss.SimSettings(duration=1.0, dt=1e-6, log_rate=2000.0)
base = ehss.paper_setup("OCNCS", sim=sim)
mine = base.replace(controller=TutorialPD(kp=100.0), name="TutorialPD")
results = {"OCNCS": ehss.simulate(base), "TutorialPD": ehss.simulate(mine)}
for name, r in results.items():
    m = r.metrics()
    print(f"{name:10s}  PE {m['pe']:.3e} m  RMSE {m['rmse']:.3e} m  status {r.status}")
print("v_cmd is logged in", results["TutorialPD"].units["v_cmd"])

fig, ax = plt.subplots(figsize=(7, 3))
for name, r in results.items():
    ax.plot(r.t, 1e3 * r["z1"], label=name)
ax.set_xlabel("t [s]")
ax.set_ylabel("z1 [mm]")
ax.legend()
fig.tight_layout()

# %%
# The declared checks guard every field: a negative gain is refused with the field's name
# before anything is compiled or run.
try:
    TutorialPD(kp=-1.0)
except ehss.ParameterError as exc:
    print("refused:", exc)

# %%
# Debugging path
# --------------
# 1. **Validation first.** Every slot's ``check`` runs when the dataclass is built; a
#    scenario that cannot run (``use_estimates=True`` without an observer, ...) raises
#    :class:`ehss.ParameterError` naming the field.
# 2. **Look at what is compiled.** :func:`ehss.simulation.explain` (``ehss explain
#    CONFIG.toml`` on a file) prints the dispatch the loop calls, generated as Python source
#    from the registries: your law is one branch of it.
print("\n".join(ehss.simulation.explain(mine).splitlines()[:6]))

# %%
# 3. **Log what the law computes.** A term declared with ``controller_terms`` and written to
#    ``c.aux`` is a signal of the result, with its unit: plot it beside ``z1`` and ``u``.
# 4. **Evaluate the closed loop from Python.**
#    :func:`ehss.simulation.family.closed_loop_function` returns the compiled right-hand side
#    as ``f(t, x)``, so one state's derivative can be inspected, or the loop handed to
#    ``scipy.integrate.solve_ivp``.
from ehss.simulation.family import closed_loop_function  # noqa: E402

f, x0, n = closed_loop_function(mine)
print(f"{n} integrated states; x2-dot at t = 0: {f(0.0, x0)[1]:.4g} m/s^2")

# %%
# 5. **Step through the law in Python.** ``NUMBA_DISABLE_JIT=1 python my_script.py`` runs
#    every law as plain Python (slowly), so ``breakpoint()`` and ``print`` work inside it.
# 6. **Run it elsewhere unchanged.** The same class runs in ``simulate_batch`` and, in
#    sampled mode, in :class:`ehss.realtime.SampledController`; a TOML file names it as
#    ``[controller] law = "my_module:TutorialPD"`` (looked up beside the file first).
