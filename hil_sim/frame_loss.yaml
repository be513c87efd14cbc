name: frame_loss
description: From 5 s on, 10 % of the state frames and of the actuator commands are lost (independently per frame).
track: oval
laps: 1
policy: auto
faults:
  - {type: loss, messages: [VehPosition, VehMotion, VehDynamics], rate: 0.1, start: 5.0, seed: 1}
  - {type: loss, messages: [ActuatorCmd], rate: 0.1, start: 5.0, seed: 2}
criteria:
  max_abs_lat_m: {max: 2.0}
  safe_stop: {equals: false}
  fallbacks: {max: 0}
  extrapolated_cycles: {min: 10}
  plant.cmd_missing: {min: 10}
