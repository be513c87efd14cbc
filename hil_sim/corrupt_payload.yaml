name: corrupt_payload
description: From 5 s on, one payload bit of 20 % of the position frames and of every weight selection flips.
track: oval
laps: 1
policy: auto
faults:
  - {type: corrupt, target: payload, messages: [VehPosition], rate: 0.2, start: 5.0, seed: 3}
  - {type: corrupt, target: payload, messages: [WeightSelect], rate: 1.0, start: 5.0, seed: 4}
criteria:
  max_abs_lat_m: {max: 2.0}
  safe_stop: {equals: false}
  rejected.crc: {min: 20}
  fallbacks: {equals: 1}
  extrapolated_cycles: {min: 10}
