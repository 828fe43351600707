"""Classical fourth-order Runge-Kutta, the integrator of every fixed-step loop, defined once.

.. math::

    k_1 = f(t, X),\\quad k_2 = f(t + \\tfrac{h}{2}, X + \\tfrac{h}{2} k_1),\\quad
    k_3 = f(t + \\tfrac{h}{2}, X + \\tfrac{h}{2} k_2),\\quad k_4 = f(t + h, X + h k_3),

    X \\leftarrow X + \\tfrac{h}{6} (k_1 + 2 k_2 + 2 k_3 + k_4).

The single-run kernel's continuous loop (the joint state, :func:`ehss.simulation.kernel.
run_template`), its plant-only step under a held command (sampled mode and
:class:`ehss.realtime.SimulatedBench`, :func:`ehss.simulation.kernel.plant_step`) and the lane
kernel (:mod:`ehss.simulation.lanes`) keep their states in different storage (arrays, a strided
group buffer), so each runs its own loop over the rows it owns; the stage times, the stage
inputs and the update are these functions, inlined, in one order of operations: that is what
makes a lane's result the single run's bit for bit.
"""

from __future__ import annotations

from ehss.core.jit import inline_law

#: stages of one step
STAGES = 4


@inline_law
def stage_offset(s, dt):
    """For s = 1, 2, 3: how far after the step's start stage s + 1 is evaluated, which is also
    the step along k_s to its input (c_{s+1} dt = a_{s+1,s} dt: dt/2, dt/2, dt)."""
    return 0.5 * dt if s < 3 else dt


@inline_law
def stage_input(x, h, k):
    """One state's input to the next stage: x + h k (h from :func:`stage_offset`)."""
    return x + h * k


@inline_law
def increment(dt, k1, k2, k3, k4):
    """One state's RK4 update dt/6 (k1 + 2 k2 + 2 k3 + k4)."""
    return dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
