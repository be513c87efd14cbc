# A second plant FMU from the same sources: other variable names, speeds in km/h, angles in degrees,
# lateral velocity positive to the right. Shows "bring your own plant": fmus/maps/kmh_deg.yaml ties
# it to the controller's SI signals and the closed loop drives the same trajectory.
#
# Per signal key (see fmus/variables.yaml): name, unit (from its `units`) and sign (+1/-1, applied
# on top of the unit factor: SI = sign * factor * value + offset).
model_name: VehiclePlantKmhDeg
description: "wmpc-fmi vehicle plant (km/h, degrees, other names)"
inputs:
  a: {name: accel_cmd}
  delta_dot: {name: steer_rate_deg, unit: deg/s}
states:
  x: {name: pos_east}
  y: {name: pos_north}
  psi: {name: heading_deg, unit: deg}
  v_lon: {name: speed_fwd_kmh, unit: km/h}
  v_lat: {name: speed_right_kmh, unit: km/h, sign: -1}
  r: {name: yaw_rate_deg, unit: deg/s}
  delta: {name: steer_angle_deg, unit: deg}
derived:
  speed: {name: ground_speed_kmh, unit: km/h}
  alpha_f: {name: slip_front_deg, unit: deg}
  alpha_r: {name: slip_rear_deg, unit: deg}
parameters:
  m: {name: vehicle_mass}
  I_z: {name: yaw_inertia}
initial:
  x: {name: pos_east_0}
  y: {name: pos_north_0}
  psi: {name: heading_deg_0, unit: deg}
  v_lon: {name: speed_fwd_kmh_0, unit: km/h}
  v_lat: {name: speed_right_kmh_0, unit: km/h, sign: -1}
  r: {name: yaw_rate_deg_0, unit: deg/s}
  delta: {name: steer_angle_deg_0, unit: deg}
