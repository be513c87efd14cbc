name: stale_long
description: "At 10 s the plant's state frames freeze for good; past the 0.2 s extrapolation bound the controller latches the driver's safe stop - -3 m/s^2 at the jerk limit, steering along its last converged plan by the distance dead-reckoned (the command less drag and rolling resistance), then along the reference's curvature - to standstill within 2 m of the path on the oval (docs/sil.md)."
track: oval
duration: 20.0
abort_lat_m: 50.0
policy: auto
faults:
  - {type: stale, messages: [VehPosition, VehMotion, VehDynamics], start: 10.0}
criteria:
  safe_stop: {equals: true}
  safe_stop_t: {max: 10.25}
  max_stale_cycles: {min: 11}
  stopped_early: {equals: false}
  rest_lat_m: {max: 2.0}
  safe_stop_max_lat_m: {max: 2.0}
