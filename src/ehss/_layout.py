"""Index layout of the flat arrays shared by the compiled laws and the simulation kernel.

Numba compiles module-level integer constants as literals, so the laws read their parameters from
one float64 vector ``P``, their integer switches from ``I`` and their state from the joint state
``X`` at these fixed offsets. Everything here is layout only; the meaning of each entry is
documented where the Python API fills it in (``ehss.simulation.scenario``).
"""

# ----------------------------------------------------------------------------- P (float64)
# true plant (what is simulated): theta_1..theta_5 of (5) for the *true* parameters
P_TH1, P_TH2, P_TH3, P_TH4, P_TH5 = 0, 1, 2, 3, 4
P_MASS = 5  # true load mass m [kg]
P_AP = 6  # true effective area A_p [m^2]
P_PS = 7  # supply pressure p_s [Pa]
P_QR = 8  # rated flow Q_r [m^3/s]
P_UMAX = 9  # maximum control voltage u_max [V]
P_DPR = 10  # rated valve pressure drop Delta p_r [Pa]
P_FC = 11  # Coulomb friction force F_c [N]
P_FV = 12  # viscous friction coefficient (beyond B_p) [N s/m]
P_FVS = 13  # velocity scale of the smoothed Coulomb sign tanh(v/v_s) [m/s]
P_X1LIM = 14  # |x1| limit (stroke) [m]
P_X2LIM = 15  # |x2| limit [m/s]
P_X3LIM = 16  # |x3| limit [Pa]
# nominal design model used by controllers and observers
P_M_TH1, P_M_TH2, P_M_TH3, P_M_TH4, P_M_TH5 = 17, 18, 19, 20, 21
# controller gains
P_K1, P_K2, P_K3 = 22, 23, 24
P_KB = 25  # barrier bound k_b [m] (OCNCS) / constraint for BC, RABC, PID
P_TAU2, P_TAU3, P_TAU4 = 26, 27, 28  # RABC adaptation rates
P_WF = 29  # command-filter natural frequency omega_f [rad/s] (derivative mode 'filter')
P_ZF = 30  # command-filter damping zeta_f [-]
P_KP, P_KI, P_KD, P_KFF = 31, 32, 33, 34  # PID gains and velocity feed-forward
P_VTAU = 35  # time constant of the measured-velocity low-pass [s] (0: raw difference)
P_THPROJ = 36  # RABC projection: theta_hat_i stays within nominal*(1 +- P_THPROJ)
P_BARRIER_EPS = 37  # record mode: |z1| is clipped to (1 - eps) k_b inside the barrier law
# observer gains
P_L1, P_L2, P_L3, P_L4, P_L5 = 40, 41, 42, 43, 44
P_D1, P_D2, P_D3 = 45, 46, 47  # saturation widths delta_1..delta_3 of (29)/(57)
P_ESO_W = 48  # linear ESO bandwidth of the position chain [rad/s]
P_ESO_WP = 49  # linear ESO bandwidth of the pressure chain [rad/s]
# simulator
P_DT = 50  # integration step [s]
P_TS = 51  # control period [s] (sampled-data mode)
# bench realism (ehss.plant.realistic, ehss.plant.signal_chain)
P_BETA = 52  # true effective bulk modulus beta_e [Pa] (two-chamber model)
P_CIL = 53  # true internal leakage C_il [m^3/(s Pa)] (two-chamber model)
P_V0 = 54  # chamber volume at the centred rod V_0 [m^3]
P_PR = 55  # return pressure p_r [Pa]
P_CEL = 56  # external leakage C_el [m^3/(s Pa)]
P_KQ = 57  # valve gain K_q = Q_r/(u_max sqrt(dp_r)) of the true valve
P_SP_TAU = 58  # spool: first-order time constant [s]
P_SP_W = 59  # spool: second-order natural frequency [rad/s]
P_SP_Z = 60  # spool: second-order damping [-]
P_FS = 61  # static (breakaway) friction force F_s [N]
P_FSV = 62  # Stribeck velocity v_s [m/s]
P_XMIN, P_XMAX, P_KSTOP, P_CSTOP = 63, 64, 65, 66  # end stops
P_DELAY = 67  # computation delay of the sampled controller [s]
P_SENS_X = 72  # displacement sensor (ehss.plant.signal_chain.Sensor.to_array(), 8 entries)
P_SENS_P1 = 80  # pressure sensor of chamber 1
P_SENS_P2 = 88  # pressure sensor of chamber 2
P_ACT = 96  # D/A + valve conditioning (Actuator.to_array(), 4 entries)
SENSOR_LEN = 8
NP = 104

# ----------------------------------------------------------------------------- I (int64)
I_CTRL = 0  # controller kind (CTRL_*)
I_OBS = 1  # observer kind (OBS_*)
I_DERIV = 2  # virtual-control derivative mode (DERIV_*)
I_FEED = 3  # which signals the controller is fed (FEED_*)
I_USE_EST = 4  # 1: the controller compensates with Delta_hat from the observer
I_SAMPLED = 5  # 0: continuous study (law at every RK4 stage); 1: sampled data with ZOH
I_M = 6  # integration steps per control period (sampled mode)
I_ONVIOL = 7  # 0: stop at |z1| >= k_b (barrier controllers); 1: record and continue
I_VALVE = 8  # 0: the plant input is Q_L; 1: the valve voltage through (3)-(4)
I_LOG_EVERY = 9  # log every n-th step
I_SIGNS = 10  # 0: corrected signs (default); 1: the paper's printed signs (BC, RABC, ESMO (8))
I_NSTEPS = 11  # number of integration steps
I_BARRIER = 12  # 1: the controller is a barrier (BLF) law: enforce |z1| < k_b
I_EST_RATE = 13  # 1: analytic alpha_2-dot includes d(Delta_hat_1)/dt from the observer
I_FRICTION = 14  # 1: friction F_F enters the true plant
I_OBS_SIGNS = 15  # 1: the ESMO (8) with its printed signs
I_PLANT = 16  # PLANT_LOAD_PRESSURE (5) or PLANT_TWO_CHAMBER
I_SPOOL = 17  # 0: no spool dynamics; 1 or 2: first/second-order spool
I_ENDSTOP = 18  # 1: end stops at the stroke limits
I_SENSORS = 19  # 1: sampled measurements go through the sensor chain (sampled mode)
I_ACTUATOR = 20  # 1: the command goes through the D/A (sampled mode)
I_DELAY = 21  # computation delay in integration steps (sampled mode, 0..m)
I_KEY_X, I_KEY_P1, I_KEY_P2 = 22, 23, 24  # noise keys of the three sensors (counter-based RNG)
I_OBS_DISC = 25  # sampled mode: 0 forward Euler; 1 semi-implicit ESMO (29) step
NI = 32

PLANT_LOAD_PRESSURE, PLANT_TWO_CHAMBER = 0, 1

CTRL_NONE, CTRL_BC, CTRL_OCNCS, CTRL_RABC, CTRL_PID = 0, 1, 2, 3, 4
OBS_NONE, OBS_ESMO_SIGN, OBS_ESMO_SAT, OBS_ESO = 0, 1, 2, 3
DERIV_ANALYTIC, DERIV_NUMERIC, DERIV_FILTER = 0, 1, 2
FEED_TRUE, FEED_OBSERVER, FEED_MEASURED = 0, 1, 2

# ----------------------------------------------------------------------------- X (joint state)
X_X1, X_X2, X_X3 = 0, 1, 2  # plant: position [m], velocity [m/s], load pressure [Pa]
X_OBS = 3  # observer block: x_hat1, x_hat2, x_hat3, Delta_hat1, Delta_hat2
X_XH1, X_XH2, X_XH3, X_DH1, X_DH2 = 3, 4, 5, 6, 7
X_CTRL = 8  # controller block
X_A1C, X_DA1C, X_A2C, X_DA2C = 8, 9, 10, 11  # command-filter states (mode 'filter')
X_TH2, X_TH3, X_TH4 = 12, 13, 14  # RABC adaptive estimates theta_hat_2..4
X_PID = 15  # PID integral of the position error [m s]
X_P1, X_P2 = 16, 17  # two-chamber model: chamber pressures [Pa] (then x3 = p1 - p2)
X_SP, X_DSP = 18, 19  # spool: effective opening u_eff [V] and its rate [V/s]
X_PLANT_EXTRA = 16  # first index of the extra plant states (integrated with the plant)
NX = 20

# ----------------------------------------------------------------------------- time signals
# Each row of the signal table S is one term added to a channel:
#   [channel, kind, a, b, c, d, e, f]
SIG_DELTA1, SIG_DELTA2, SIG_FL, SIG_MU, SIG_REF = 0, 1, 2, 3, 4
N_CHANNELS = 5
SK_NONE, SK_CONST, SK_SINE, SK_STEP, SK_CHIRP, SK_RAMP = 0, 1, 2, 3, 4, 5
SIG_COLS = 8
# evaluated signal vector (value of each channel, plus reference derivatives)
SV_DELTA1, SV_DELTA2, SV_FL, SV_MU, SV_YD, SV_DYD, SV_DDYD, SV_DDDYD = 0, 1, 2, 3, 4, 5, 6, 7
NSV = 8

# ----------------------------------------------------------------------------- memory (discrete)
# last sample time, alpha1, alpha2, x1, filtered velocity, number of samples taken
M_T, M_A1, M_A2, M_X1, M_V, M_N = 0, 1, 2, 3, 4, 5
M_QL, M_U = 6, 7  # held control (sampled mode)
M_Y1, M_Y3 = 8, 9  # sampled sensor readings x1 [m], p_L [Pa] (I_SENSORS)
M_QP, M_UP = 10, 11  # pending command during the computation delay
NM = 16

# ----------------------------------------------------------------------------- aux outputs
A_Z1, A_Z2, A_Z3, A_ALPHA1, A_ALPHA2, A_DALPHA1, A_DALPHA2, A_BARRIER, A_QCMD = range(9)
NA = 10
O_V1, O_V2, O_V3, O_R1, O_R2 = range(5)  # observer injections and estimate rates
NO = 5

# ----------------------------------------------------------------------------- log columns
(
    L_T, L_YD, L_DYD, L_X1, L_X2, L_X3, L_XH1, L_XH2, L_XH3, L_DH1, L_DH2, L_D1, L_D2, L_QL, L_U,
    L_ALPHA1, L_ALPHA2, L_DALPHA1, L_DALPHA2, L_BARRIER, L_Z2, L_Z3,
    L_INJ1, L_INJ2, L_INJ3, L_INJR1, L_INJR2, L_TH2, L_TH3, L_TH4, L_Y1M, L_Y3M,
) = range(32)
NL = 32
LOG_NAMES = (
    "t", "y_d", "dy_d", "x1", "x2", "x3", "x_hat1", "x_hat2", "x_hat3", "Delta_hat1",
    "Delta_hat2", "Delta1", "Delta2", "Q_L", "u", "alpha1", "alpha2", "dalpha1", "dalpha2",
    "barrier", "z2", "z3", "inj1", "inj2", "inj3", "inj_rate1", "inj_rate2", "theta_hat2",
    "theta_hat3", "theta_hat4", "y_measured", "p_L_measured",
)

# ----------------------------------------------------------------------------- kernel status
ST_OK, ST_NONFINITE, ST_LIMIT, ST_BARRIER = 0, 1, 2, 3
# stats vector returned by the kernel
S_STATUS, S_STEP, S_NVIOL, S_FIRSTVIOL, S_MAXZ1, S_NLOG = 0, 1, 2, 3, 4, 5
S_NFAULT = 6  # sensor readings flagged (wire break / over-range) and replaced by the last good one
NS = 8
