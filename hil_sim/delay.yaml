name: delay
description: From 5 s to 30 s the vehicle state frames arrive 3 cycles (60 ms) late.
track: oval
laps: 1
policy: auto
faults:
  - {type: delay, messages: [VehPosition, VehMotion, VehDynamics], cycles: 3, start: 5.0, end: 30.0}
criteria:
  max_abs_lat_m: {max: 2.0}
  safe_stop: {equals: false}
  extrapolated_cycles: {min: 3}
  rejected_total: {max: 0}
