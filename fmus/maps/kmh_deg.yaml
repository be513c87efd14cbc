# Plant mapping for fmus/variants/kmh_deg.yaml (VehiclePlantKmhDeg.fmu), written as a user would
# for an FMU they bring: it ties FMU variables to the controller's SI signals.
#
#   controller value [SI] = sign * scale * FMU value + offset        (scale > 0, sign +1 or -1)
#
# Sections: inputs (a, delta_dot), outputs (the seven states x, y, psi, v_lon, v_lat, r, delta;
# derived signals optional), initial (state -> FMU parameter set at reset; x, y, psi, v_lon required),
# parameters (optional: vehicle parameter -> FMU parameter, set from the vehicle file).
inputs:
  a: {name: accel_cmd}
  delta_dot: {name: steer_rate_deg, scale: 0.017453292519943295}
outputs:
  x: {name: pos_east}
  y: {name: pos_north}
  psi: {name: heading_deg, scale: 0.017453292519943295}
  v_lon: {name: speed_fwd_kmh, scale: 0.2777777777777778}
  v_lat: {name: speed_right_kmh, scale: 0.2777777777777778, sign: -1}
  r: {name: yaw_rate_deg, scale: 0.017453292519943295}
  delta: {name: steer_angle_deg, scale: 0.017453292519943295}
  speed: {name: ground_speed_kmh, scale: 0.2777777777777778}
  a_lat: {name: a_lat}
initial:
  x: {name: pos_east_0}
  y: {name: pos_north_0}
  psi: {name: heading_deg_0, scale: 0.017453292519943295}
  v_lon: {name: speed_fwd_kmh_0, scale: 0.2777777777777778}
  v_lat: {name: speed_right_kmh_0, scale: 0.2777777777777778, sign: -1}
  r: {name: yaw_rate_deg_0, scale: 0.017453292519943295}
  delta: {name: steer_angle_deg_0, scale: 0.017453292519943295}
parameters:
  m: {name: vehicle_mass}
  I_z: {name: yaw_inertia}
  l_f: {name: l_f}
  l_r: {name: l_r}
