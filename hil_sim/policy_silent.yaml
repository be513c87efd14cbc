name: policy_silent
description: The policy ECU goes silent at 5 s; the controller holds the last valid set for the timeout (3.4 s), then falls back to the default set.
track: oval
laps: 1
policy: auto
faults:
  - {type: silence, messages: [WeightSelect], start: 5.0}
criteria:
  max_abs_lat_m: {max: 2.0}
  safe_stop: {equals: false}
  fallbacks: {equals: 1}
  rejected_total: {max: 0}
