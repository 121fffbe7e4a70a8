"""F-16 low-fidelity model data: mass properties, geometry, aerodynamic and engine tables.

Source of every number in this file: B. L. Stevens and F. L. Lewis, *Aircraft Control and
Simulation*, 2nd ed., Wiley 2003, Appendix A (F-16 model) and Tables 3.4-1 (mass/geometry),
3.4-2 (engine), based on the wind-tunnel data of NASA TP-1538 (Nguyen et al., 1979,
"Simulator study of stall/post-stall characteristics of a fighter airplane with relaxed
longitudinal static stability"). The numbers were checked against three public transcriptions
(jgoppert/casadi_f16 ``f16.py``; PineTreeLabs/archimedes ``tutorials/f16/aero.py`` and
``engine.py``; WindLX/pyf16 ``lofi_F16_AeroData.c``). Where they disagree we take the value
that two of the three agree on, which is also the textbook's:

* CXq at alpha = -5 deg: +0.110 (casadi_f16 prints -0.110).
* Clr at alpha = -5 deg: -0.026 (casadi_f16 prints -0.26, a decimal slip).
* CYr at alpha = 40 deg: -0.493 (archimedes prints +0.493).
* DNDA at alpha = 35 deg, beta = -20 deg: 0.016 (casadi_f16 prints 0.015).
* Idle thrust at Mach 0, 20,000 ft: 880 lbf (casadi_f16 prints 890); archimedes and the
  textbook's DATA statement give 880.

None of these entries is touched by the Table 3.5-2 check case or the published trims, which
the tests reproduce.

Table layout: every 2-D aerodynamic table is stored as printed in the textbook, one row per
value of the second argument (elevator or sideslip), one column per angle of attack.
"""

from __future__ import annotations

import numpy as np

# --- Mass properties and geometry (Stevens & Lewis Table 3.4-1 / Appendix A) ---------------
# The textbook's subroutine F (Appendix A) carries the mass as its inverse, RM = 1.57e-3 1/slug,
# and the inertias as the nine constants c1..c9 of its rigid-body moment equations (Ch. 1),
# rounded to four digits. The printed check case (Table 3.5-2) is computed
# with these rounded numbers: with the unrounded inertias Pdot, Qdot, Rdot differ from it by
# 2.0e-4, 6.5e-5 and 1.0e-4 relative; with them they match. So the model uses them, as printed.
INV_MASS_PER_SLUG = 1.57e-3  # RM, 1/slug
G_FPS2 = 32.17  # ft/s^2, the textbook's gravity constant
MASS_SLUG = 1.0 / INV_MASS_PER_SLUG  # 636.94 slug
WEIGHT_LB = MASS_SLUG * G_FPS2  # 20,490 lb
JXX = 9496.0  # slug ft^2 (Table 3.4-1; c1..c9 below are these, rounded)
JYY = 55814.0  # slug ft^2
JZZ = 63100.0  # slug ft^2
JXZ = 982.0  # slug ft^2
# With Gamma = Jxx Jzz - Jxz^2:
C1 = -0.770  # ((Jyy - Jzz) Jzz - Jxz^2) / Gamma
C2 = 0.02755  # (Jxx - Jyy + Jzz) Jxz / Gamma
C3 = 1.055e-4  # Jzz / Gamma
C4 = 1.642e-6  # Jxz / Gamma
C5 = 0.9604  # (Jzz - Jxx) / Jyy
C6 = 1.759e-2  # Jxz / Jyy
C7 = 1.792e-5  # 1 / Jyy
C8 = -0.7336  # (Jxx (Jxx - Jyy) + Jxz^2) / Gamma
C9 = 1.587e-5  # Jxx / Gamma
S_FT2 = 300.0  # wing area, ft^2
B_FT = 30.0  # span, ft
CBAR_FT = 11.32  # mean aerodynamic chord, ft
XCG_REF = 0.35  # reference centre-of-gravity position, fraction of cbar
HENG = 160.0  # engine angular momentum, slug ft^2/s (along the body x axis)

# --- Atmosphere (Stevens & Lewis, subroutine ADC, Appendix A) ------------------------------
RHO0_SLUGFT3 = 2.377e-3  # sea-level density, slug/ft^3
TEMP_LAPSE_PER_FT = 0.703e-5  # TFAC = 1 - 0.703e-5 h
T0_RANKINE = 519.0  # sea-level temperature, deg R
T_STRATOSPHERE_RANKINE = 390.0  # above 35,000 ft
TROPOPAUSE_FT = 35000.0
DENSITY_EXPONENT = 4.14
GAMMA_AIR = 1.4
R_AIR = 1716.3  # ft lbf / (slug deg R)

# --- Table grids ---------------------------------------------------------------------------
ALPHA_DEG = np.arange(-10.0, 45.0 + 1e-9, 5.0)  # 12 points, -10..45 deg
ELEVATOR_DEG = np.array([-24.0, -12.0, 0.0, 12.0, 24.0])
BETA_ABS_DEG = np.arange(0.0, 30.0 + 1e-9, 5.0)  # CL, CN: |beta| 0..30 deg, times sign(beta)
BETA_DEG = np.arange(-30.0, 30.0 + 1e-9, 10.0)  # DLDA, DLDR, DNDA, DNDR: beta -30..30 deg
ENGINE_ALT_FT = np.arange(0.0, 50000.0 + 1, 10000.0)  # 0..50,000 ft
ENGINE_MACH = np.arange(0.0, 1.0 + 1e-9, 0.2)  # 0..1

# --- Damping derivatives D(alpha), function DAMP ------------------------------------------
# rows: CXq, CYr, CYp, CZq, Clr, Clp, Cmq, Cnr, Cnp; columns: alpha -10..45 deg
DAMP = np.array(
    [
        [-0.267, 0.110, 0.308, 1.34, 2.08, 2.91, 2.76, 2.05, 1.50, 1.49, 1.83, 1.21],
        [0.882, 0.852, 0.876, 0.958, 0.962, 0.974, 0.819, 0.483, 0.590, 1.21, -0.493, -1.04],
        [-0.108, -0.108, -0.188, 0.110, 0.258, 0.226, 0.344, 0.362, 0.611, 0.529, 0.298, -2.27],
        [-8.80, -25.8, -28.9, -31.4, -31.2, -30.7, -27.7, -28.2, -29.0, -29.8, -38.3, -35.3],
        [-0.126, -0.026, 0.063, 0.113, 0.208, 0.230, 0.319, 0.437, 0.680, 0.100, 0.447, -0.330],
        [-0.360, -0.359, -0.443, -0.420, -0.383, -0.375, -0.329, -0.294, -0.230, -0.210, -0.120,
         -0.100],
        [-7.21, -0.540, -5.23, -5.26, -6.11, -6.64, -5.69, -6.00, -6.20, -6.40, -6.60, -6.00],
        [-0.380, -0.363, -0.378, -0.386, -0.370, -0.453, -0.550, -0.582, -0.595, -0.637, -1.02,
         -0.840],
        [0.061, 0.052, 0.052, -0.012, -0.013, -0.024, 0.050, 0.150, 0.130, 0.158, 0.240, 0.150],
    ]
)  # fmt: skip
DAMP_NAMES = ("CXq", "CYr", "CYp", "CZq", "Clr", "Clp", "Cmq", "Cnr", "Cnp")

# --- CX(alpha, elevator), function CX; rows: elevator -24, -12, 0, 12, 24 deg -----------------
CX = np.array(
    [
        [-0.099, -0.081, -0.081, -0.063, -0.025, 0.044, 0.097, 0.113, 0.145, 0.167, 0.174, 0.166],
        [-0.048, -0.038, -0.040, -0.021, 0.016, 0.083, 0.127, 0.137, 0.162, 0.177, 0.179, 0.167],
        [-0.022, -0.020, -0.021, -0.004, 0.032, 0.094, 0.128, 0.130, 0.154, 0.161, 0.155, 0.138],
        [-0.040, -0.038, -0.039, -0.025, 0.006, 0.062, 0.087, 0.085, 0.100, 0.110, 0.104, 0.091],
        [-0.083, -0.073, -0.076, -0.072, -0.046, 0.012, 0.024, 0.025, 0.043, 0.053, 0.047, 0.040],
    ]
)  # fmt: skip

# --- CZ(alpha), function CZ (times 1 - (beta/57.3)^2, minus 0.19 elevator/25) --------------
CZ = np.array(
    [0.770, 0.241, -0.100, -0.416, -0.731, -1.053, -1.366, -1.646, -1.917, -2.120, -2.248, -2.229]
)

# --- CM(alpha, elevator), function CM; rows: elevator -24, -12, 0, 12, 24 deg -----------------
CM = np.array(
    [
        [0.205, 0.168, 0.186, 0.196, 0.213, 0.251, 0.245, 0.238, 0.252, 0.231, 0.198, 0.192],
        [0.081, 0.077, 0.107, 0.110, 0.110, 0.141, 0.127, 0.119, 0.133, 0.108, 0.081, 0.093],
        [-0.046, -0.020, -0.009, -0.005, -0.006, 0.010, 0.006, -0.001, 0.014, 0.000, -0.013, 0.032],
        [-0.174, -0.145, -0.121, -0.127, -0.129, -0.102, -0.097, -0.113, -0.087, -0.084, -0.069,
         -0.006],
        [-0.259, -0.202, -0.184, -0.193, -0.199, -0.150, -0.160, -0.167, -0.104, -0.076, -0.041,
         -0.005],
    ]
)  # fmt: skip

# --- CL(alpha, |beta|), function CL (times sign(beta)); rows: |beta| 0, 5, ..., 30 deg ---------
CL = np.array(
    [
        [0.0] * 12,
        [-0.001, -0.004, -0.008, -0.012, -0.016, -0.019, -0.020, -0.020, -0.015, -0.008, -0.013,
         -0.015],
        [-0.003, -0.009, -0.017, -0.024, -0.030, -0.034, -0.040, -0.037, -0.016, -0.002, -0.010,
         -0.019],
        [-0.001, -0.010, -0.020, -0.030, -0.039, -0.044, -0.050, -0.049, -0.023, -0.006, -0.014,
         -0.027],
        [0.000, -0.010, -0.022, -0.034, -0.047, -0.046, -0.059, -0.061, -0.033, -0.036, -0.035,
         -0.035],
        [0.007, -0.010, -0.023, -0.034, -0.049, -0.046, -0.068, -0.071, -0.060, -0.058, -0.062,
         -0.059],
        [0.009, -0.011, -0.023, -0.037, -0.050, -0.047, -0.074, -0.079, -0.091, -0.076, -0.077,
         -0.076],
    ]
)  # fmt: skip

# --- CN(alpha, |beta|), function CN (times sign(beta)); rows: |beta| 0, 5, ..., 30 deg ---------
CN = np.array(
    [
        [0.0] * 12,
        [0.018, 0.019, 0.018, 0.019, 0.019, 0.018, 0.013, 0.007, 0.004, -0.014, -0.017, -0.033],
        [0.038, 0.042, 0.042, 0.042, 0.043, 0.039, 0.030, 0.017, 0.004, -0.035, -0.047, -0.057],
        [0.056, 0.057, 0.059, 0.058, 0.058, 0.053, 0.032, 0.012, 0.002, -0.046, -0.071, -0.073],
        [0.064, 0.077, 0.076, 0.074, 0.073, 0.057, 0.029, 0.007, 0.012, -0.034, -0.065, -0.041],
        [0.074, 0.086, 0.093, 0.089, 0.080, 0.062, 0.049, 0.022, 0.028, -0.012, -0.002, -0.013],
        [0.079, 0.090, 0.106, 0.106, 0.096, 0.080, 0.068, 0.030, 0.064, 0.015, 0.011, -0.001],
    ]
)  # fmt: skip

# --- Control derivatives, functions DLDA, DLDR, DNDA, DNDR; rows: beta -30, -20, ..., 30 deg --
# (multiplied by aileron/20 and rudder/30 in the build-up)
DLDA = np.array(
    [
        [-0.041, -0.052, -0.053, -0.056, -0.050, -0.056, -0.082, -0.059, -0.042, -0.038, -0.027,
         -0.017],
        [-0.041, -0.053, -0.053, -0.053, -0.050, -0.051, -0.066, -0.043, -0.038, -0.027, -0.023,
         -0.016],
        [-0.042, -0.053, -0.052, -0.051, -0.049, -0.049, -0.043, -0.035, -0.026, -0.016, -0.018,
         -0.014],
        [-0.040, -0.052, -0.051, -0.052, -0.048, -0.048, -0.042, -0.037, -0.031, -0.026, -0.017,
         -0.012],
        [-0.043, -0.049, -0.048, -0.049, -0.043, -0.042, -0.042, -0.036, -0.025, -0.021, -0.016,
         -0.011],
        [-0.044, -0.048, -0.048, -0.047, -0.042, -0.041, -0.020, -0.028, -0.013, -0.014, -0.011,
         -0.010],
        [-0.043, -0.049, -0.047, -0.045, -0.042, -0.037, -0.003, -0.013, -0.010, -0.003, -0.007,
         -0.008],
    ]
)  # fmt: skip
DLDR = np.array(
    [
        [0.005, 0.017, 0.014, 0.010, -0.005, 0.009, 0.019, 0.005, 0.000, -0.005, -0.011, 0.008],
        [0.007, 0.016, 0.014, 0.014, 0.013, 0.009, 0.012, 0.005, 0.000, 0.004, 0.009, 0.007],
        [0.013, 0.013, 0.011, 0.012, 0.011, 0.009, 0.008, 0.005, -0.002, 0.005, 0.003, 0.005],
        [0.018, 0.015, 0.015, 0.014, 0.014, 0.014, 0.014, 0.015, 0.013, 0.011, 0.006, 0.001],
        [0.015, 0.014, 0.013, 0.013, 0.012, 0.011, 0.011, 0.010, 0.008, 0.008, 0.007, 0.003],
        [0.021, 0.011, 0.010, 0.011, 0.010, 0.009, 0.008, 0.010, 0.006, 0.005, 0.000, 0.001],
        [0.023, 0.010, 0.011, 0.011, 0.011, 0.010, 0.008, 0.010, 0.006, 0.014, 0.020, 0.000],
    ]
)  # fmt: skip
DNDA = np.array(
    [
        [0.001, -0.027, -0.017, -0.013, -0.012, -0.016, 0.001, 0.017, 0.011, 0.017, 0.008, 0.016],
        [0.002, -0.014, -0.016, -0.016, -0.014, -0.019, -0.021, 0.002, 0.012, 0.016, 0.015, 0.011],
        [-0.006, -0.008, -0.006, -0.006, -0.005, -0.008, -0.005, 0.007, 0.004, 0.007, 0.006, 0.006],
        [-0.011, -0.011, -0.010, -0.009, -0.008, -0.006, 0.000, 0.004, 0.007, 0.010, 0.004, 0.010],
        [-0.015, -0.015, -0.014, -0.012, -0.011, -0.008, -0.002, 0.002, 0.006, 0.012, 0.011, 0.011],
        [-0.024, -0.010, -0.004, -0.002, -0.001, 0.003, 0.014, 0.006, -0.001, 0.004, 0.004, 0.006],
        [-0.022, 0.002, -0.003, -0.005, -0.003, -0.001, -0.009, -0.009, -0.001, 0.003, -0.002,
         0.001],
    ]
)  # fmt: skip
DNDR = np.array(
    [
        [-0.018, -0.052, -0.052, -0.052, -0.054, -0.049, -0.059, -0.051, -0.030, -0.037, -0.026,
         -0.013],
        [-0.028, -0.051, -0.043, -0.046, -0.045, -0.049, -0.057, -0.052, -0.030, -0.033, -0.030,
         -0.008],
        [-0.037, -0.041, -0.038, -0.040, -0.040, -0.038, -0.037, -0.030, -0.027, -0.024, -0.019,
         -0.013],
        [-0.048, -0.045, -0.045, -0.045, -0.044, -0.045, -0.047, -0.048, -0.049, -0.045, -0.033,
         -0.016],
        [-0.043, -0.044, -0.041, -0.041, -0.040, -0.038, -0.034, -0.035, -0.035, -0.029, -0.022,
         -0.009],
        [-0.052, -0.034, -0.036, -0.036, -0.035, -0.028, -0.024, -0.023, -0.020, -0.016, -0.010,
         -0.014],
        [-0.062, -0.034, -0.027, -0.028, -0.027, -0.027, -0.023, -0.023, -0.019, -0.009, -0.025,
         -0.010],
    ]
)  # fmt: skip

# --- Side force, function CY, and the elevator term of CZ ----------------------------------
CY_BETA_PER_DEG = -0.02
CY_AIL = 0.021  # per (aileron / 20 deg)
CY_RUD = 0.086  # per (rudder / 30 deg)
CZ_ELEVATOR = -0.19  # per (elevator / 25 deg)
AIL_NORM_DEG = 20.0
RUD_NORM_DEG = 30.0
ELE_NORM_DEG = 25.0
CZ_BETA_RAD = 57.3  # the textbook's deg-per-rad in (1 - (beta/57.3)^2)

# --- Engine (Stevens & Lewis, functions TGEAR, PDOT, RTAU, THRUST) --------------------------
# Thrust tables in lbf; rows: Mach 0, 0.2, ..., 1.0; columns: altitude 0, 10k, ..., 50k ft.
THRUST_IDLE = np.array(
    [
        [1060.0, 670.0, 880.0, 1140.0, 1500.0, 1860.0],
        [635.0, 425.0, 690.0, 1010.0, 1330.0, 1700.0],
        [60.0, 25.0, 345.0, 755.0, 1130.0, 1525.0],
        [-1020.0, -710.0, -300.0, 350.0, 910.0, 1360.0],
        [-2700.0, -1900.0, -1300.0, -247.0, 600.0, 1100.0],
        [-3600.0, -1400.0, -595.0, -342.0, -200.0, 700.0],
    ]
)
THRUST_MIL = np.array(
    [
        [12680.0, 9150.0, 6200.0, 3950.0, 2450.0, 1400.0],
        [12680.0, 9150.0, 6313.0, 4040.0, 2470.0, 1400.0],
        [12610.0, 9312.0, 6610.0, 4290.0, 2600.0, 1560.0],
        [12640.0, 9839.0, 7090.0, 4660.0, 2840.0, 1660.0],
        [12390.0, 10176.0, 7750.0, 5320.0, 3250.0, 1930.0],
        [11680.0, 9848.0, 8050.0, 6100.0, 3800.0, 2310.0],
    ]
)
THRUST_MAX = np.array(
    [
        [20000.0, 15000.0, 10800.0, 7000.0, 4000.0, 2500.0],
        [21420.0, 15700.0, 11225.0, 7323.0, 4435.0, 2600.0],
        [22700.0, 16860.0, 12250.0, 8154.0, 5000.0, 2835.0],
        [24240.0, 18910.0, 13760.0, 9285.0, 5700.0, 3215.0],
        [26070.0, 21075.0, 15975.0, 11115.0, 6860.0, 3950.0],
        [28886.0, 23319.0, 18300.0, 13484.0, 8642.0, 5057.0],
    ]
)
TGEAR_BREAK = 0.77  # throttle at which the power-command slope changes
TGEAR_LOW_SLOPE = 64.94  # percent power per unit throttle below the break
TGEAR_HIGH_SLOPE = 217.38
TGEAR_HIGH_OFFSET = 117.38
POWER_MIL = 50.0  # percent power at military thrust
POWER_AFTERBURNER_RATE = 5.0  # 1/s when both power levels are in afterburner

# --- Actuators: NASA TP-1538's surface limits and 20.2 rad/s first-order servos, as used in the
# Stevens & Lewis F-16 examples and quoted by the thesis (elevator 25 deg / 60 deg/s, aileron
# 21.5 deg / 80 deg/s, rudder 30 deg / 120 deg/s).
ACTUATOR_TIME_CONSTANT_S = 1.0 / 20.2  # first-order lag, all three surfaces
ELEVATOR_LIMIT_DEG = 25.0
AILERON_LIMIT_DEG = 21.5
RUDDER_LIMIT_DEG = 30.0
ELEVATOR_RATE_DPS = 60.0
AILERON_RATE_DPS = 80.0
RUDDER_RATE_DPS = 120.0
