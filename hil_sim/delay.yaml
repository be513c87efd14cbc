name: delay
description: From 5 s to 30 s the vehicle state frames arrive 2 cycles (40 ms) late.
track: oval
laps: 1
policy: auto
faults:
  - {type: delay, messages: [VehPosition, VehMotion, VehDynamics], cycles: 2, start: 5.0, end: 30.0}
criteria:
  max_abs_lat_m: {max: 2.0}
  safe_stop: {equals: false}
  extrapolated_cycles: {min: 2}
  rejected_total: {max: 0}
