"""
The paper's controllers on your own scenario
============================================

The paper compares four controllers (BC, OCNCS, ESMO-RABC and the proposed ESMO-OCNCS) under
one set of conditions: y_d = 0.01 sin(2 pi t) m, sinusoidal lumped uncertainties and the exact
parameters of Table 1. This tutorial keeps the four laws with their published gains and changes
the scenario around them: a faster, two-tone reference, a load-force step, 20 % less bulk
modulus and 50 % more leakage in the true plant than the laws assume. Every number below is
computed when the page is built.
"""

# %%
# The scenario
# ------------
# :func:`ehss.paper_setup` gives each controller's scenario of the paper; ``replace`` swaps
# the parts we change. Values are SI (m, s, N, Pa, V).
import matplotlib.pyplot as plt

import ehss

reference = ehss.Sine(0.008, 1.5) + ehss.Sine(0.002, 4.0)
uncertainty = ehss.Uncertainty(delta1=ehss.Sine(2.0, 1.0), delta2=ehss.Sine(2.0e9, 1.0),
                               load_force=ehss.Step(500.0, 0.6))
plant = ehss.Plant(mismatch=ehss.Mismatch(beta_e=0.8, C_il=1.5))
sim = ehss.SimSettings(duration=1.2, dt=1e-6, log_rate=2000.0)

scenarios = [ehss.paper_setup(name, sim=sim).replace(reference=reference,
                                                     uncertainty=uncertainty, plant=plant)
             for name in ehss.CONTROLLERS]
scenarios[-1]  # noqa: B018

# %%
# ``repr`` (and, in Jupyter, the table above) shows only what differs from the defaults.
print(repr(scenarios[-1]))

# %%
# Run them
# --------
# :func:`ehss.simulate_batch` runs the four on all cores; each result equals the single run of
# the same scenario bit for bit. A barrier law that reaches :math:`|z_1| = k_b` stops the run with
# status ``'constraint_violated'`` (``on_violation='raise'``), so the status is part of the
# answer.
results = ehss.simulate_batch(scenarios)
for name, r in zip(ehss.CONTROLLERS, results, strict=True):
    if r.status != "ok":
        print(f"{name:11s} {r.status} at t = {r.t[-1]:.3f} s: {r.message}")
        continue
    m = r.metrics(window=(0.2, 1.2))
    print(f"{name:11s} PE {m['pe']:.3e} m  RMSE {m['rmse']:.3e} m  "
          f"k_b violations {m['kb_violations']}")

# %%
# The metrics of one run render as a table in a notebook (a plain ``dict`` underneath):
results[-1].metrics(window=(0.2, 1.2))  # noqa: B018

# %%
# Tracking errors
# ---------------
# The load step at 0.6 s and the model mismatch are what separate the laws. The ESMO-OCNCS
# estimates the lumped uncertainties and compensates them; the ESMO-RABC's published gains
# were tuned for the paper's conditions, and the table above says how they fare on these.
fig, ax = plt.subplots(figsize=(7, 3.2))
for name, r in zip(ehss.CONTROLLERS, results, strict=True):
    ax.plot(r.t, 1e6 * r["z1"], label=name, lw=1)
ax.set_xlabel("t [s]")
ax.set_ylabel("z1 [um]")
ax.set_yscale("symlog", linthresh=10.0)
ax.legend(ncol=4, fontsize=8)
fig.tight_layout()

# %%
# What the ESMO saw
# -----------------
# The ESMO-OCNCS's estimate of the lumped matched uncertainty Delta_1 (5): the sinusoid, plus
# the load step (F_L / m) and the mismatch it lumps in.
r = results[-1]
fig, ax = plt.subplots(figsize=(7, 2.6))
ax.plot(r.t, r["Delta_hat1"], lw=1)
ax.set_xlabel("t [s]")
ax.set_ylabel(f"Delta_hat1 [{r.units['Delta_hat1']}]")
fig.tight_layout()

# %%
# The same from a TOML file
# -------------------------
# ``ehss compare FILE.toml --out DIR`` runs ``[[controllers]]`` entries on one scenario
# (``examples/paper_comparison.toml``); ``ehss simulate`` one. ``Scenario.to_dict()`` is the
# mapping such a file holds.
print(sorted(scenarios[-1].to_dict()))
