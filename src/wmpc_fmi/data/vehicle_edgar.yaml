# The research car of the paper (VW T7 "EDGAR"), the single source of vehicle facts in wmpc-fmi.
# Values from the authors' public parameter files (bzarr/TUM-CONTROL, see DESIGN.md).
# The NMPC prediction model, the plant, the plant C code and the FMU are all generated from this file.
name: edgar
chassis:
  m: 2520.0        # mass [kg]
  I_z: 13600.0     # yaw inertia [kg m^2]
  l_f: 1.484       # CoG to front axle [m]
  l_r: 1.644       # CoG to rear axle [m]
  rho: 1.225       # air density [kg/m^3]
  S: 2.9           # frontal area [m^2]
  c_d: 0.35        # drag coefficient [-]
  c_roll: 0.01     # rolling resistance coefficient on static axle loads [-]
  g: 9.81          # gravity [m/s^2]
  width: 1.941     # outer width [m]
  length: 4.973    # outer length [m]
tyre:
  # simplified Pacejka F_y = D sin(C atan(B a - E (B a - atan(B a)))), D = mu_* F_z,static
  B_f: 10.0
  C_f: 1.3
  mu_f: 1.2        # D_f = mu_f * F_z,f
  E_f: 0.97
  B_r: 10.0
  C_r: 1.6
  mu_r: 2.1        # D_r = mu_r * F_z,r
  E_r: 0.97
  v_slip_min: 1.0  # speed below which slip angles use this speed instead [m/s]
limits:
  delta_max: 0.610865   # |steering angle| [rad]
  delta_dot_max: 0.322  # |steering rate| [rad/s]
  jerk_min: -8.0        # [m/s^3]
  jerk_max: 6.0
  a_min: -3.5           # [m/s^2]
  a_max: 2.5
  v_max: 37.5           # [m/s]
# g-g-v limits: rows of (v [m/s], a_x,max, a_x,min, a_y,max [m/s^2]), linear in v between rows.
ggv:
  - [0.0,   3.0, -4.5, 5.886]
  - [4.0,   3.0, -4.5, 5.886]
  - [8.0,   3.0, -4.5, 5.886]
  - [11.11, 3.0, -4.5, 5.886]
  - [12.0,  2.5, -3.5, 5.886]
  - [20.0,  2.5, -3.5, 5.886]
  - [24.0,  2.5, -3.5, 5.886]
  - [28.0,  2.5, -3.5, 5.886]
  - [32.0,  2.5, -3.5, 5.886]
  - [37.5,  2.5, -3.5, 5.886]
