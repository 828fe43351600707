"""
The python-control bridge: linearise, Bode, margins
===================================================

:mod:`ehss.interop.control` hands the plant (5) and the paper's closed loops to
`python-control <https://python-control.readthedocs.io>`_ (``pip install -e ".[control]"``;
``import ehss`` never imports it). The plant with the valve (3)-(4) linearised at an
operating point is a ``control.StateSpace``; the observer and the laws are
``NonlinearIOSystem`` s over the same compiled functions the simulator runs, so a loop's
poles and margins come from the very laws that produced Tables 2-3.
"""

# %%
# The plant, linearised
# ---------------------
# States ``x1, x2, x3`` (position, velocity, load pressure), input the load flow Q_L (the
# paper's simulation) or the valve voltage u. The hydraulic natural frequency is
# omega_h = sqrt(4 beta_e A_p^2 / (V_t m)), lightly damped.
import control as ct
import matplotlib.pyplot as plt
import numpy as np

import ehss
from ehss.interop import control as ic

p = ehss.HydraulicParameters.table1()
G = ic.linearize(p, input="flow")  # x1 / Q_L
print(G)
mode = ic.hydraulic_natural_frequency(p)
closed_form = np.sqrt(4 * p.beta_e * p.A_p**2 / (p.V_t * p.m))
print(f"omega_h = {mode[0]:.1f} rad/s (closed form {closed_form:.1f}), zeta = {mode[1]:.3f};"
      f" poles {np.round(ct.poles(G), 1)}")

# %%
# A proportional law on the flow, and its margins
# -----------------------------------------------
# Q_L = k_p A_p (y_d - x1): the loop transfer is k_p A_p G. Its gain margin is the Routh bound
# of the lightly damped resonance, which is why a plain P law on the flow is slow.
kp = 10.0  # [1/s]
L = kp * p.A_p * G
m = ic.margins(L)
print(f"k_p = {kp} 1/s: gain margin {m.gm:.2f} at {m.w_pc:.1f} rad/s, "
      f"phase margin {m.pm:.1f} deg at {m.w_gc:.2f} rad/s")

fig, axes = plt.subplots(2, 1, figsize=(6, 4.5), sharex=True)
ct.bode_plot(ct.frequency_response(L, np.logspace(0, 3.5, 400)), ax=axes[:, None],
             display_margins=True, title="P control of the load flow, k_p = 10 1/s")
fig.tight_layout()

# %%
# ``ic.bode(L, "bode.png", display_margins=True)`` draws the same figure headless (no pyplot)
# and saves it, for scripts and reports.
#
# The paper's loops at their operating point
# ------------------------------------------
# :func:`ehss.interop.control.linearize_loop` linearises the whole loop (plant, observer and
# law, as compiled) about the equilibrium (y_d = 0, at rest, no disturbance);
# :func:`ehss.interop.control.loop_transfer` breaks it at the plant input Q_L and
# :func:`ehss.interop.control.loop_margins` gives gain, phase and delay margins (a gain margin
# below one is a gain-reduction margin).
for name in ("BC", "OCNCS", "ESMO-OCNCS"):
    sc = ehss.paper_setup(name)
    lin = ic.linearize_loop(sc)
    lm = ic.loop_margins(ic.loop_transfer(sc))
    slowest = min(ic.poles_and_damping(lin), key=lambda q: abs(q.p))
    print(f"{name:10s} {lin.nstates:2d} states  slowest pole {slowest.p.real:9.1f} 1/s  "
          f"PM {lm.pm:6.1f} deg at {lm.w_gc:8.1f} rad/s  delay margin {1e3 * lm.dm:.2f} ms")

# %%
# Closed-loop frequency response y_d -> x1 of the OCNCS
# -----------------------------------------------------
lin = ic.linearize_loop(ehss.paper_setup("OCNCS"))
T = lin[lin.output_labels.index("x1"), lin.input_labels.index("yd")]
print(f"-3 dB bandwidth of y_d -> x1: {ic.bandwidth(lin):.0f} rad/s")
fig, axes = plt.subplots(2, 1, figsize=(6, 4.5), sharex=True)
ct.bode_plot(ct.frequency_response(T, np.logspace(0, 4, 400)), ax=axes[:, None],
             title="OCNCS, y_d -> x1, linearised at the equilibrium")
fig.tight_layout()

# %%
# ``examples/tutorial_control.py`` goes further: the closed loop as a
# ``control.interconnect`` simulated by ``input_output_response`` against ``ehss.simulate``,
# the margins of all four loops at a frozen point of the paper's trajectory, and the ESMO's
# error dynamics against the linear part of (29).
