name: stale_plant
description: At 10 s the plant's state frames freeze for 0.16 s (8 cycles, same counter and payload); the controller extrapolates within its 0.2 s bound.
track: oval
laps: 1
policy: auto
faults:
  - {type: stale, messages: [VehPosition, VehMotion, VehDynamics], start: 10.0, end: 10.16}
criteria:
  max_abs_lat_m: {max: 2.0}
  safe_stop: {equals: false}
  rejected.counter: {min: 24}
  extrapolated_cycles: {min: 8}
  max_stale_cycles: {equals: 8}
