"""The simulator's own slots (the simulation settings) and the kernel's private vectors,
declared by name, and the constants the laws read every block at; every offset is derived
(:mod:`ehss.core.slots`).

Each block is declared in the file that defines what it holds: the true plant's parameters and
switches and the bench's signal chain in :mod:`ehss.plant` (next to :class:`~ehss.plant.Plant`
and :class:`~ehss.plant.Bench`, which pack them), the states of (5) and the design model's theta
in :mod:`ehss.plant.model`, the chamber and spool states in :mod:`ehss.plant.realistic`, one
sensor's slots in :mod:`ehss.plant.signal_chain`, the signal table's codes in
:mod:`ehss.signals`, the controllers' and observers' in their own files
(:mod:`ehss.controllers.base`, :mod:`ehss.observers.base` and one file per law).

The laws read the vectors at the module-level constants defined here (``P_TH1``, ``X_X1``,
``SV_YD``, ...), which numba compiles as literals. Each constant is generated from the slot of
the same name (upper-cased, with the block's prefix); nothing here is an offset written by hand.
"""

from __future__ import annotations

from ehss.core.slots import SIZE, Slot, codes, declare, region

# the blocks declared where they are defined, and their codes, re-exported for the laws
from ehss.plant import (  # noqa: F401
    BENCH_I,
    BENCH_P,
    PLANT_I,
    PLANT_LOAD_PRESSURE,
    PLANT_P,
    PLANT_TWO_CHAMBER,
)
from ehss.plant.model import DESIGN_P, PLANT_X
from ehss.plant.realistic import PLANT_EXTRA_X
from ehss.signals import (  # noqa: F401
    N_CHANNELS,
    NSV,
    SIG_COLS,
    SIG_DELTA1,
    SIG_DELTA2,
    SIG_FL,
    SIG_MU,
    SIG_REF,
    SK_CHIRP,
    SK_CONST,
    SK_NONE,
    SK_RAMP,
    SK_SINE,
    SK_STEP,
    SV,
    SV_DDDYD,
    SV_DDYD,
    SV_DELTA1,
    SV_DELTA2,
    SV_DYD,
    SV_FL,
    SV_MU,
    SV_YD,
)

_G = globals()


def _export(prefix: str, block) -> None:
    """Module constants ``prefix + NAME`` for each slot of a declared block, or each field of a
    :func:`~ehss.core.slots.codes` declaration (the kernel's own vectors below)."""
    if hasattr(block, "_fields"):
        for name, o in zip(block._fields, block, strict=True):
            _G[prefix + name.upper()] = o
        return
    for s, o in zip(block.slots, block.offsets, strict=True):
        _G[prefix + s.name.upper()] = o


# ----------------------------------------------------------------------------- P (float64)
SIM_P = declare("P", "sim", "sim", (
    Slot("dt", "s", "integration step"),
    Slot("ts", "s", "control period (sampled-data mode; dt in continuous mode)"),
))
_export("P_", SIM_P)

_export("P_", PLANT_P)
_export("P_", DESIGN_P)
_export("P_", BENCH_P)
P_SENS_X = BENCH_P["sens_x_lo"]  # first entry of each sensor's slots (SENSOR_SLOTS)
P_SENS_P1 = BENCH_P["sens_p1_lo"]
P_SENS_P2 = BENCH_P["sens_p2_lo"]
P_ACT = BENCH_P["act_dac_vmin"]  # first of the actuator's slots

# ----------------------------------------------------------------------------- I (int64)
SIM_I = declare("I", "sim", "sim", (
    Slot("sampled", "", "0: continuous study (law at every RK4 stage); 1: sampled data, ZOH"),
    Slot("m", "", "integration steps per control period (sampled mode)"),
    Slot("log_every", "", "log every n-th step"),
    Slot("nsteps", "", "number of integration steps"),
    Slot("obs_disc", "", "sampled mode: 0 forward Euler; 1 the observer's own discrete step"),
    Slot("active", "", "rows of X the configured loop integrates (derived from the blocks): "
         "every row below it, but those in [live_front, X_PLANT_EXTRA)"),
    Slot("obs_sub", "", "sampled mode: observer sub-steps per control period (each T_s/N)"),
    Slot("filt_disc", "", "sampled mode, 'filter': 0 backward Euler; 1 exact for the ramp"),
    Slot("live_front", "", "end of the leading rows of X the loop integrates (the plant, the "
         "observer and the blocks' own states); equals 'active' unless the plant's extra rows "
         "[X_PLANT_EXTRA, active) are integrated too, with the unused capacity between them "
         "left out"),
))
_export("I_", SIM_I)
I_NXA = I_ACTIVE  # noqa: F821 (generated above)

_export("I_", PLANT_I)
_export("I_", BENCH_I)

# ----------------------------------------------------------------------------- X (joint state)
_export("X_", PLANT_X)
_export("X_", PLANT_EXTRA_X)
X_PLANT_EXTRA = X_P1  # noqa: F821 (generated above)

NP, NI, NX, NA, NO = SIZE["P"], SIZE["I"], SIZE["X"], SIZE["A"], SIZE["O"]

# ----------------------------------------------------------------------------- memory (discrete)
MEM = codes("mem", (
    "t",  # last sample time
    "a1", "a2",  # alpha1, alpha2 then (numeric derivatives)
    "x1",  # x1 then (velocity difference)
    "v",  # filtered velocity
    "n",  # number of samples taken
    "ql", "u",  # held control (sampled mode)
    "y1", "y3",  # sampled sensor readings x1 [m], p_L [Pa]
    "qp", "up",  # pending command during the computation delay
    "da1", "da2",  # alpha1-dot, alpha2-dot then (mode 'numeric' holds them over RK4 stages)
    "hold",  # 1 between a major step and the next (continuous mode): use the held da1, da2
    "dd1h",  # sampled mode: the rate the observer's own discrete step gave Delta_hat_1 over
    # the last period, (Delta_hat_1[k] - Delta_hat_1[k-1])/T_s (what the law's rate is then)
    "stepped",  # 1 once the observer's own discrete step has run (dd1h is set)
))
_export("M_", MEM)
NM = len(MEM)

# ----------------------------------------------------------------------------- loop outputs
IO = codes("io", (
    "q_cmd",  # Q_L the law commands [m^3/s]
    "q_applied",  # Q_L the valve delivers to the plant (3) [m^3/s]
    "u",  # valve voltage [V]
    "v_measured",  # measured velocity (differenced x1) [m/s]
    "q_observer",  # Q_L the observer believes, (3) on the measured p_L [m^3/s]
))
_export("IO_", IO)
NIO = len(IO)

# ----------------------------------------------------------------------------- readings
#: the real-time side's readings of the three transmitters (codes in the order of
#: :data:`CH`), :func:`ehss.simulation.kernel.readings_from_codes`
CH = codes("channel", ("x", "p1", "p2"))  # displacement, pressure 1, pressure 2
_export("CH_", CH)
NCH = len(CH)
RD = codes("readings", (
    "x1",  # rod position [m]
    "p_l",  # load pressure p1 - p2 [Pa]
    "i_x", "i_p1", "i_p2",  # each transmitter's loop current [mA], in the order of CH
))
_export("RD_", RD)
NRD = len(RD)
#: a bench's own plant state in its reply (what the readings stand for; the real-time log's
#: truth columns)
TRUTH = codes("truth", ("x1", "x2", "x3"))
_export("TRUTH_", TRUTH)
NTRUTH = len(TRUTH)

# ----------------------------------------------------------------------------- log columns
#: (name, unit) of the simulator's own logged columns, in order; then NLC columns whose source
#: each scenario chooses (``I[I_LOGMAP + i]``, :func:`ehss.simulation.logtable.columns`): the
#: controller's and observer's logged terms and states.
LOG_CORE = (
    ("t", "s"), ("y_d", "m"), ("dy_d", "m/s"), ("x1", "m"), ("x2", "m/s"), ("x3", "Pa"),
    ("x_hat1", "m"), ("x_hat2", "m/s"), ("x_hat3", "Pa"), ("Delta_hat1", "m/s^2"),
    ("Delta_hat2", "Pa/s"), ("Delta1", "m/s^2"), ("Delta2", "Pa/s"), ("Q_L", "m^3/s"),
    ("u", "V"), ("y_measured", "m"), ("p_L_measured", "Pa"),
)
(L_T, L_YD, L_DYD, L_X1, L_X2, L_X3, L_XH1, L_XH2, L_XH3, L_DH1, L_DH2, L_D1, L_D2, L_QL, L_U,
 L_Y1M, L_Y3M) = range(len(LOG_CORE))
NL_CORE = len(LOG_CORE)
LOG_I = declare("I", "log", "log", tuple(
    Slot(f"logmap{i}", "", f"source of log column NL_CORE + {i}: LOG_SRC * vector + offset, "
         "vector 1 = A (terms), 2 = O (injections), 3 = X (states); -1: none")
    for i in range(region("I", "log")[1])))
I_LOGMAP = LOG_I["logmap0"]
NLC = len(LOG_I)
#: The addresses of a plug-in's compiled laws in the development mode (0 otherwise): the loop of
#: a linked family calls them through these (:mod:`ehss.simulation.law_pointer`); set for the
#: run in this process only, never packed (:meth:`ehss.simulation.scenario.Scenario.pack`).
LINK_I = declare("I", "link", "link", (
    Slot("link_controller", "", "address of the plug-in controller's compiled entry (0: none)"),
    Slot("link_observer", "", "address of the plug-in observer's compiled entry (0: none)"),
))
I_LINK_CONTROLLER = LINK_I["link_controller"]
I_LINK_OBSERVER = LINK_I["link_observer"]
#: a logged column's source code is LOG_SRC * vector + offset: LOG_SRC the least power of two
#: above every offset of A, O and X
LOG_SRC = 1 << max(NA, NO, NX).bit_length()
#: the vectors a logged column can come from (0: none)
LOG_VECTORS = codes("log_vector", ("none", "A", "O", "X"))
_, LOG_A, LOG_O, LOG_X = LOG_VECTORS
NL = NL_CORE + NLC

# ----------------------------------------------------------------------------- kernel status
ST_OK, ST_NONFINITE, ST_LIMIT, ST_BARRIER, ST_INTERRUPTED, ST_STEPSIZE = codes(
    "status", ("ok", "nonfinite", "limit", "barrier", "interrupted", "stepsize"))
# (ST_STEPSIZE: the stiff integrator's step fell below its floor or hit its step limit)
# stats vector returned by the kernel
STATS = codes("stats", (
    "status",  # ST_* code
    "step",  # the step the run ended at (radau: accepted steps)
    "nviol",  # steps ending at the barrier (|z1| >= k_b, :func:`ehss.constraint.at_barrier`)
    "firstviol",  # time of the first of them (-1: none)
    "maxz1",  # largest |z1| [m]
    "nlog",  # log rows written
    "nfault",  # flagged sensor readings
))
_export("S_", STATS)
NS = len(STATS)
