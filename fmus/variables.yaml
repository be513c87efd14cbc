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
