name: wrong_hash
description: From 5 s on the policy ECU sends selections for another catalog (wrong catalog hash); the controller holds the last valid set, then falls back to the default set.
track: oval
laps: 1
policy: auto
faults:
  - {type: wrong_hash, start: 5.0}
criteria:
  max_abs_lat_m: {max: 2.0}
  safe_stop: {equals: false}
  rejected.hash: {min: 10}
  fallbacks: {equals: 1}
