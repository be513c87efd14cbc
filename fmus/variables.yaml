# Variables of the vehicle plant FMU, one entry per signal, in value-reference order (vr 1, 2, ...;
# vr 0 is time). The C wrapper (fmus/src/vehicle_plant_fmu.c) knows only the layout below
# [inputs | states | derived | parameters | initial states]; wmpc_fmi.export.fmu checks that the
# signal keys match the vehicle model (wmpc_fmi.vehicle.model: PLANT_INPUT_NAMES, PLANT_STATE_NAMES,
# DERIVED_NAMES, PLANT_PARAM_NAMES) and writes names, units and start values into
# modelDescription.xml and fmu_config.h. Parameter start values come from the vehicle file.
#
# Per signal: key (the model's name), name (FMU variable name), unit (one of `units`), description; every
# input, parameter and initial state also has min and max [SI]: the range declared in modelDescription.xml
# (both inclusive, FMI 2.0 section 2.2.7) and the one fmi2SetReal enforces (a value outside is refused
# with fmi2Error and a logged message). The ranges hold any road vehicle with margin; the packaged
# vehicle's values must lie inside them (checked at build).
units:
  # name: SI base-unit exponents, and factor/offset with SI = factor * value + offset (FMI 2.0 2.2.2)
  s: {s: 1}
  m: {m: 1}
  rad: {rad: 1}
  m/s: {m: 1, s: -1}
  m/s2: {m: 1, s: -2}
  rad/s: {rad: 1, s: -1}
  N: {kg: 1, m: 1, s: -2}
  kg: {kg: 1}
  kg.m2: {kg: 1, m: 2}
  kg/m3: {kg: 1, m: -3}
  m2: {m: 2}
  "1": {}
  "1/rad": {rad: -1}
  km/h: {m: 1, s: -1, factor: 0.2777777777777778}
  deg: {rad: 1, factor: 0.017453292519943295}
  deg/s: {rad: 1, s: -1, factor: 0.017453292519943295}

inputs:
  - {key: a, name: a_req, unit: m/s2, min: -50, max: 50,
     description: "Longitudinal acceleration request (drive/brake force over mass); braking stops the car at standstill, it never reverses"}
  - {key: delta_dot, name: delta_dot, unit: rad/s, min: -10, max: 10, description: "Steering angle rate request"}

states:
  - {key: x, name: x, unit: m, description: "Position east of the centre of gravity (ENU)"}
  - {key: y, name: y, unit: m, description: "Position north of the centre of gravity (ENU)"}
  - {key: psi, name: psi, unit: rad, description: "Yaw angle, counter-clockwise from east"}
  - {key: v_lon, name: v_lon, unit: m/s, description: "Longitudinal velocity in the body frame"}
  - {key: v_lat, name: v_lat, unit: m/s, description: "Lateral velocity in the body frame (positive left)"}
  - {key: r, name: r, unit: rad/s, description: "Yaw rate"}
  - {key: delta, name: delta, unit: rad, description: "Front wheel steering angle"}

derived:
  - {key: speed, name: speed, unit: m/s, description: "Speed over ground sqrt(v_lon^2 + v_lat^2)"}
  - {key: a_lat, name: a_lat, unit: m/s2, description: "Lateral acceleration v_lon r + dv_lat/dt"}
  - {key: alpha_f, name: alpha_f, unit: rad, description: "Front slip angle"}
  - {key: alpha_r, name: alpha_r, unit: rad, description: "Rear slip angle"}
  - {key: F_yf, name: F_yf, unit: N, description: "Front lateral tyre force (simplified Pacejka)"}
  - {key: F_yr, name: F_yr, unit: N, description: "Rear lateral tyre force (simplified Pacejka)"}

parameters:
  - {key: m, name: m, unit: kg, min: 100, max: 100000, description: "Vehicle mass"}
  - {key: I_z, name: I_z, unit: kg.m2, min: 10, max: 1000000, description: "Yaw moment of inertia"}
  - {key: l_f, name: l_f, unit: m, min: 0.1, max: 10, description: "Distance centre of gravity to front axle"}
  - {key: l_r, name: l_r, unit: m, min: 0.1, max: 10, description: "Distance centre of gravity to rear axle"}
  - {key: rho, name: rho, unit: kg/m3, min: 0.1, max: 2, description: "Air density"}
  - {key: S, name: S, unit: m2, min: 0.1, max: 50, description: "Frontal area"}
  - {key: c_d, name: c_d, unit: "1", min: 0, max: 3, description: "Aerodynamic drag coefficient"}
  - {key: c_roll, name: c_roll, unit: "1", min: 0, max: 0.5, description: "Rolling resistance coefficient on static axle loads"}
  - {key: g, name: g, unit: m/s2, min: 1, max: 30, description: "Gravitational acceleration"}
  - {key: B_f, name: B_f, unit: "1/rad", min: 0.1, max: 100, description: "Front tyre stiffness factor B (Pacejka)"}
  - {key: C_f, name: C_f, unit: "1", min: 0.1, max: 3, description: "Front tyre shape factor C (Pacejka)"}
  - {key: mu_f, name: mu_f, unit: "1", min: 0.05, max: 5, description: "Front tyre peak factor: D_f = mu_f F_z,f (static load)"}
  - {key: E_f, name: E_f, unit: "1", min: -10, max: 1, description: "Front tyre curvature factor E (Pacejka)"}
  - {key: B_r, name: B_r, unit: "1/rad", min: 0.1, max: 100, description: "Rear tyre stiffness factor B (Pacejka)"}
  - {key: C_r, name: C_r, unit: "1", min: 0.1, max: 3, description: "Rear tyre shape factor C (Pacejka)"}
  - {key: mu_r, name: mu_r, unit: "1", min: 0.05, max: 5, description: "Rear tyre peak factor: D_r = mu_r F_z,r (static load)"}
  - {key: E_r, name: E_r, unit: "1", min: -10, max: 1, description: "Rear tyre curvature factor E (Pacejka)"}
  - {key: v_slip_min, name: v_slip_min, unit: m/s, min: 0.01, max: 10, description: "Speed below which slip angles use this speed (low-speed guard)"}

initial:
  # one per state, same order as `states`
  - {key: x, name: x0, unit: m, min: -1000000, max: 1000000, description: "Initial east position", start: 0.0}
  - {key: y, name: y0, unit: m, min: -1000000, max: 1000000, description: "Initial north position", start: 0.0}
  - {key: psi, name: psi0, unit: rad, min: -100, max: 100, description: "Initial yaw angle", start: 0.0}
  - {key: v_lon, name: v0, unit: m/s, min: 0, max: 100, description: "Initial longitudinal velocity", start: 0.0}
  - {key: v_lat, name: v_lat0, unit: m/s, min: -50, max: 50, description: "Initial lateral velocity", start: 0.0}
  - {key: r, name: r0, unit: rad/s, min: -10, max: 10, description: "Initial yaw rate", start: 0.0}
  - {key: delta, name: delta0, unit: rad, min: -1.5, max: 1.5, description: "Initial steering angle", start: 0.0}

# The plant that is not the model (wmpc_fmi.sim.perturb, docs/envelope.md): actuators in front of the plant
# step and sensors behind it, the same arithmetic as the Python and the C loop (docs/fmu.md). All zero: the
# plain plant, bit for bit. Ranges are those a perturbation file may give (sim.perturb: MAX_DELAY_S, MAX_LAG_S).
perturbation:
  - {key: delay_accel, name: delay_accel, unit: s, min: 0, max: 2.5, start: 0.0,
     description: "Pure delay of the acceleration request (a delay that is not a whole number of steps applies the step's mean of the delayed held requests)"}
  - {key: delay_steer, name: delay_steer, unit: s, min: 0, max: 2.5, start: 0.0, description: "Pure delay of the steering rate request"}
  - {key: lag_accel, name: lag_accel, unit: s, min: 0, max: 10, start: 0.0,
     description: "First-order lag time constant of the acceleration actuator, after the delay (0: none)"}
  - {key: lag_steer, name: lag_steer, unit: s, min: 0, max: 10, start: 0.0, description: "First-order lag time constant of the steering actuator (0: none)"}
  - {key: noise_pos, name: noise_pos, unit: m, min: 0, max: 100, start: 0.0, description: "Measurement noise std on x_meas and y_meas"}
  - {key: noise_yaw, name: noise_yaw, unit: rad, min: 0, max: 100, start: 0.0, description: "Measurement noise std on psi_meas"}
  - {key: noise_vel, name: noise_vel, unit: m/s, min: 0, max: 100, start: 0.0, description: "Measurement noise std on v_lon_meas and v_lat_meas"}
  - {key: noise_yaw_rate, name: noise_yaw_rate, unit: rad/s, min: 0, max: 100, start: 0.0, description: "Measurement noise std on r_meas"}
  - {key: noise_seed, name: noise_seed, unit: "1", min: 0, max: 9007199254740992, start: 0.0,
     description: "Seed of the measurement noise (a whole number; the noise of step n depends only on seed and n)"}
  - {key: a0, name: a_applied0, unit: m/s2, min: -50, max: 50, start: 0.0,
     description: "Acceleration the actuators hold before the first request (the delay buffer and the lag start there)"}

applied:
  # what the plant got in the last step, after delay and lag (one per input)
  - {key: a, name: a_applied, unit: m/s2, description: "Acceleration the plant got (the request after delay and lag)"}
  - {key: delta_dot, name: delta_dot_applied, unit: rad/s, description: "Steering rate the plant got (after delay and lag)"}

measured:
  # the states with the measurement noise (one per state; none on delta)
  - {key: x, name: x_meas, unit: m, description: "Measured x (x plus noise)"}
  - {key: y, name: y_meas, unit: m, description: "Measured y"}
  - {key: psi, name: psi_meas, unit: rad, description: "Measured yaw angle"}
  - {key: v_lon, name: v_lon_meas, unit: m/s, description: "Measured longitudinal velocity"}
  - {key: v_lat, name: v_lat_meas, unit: m/s, description: "Measured lateral velocity"}
  - {key: r, name: r_meas, unit: rad/s, description: "Measured yaw rate"}
  - {key: delta, name: delta_meas, unit: rad, description: "Measured steering angle (no noise: delta)"}
