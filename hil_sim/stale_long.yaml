name: stale_long
description: "At 10 s the plant's state frames freeze for good; past the 0.2 s extrapolation bound the controller latches the driver's safe stop - -3 m/s^2 at the jerk limit, steering along its last converged plan by the distance dead-reckoned, then held - to standstill (2.9 m from the path on the oval; it was 10 m with the steering held)."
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
