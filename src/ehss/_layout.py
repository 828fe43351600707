"""The simulator's own slots (simulation settings, the true plant, the bench) and the kernel's
private vectors, declared by name; every offset is derived (:mod:`ehss._slots`).

The laws read the vectors at the module-level constants defined here (``P_TH1``, ``X_X1``,
``SV_YD``, ...), which numba compiles as literals. Each constant is generated from the slot of
the same name (upper-cased, with the block's prefix); nothing here is an offset written by hand.
Controllers and observers declare their own slots in their own files
(:mod:`ehss.controllers.base`, :mod:`ehss.observers.base` and one file per law).
"""

from __future__ import annotations

from ehss._slots import SIZE, Slot, codes, declare

_G = globals()


def _export(prefix: str, block) -> None:
    for s, o in zip(block.slots, block.offsets, strict=True):
        _G[prefix + s.name.upper()] = o


# ----------------------------------------------------------------------------- P (float64)
SIM_P = declare("P", "sim", "sim", (
    Slot("dt", "s", "integration step"),
    Slot("ts", "s", "control period (sampled-data mode; dt in continuous mode)"),
    Slot("delay", "s", "computation delay of the sampled controller"),
))
_export("P_", SIM_P)

PLANT_P = declare("P", "plant", "plant", (
    Slot("th1", "m/(s^2 Pa)", "theta_1 = A_p/m of (5), true plant"),
    Slot("th2", "1/s", "theta_2 = B_p/m of (5), true plant"),
    Slot("th3", "Pa/m", "theta_3 = 4 beta_e A_p/V_t of (5), true plant"),
    Slot("th4", "1/s", "theta_4 = 4 beta_e C_tl/V_t of (5), true plant"),
    Slot("th5", "Pa s/m^3", "theta_5 = 4 beta_e/V_t of (5), true plant"),
    Slot("mass", "kg", "true load mass m"),
    Slot("ap", "m^2", "true effective area A_p"),
    Slot("ps", "Pa", "supply pressure p_s"),
    Slot("qr", "m^3/s", "rated flow Q_r"),
    Slot("umax", "V", "maximum control voltage u_max"),
    Slot("dpr", "Pa", "rated valve pressure drop Delta p_r"),
    Slot("fc", "N", "Coulomb friction force F_c"),
    Slot("fv", "N s/m", "viscous friction coefficient (beyond B_p)"),
    Slot("fvs", "m/s", "velocity scale of the smoothed Coulomb sign tanh(v/v_s)"),
    Slot("x1lim", "m", "|x1| limit (stroke)"),
    Slot("x2lim", "m/s", "|x2| limit"),
    Slot("x3lim", "Pa", "|x3| limit"),
    Slot("beta", "Pa", "true effective bulk modulus beta_e (two-chamber model)"),
    Slot("cil", "m^3/(s Pa)", "true internal leakage C_il (two-chamber model)"),
    Slot("v0", "m^3", "chamber volume at the centred rod V_0"),
    Slot("pr", "Pa", "return pressure p_r"),
    Slot("cel", "m^3/(s Pa)", "external leakage C_el"),
    Slot("kq", "m^3/(s V Pa^0.5)", "valve gain K_q = Q_r/(u_max sqrt(dp_r)) of the true valve"),
    Slot("sp_tau", "s", "spool: first-order time constant"),
    Slot("sp_w", "rad/s", "spool: second-order natural frequency"),
    Slot("sp_z", "-", "spool: second-order damping"),
    Slot("fs", "N", "static (breakaway) friction force F_s"),
    Slot("fsv", "m/s", "Stribeck velocity v_s"),
    Slot("xmin", "m", "end stop at the retracted end"),
    Slot("xmax", "m", "end stop at the extended end"),
    Slot("kstop", "N/m", "end-stop stiffness"),
    Slot("cstop", "N s/m", "end-stop damping"),
))
_export("P_", PLANT_P)

DESIGN_P = declare("P", "design", "design model", tuple(
    Slot(f"m_th{i}", u, f"theta_{i} of the nominal design model (5) (controllers, observers)")
    for i, u in enumerate(("m/(s^2 Pa)", "1/s", "Pa/m", "1/s", "Pa s/m^3"), start=1)
))
_export("P_", DESIGN_P)

#: one sensor's parameters (:meth:`ehss.plant.signal_chain.Sensor.to_array`)
SENSOR_SLOTS = tuple(Slot(n, u, d) for n, u, d in (
    ("lo", "SI", "measured value at 4 mA"), ("hi", "SI", "measured value at 20 mA"),
    ("gain_error", "-", "relative gain error"), ("offset_error", "SI", "offset error"),
    ("noise_std", "SI", "noise standard deviation"), ("adc_vmin", "V", "A/D range low"),
    ("adc_vmax", "V", "A/D range high"), ("adc_bits", "-", "A/D resolution"),
))
SENSOR_LEN = len(SENSOR_SLOTS)
BENCH_P = declare("P", "bench", "bench", tuple(
    Slot(f"sens_{which}_{s.name}", s.unit, f"{which} sensor: {s.doc}")
    for which in ("x", "p1", "p2") for s in SENSOR_SLOTS
) + (
    Slot("act_dac_vmin", "V", "D/A range low"), Slot("act_dac_vmax", "V", "D/A range high"),
    Slot("act_dac_bits", "-", "D/A resolution"),
    Slot("act_ma_per_v", "mA/V", "valve amplifier gain"),
))
P_SENS_X = BENCH_P["sens_x_lo"]  # first entry of each sensor's SENSOR_LEN slots
P_SENS_P1 = BENCH_P["sens_p1_lo"]
P_SENS_P2 = BENCH_P["sens_p2_lo"]
P_ACT = BENCH_P["act_dac_vmin"]  # first of the four actuator slots

# ----------------------------------------------------------------------------- I (int64)
SIM_I = declare("I", "sim", "sim", (
    Slot("sampled", "", "0: continuous study (law at every RK4 stage); 1: sampled data, ZOH"),
    Slot("m", "", "integration steps per control period (sampled mode)"),
    Slot("log_every", "", "log every n-th step"),
    Slot("nsteps", "", "number of integration steps"),
    Slot("sensors", "", "1: sampled measurements go through the sensor chain"),
    Slot("actuator", "", "1: the command goes through the D/A (sampled mode)"),
    Slot("delay", "", "computation delay in integration steps (sampled mode, 0..m)"),
    Slot("key_x", "", "noise key of the displacement sensor (counter-based RNG)"),
    Slot("key_p1", "", "noise key of the chamber-1 pressure sensor"),
    Slot("key_p2", "", "noise key of the chamber-2 pressure sensor"),
    Slot("obs_disc", "", "sampled mode: 0 forward Euler; 1 the observer's own discrete step"),
    Slot("active", "", "rows of X the configured loop integrates (derived from the blocks)"),
))
_export("I_", SIM_I)
I_NXA = I_ACTIVE  # noqa: F821 (generated above)

PLANT_I = declare("I", "plant", "plant", (
    Slot("valve", "", "0: the plant input is Q_L; 1: the valve voltage through (3)-(4)"),
    Slot("friction", "", "1: friction F_F enters the true plant"),
    Slot("plant", "", "PLANT_LOAD_PRESSURE (5) or PLANT_TWO_CHAMBER"),
    Slot("spool", "", "0: no spool dynamics; 1 or 2: first/second-order spool"),
    Slot("endstop", "", "1: end stops at the stroke limits"),
))
_export("I_", PLANT_I)
PLANT_LOAD_PRESSURE, PLANT_TWO_CHAMBER = codes("plant_model", ("load_pressure", "two_chamber"))

# ----------------------------------------------------------------------------- X (joint state)
PLANT_X = declare("X", "plant", "plant", (
    Slot("x1", "m", "position"), Slot("x2", "m/s", "velocity"),
    Slot("x3", "Pa", "load pressure p_L"),
))
_export("X_", PLANT_X)
PLANT_EXTRA_X = declare("X", "plant.extra", "plant", (
    Slot("p1", "Pa", "chamber 1 pressure (two-chamber model; then x3 = p1 - p2)"),
    Slot("p2", "Pa", "chamber 2 pressure (two-chamber model)"),
    Slot("sp", "V", "spool: effective opening u_eff"),
    Slot("dsp", "V/s", "spool: rate of the effective opening"),
))
_export("X_", PLANT_EXTRA_X)
X_PLANT_EXTRA = X_P1  # noqa: F821 (generated above)

NP, NI, NX, NA, NO = SIZE["P"], SIZE["I"], SIZE["X"], SIZE["A"], SIZE["O"]

# ----------------------------------------------------------------------------- time signals
# Each row of the signal table S is one term added to a channel:
#   [channel, kind, a, b, c, d, e, f]
SIG_DELTA1, SIG_DELTA2, SIG_FL, SIG_MU, SIG_REF = codes(
    "channel", ("delta1", "delta2", "load_force", "mu", "reference"))
N_CHANNELS = 5
SK_NONE, SK_CONST, SK_SINE, SK_STEP, SK_CHIRP, SK_RAMP = codes(
    "signal_kind", ("none", "const", "sine", "step", "chirp", "ramp"))
SIG_COLS = 8
# evaluated signal vector (value of each channel, plus reference derivatives)
SV = codes("sv", ("delta1", "delta2", "load_force", "mu", "yd", "dyd", "ddyd", "dddyd"))
SV_DELTA1, SV_DELTA2, SV_FL, SV_MU, SV_YD, SV_DYD, SV_DDYD, SV_DDDYD = SV
NSV = len(SV)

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
))
M_T, M_A1, M_A2, M_X1, M_V, M_N, M_QL, M_U, M_Y1, M_Y3, M_QP, M_UP = MEM
NM = 16

# ----------------------------------------------------------------------------- loop outputs
IO = codes("io", ("q_cmd", "q_applied", "u", "v_measured", "q_observer"))
NIO = len(IO)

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
    for i in range(15)))
I_LOGMAP = LOG_I["logmap0"]
NLC = len(LOG_I)
LOG_SRC = 64  # > NA, NO, NX
LOG_A, LOG_O, LOG_X = 1, 2, 3
NL = NL_CORE + NLC

# ----------------------------------------------------------------------------- kernel status
ST_OK, ST_NONFINITE, ST_LIMIT, ST_BARRIER = codes(
    "status", ("ok", "nonfinite", "limit", "barrier"))
# stats vector returned by the kernel
STATS = codes("stats", ("status", "step", "nviol", "firstviol", "maxz1", "nlog", "nfault"))
S_STATUS, S_STEP, S_NVIOL, S_FIRSTVIOL, S_MAXZ1, S_NLOG, S_NFAULT = STATS
NS = 8
