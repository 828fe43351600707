"""
Bench-realistic simulation
==========================

The paper's simulation study drives the load-pressure model (5) with the load flow Q_L at
every RK4 stage. Its bench (Sect. 4.2) is different: a target computer samples three 4-20 mA
transmitters through a 16-bit A/D every 1 ms, runs the law, and drives a servo valve through a
12-bit D/A; the cylinder has two chambers, friction, a load, and oil with entrained air. ehss
simulates that bench: ``mode="sampled"`` with a zero-order hold and a computation delay, a
:class:`ehss.plant.Bench` signal chain with seeded noise, and the two-chamber plant. The model
and its sources: :doc:`/explanations/bench`.
"""

# %%
# The scenario
# ------------
# :func:`ehss.paper.bench_setup.experiment_setup` is the paper's experiment on the simulated
# bench (the experimental gains of Sect. 4 iii-iv, the ESMO-based laws fed measurements);
# ``examples/bench.toml`` spells out the same scenario field by field.
import matplotlib.pyplot as plt
import numpy as np

import ehss
from ehss.paper.bench_setup import experiment_setup

bench = experiment_setup("ESMO-OCNCS", duration=1.0, seed=0)
print(repr(bench))

# %%
# Run it, and the same law on the ideal model of the simulation study
# -------------------------------------------------------------------
# The metrics are scored on the measured position, as on a bench; ``x1`` is the true one.
ideal = ehss.paper_setup("ESMO-OCNCS", sim=ehss.SimSettings(duration=1.0, dt=1e-6,
                                                            log_rate=1000.0))
r_bench, r_ideal = ehss.simulate(bench), ehss.simulate(ideal)
for label, r in (("ideal (5), Q_L input", r_ideal), ("simulated bench", r_bench)):
    m = r.metrics(window=(0.5, 1.0))
    print(f"{label:22s} PE {m['pe']:.3e} m  RMSE {m['rmse']:.3e} m  "
          f"k_b violations {m['kb_violations']}")

u = r_bench["u"]
print(f"valve command saturated (|u| >= 0.999 u_max) in {np.mean(abs(u) >= 9.99):.0%} of "
      f"the samples; sensor readings held after a flagged fault: "
      f"{r_bench.stats.get('sensor_readings_held', 0)}")

# %%
# What the bench adds
# -------------------
# Quantised, noisy readings (the A/D's resolution is printed below), the valve command
# through the 12-bit D/A, and chamber pressures that the load-pressure model does not have.
x_sensor = bench.bench.displacement
print(f"displacement transmitter {1e3 * x_sensor.lo:g} .. {1e3 * x_sensor.hi:g} mm through a "
      f"{x_sensor.adc_bits}-bit A/D: {1e6 * x_sensor.resolution:.2f} um per code")
fig, axes = plt.subplots(3, 1, figsize=(7, 6), sharex=True)
win = (r_bench.t >= 0.5) & (r_bench.t <= 0.6)
axes[0].plot(r_bench.t[win], 1e6 * (r_bench["y"] - r_bench["y_d"])[win], label="measured z1")
axes[0].plot(r_bench.t[win], 1e6 * (r_bench["x1"] - r_bench["y_d"])[win], label="true z1")
axes[0].set_ylabel("z1 [um]")
axes[0].legend(fontsize=8)
axes[1].plot(r_bench.t[win], u[win])
axes[1].set_ylabel("u [V]")
axes[2].plot(r_bench.t[win], 1e-6 * r_bench["p1"][win], label="p1")
axes[2].plot(r_bench.t[win], 1e-6 * r_bench["p2"][win], label="p2")
axes[2].set_ylabel("pressure [MPa]")
axes[2].set_xlabel("t [s]")
axes[2].legend(fontsize=8)
fig.tight_layout()

# %%
# Noise seeds
# -----------
# A bench result is one draw of the sensor noise. :func:`ehss.simulate_batch` runs seeds side
# by side; ``ehss reproduce --experiment`` runs 16 per controller and reports medians,
# quartiles and a distribution-free interval (what it finds: :doc:`/explanations/reproduction`).
runs = ehss.simulate_batch([bench.replace(seed=s) for s in range(4)])
pe = [r.metrics(window=(0.5, 1.0))["pe"] for r in runs]
print("PE over 4 noise seeds [m]:", ", ".join(f"{v:.3e}" for v in pe))
