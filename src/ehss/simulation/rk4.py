"""Classical fourth-order Runge-Kutta, the integrator of every fixed-step loop, defined once.

.. math::

    k_1 = f(t, X),\\quad k_2 = f(t + \\tfrac{h}{2}, X + \\tfrac{h}{2} k_1),\\quad
    k_3 = f(t + \\tfrac{h}{2}, X + \\tfrac{h}{2} k_2),\\quad k_4 = f(t + h, X + h k_3),

    X \\leftarrow X + \\tfrac{h}{6} (k_1 + 2 k_2 + 2 k_3 + k_4).

The stage sequence is :func:`step`, written once: the single-run kernel's continuous loop (the
joint state, :func:`ehss.simulation.kernel.run_template`), its plant-only step under a held
command (sampled mode and :class:`ehss.realtime.SimulatedBench`,
:func:`ehss.simulation.kernel.plant_step`) and the lane kernel (:mod:`ehss.simulation.lanes`)
keep their states in different storage (arrays, a strided group buffer), so each passes
:func:`step` the functions that evaluate a stage and update X in its storage (numba specialises
:func:`step` on them and inlines them); the stage times, the stage inputs and the update are
the functions below, inlined, in one order of operations: that is what makes a lane's result
the single run's bit for bit.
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


@inline_law
def stage_time(s, t, dt):
    """The time stage s (0..3) of the step from t is evaluated at: t, t + dt/2, t + dt/2,
    t + dt."""
    return t if s == 0 else t + stage_offset(s, dt)


@inline_law
def step(stage, major, update, c, t, dt, first, m):
    """One classical RK4 step from t, the stage sequence of every fixed-step loop.

    ``c`` is the caller's record of its storage; the three functions act on it:

    * ``stage(c, s, t, dt)``: stage s: its input (s > 0: X + h k_s with h =
      :func:`stage_offset` (s, dt), by :func:`stage_input`) and its derivative k_{s+1} at
      :func:`stage_time` (s, t, dt). One call site for every stage, so a derivative inlined into
      it is compiled once;
    * ``major(c, t, m) -> m``: after the first stage (the major step: log, look for a stop
      request, remember what numeric derivatives need); ``m`` is the caller's loop state
      (a tuple whose m[0] True ends the step there, before the update);
    * ``update(c, dt)``: X += :func:`increment` (dt, k1, k2, k3, k4).

    ``first`` is 0, or 1 when k1 is already known (the plant-only step's caller evaluated it);
    returns ``m``."""
    for s in range(first, STAGES):
        stage(c, s, t, dt)
        if s == 0:
            m = major(c, t, m)
            if m[0]:
                return m
    update(c, dt)
    return m


@inline_law
def no_major(c, t, m):
    """A ``major`` for :func:`step` with nothing to do after the first stage."""
    return m
