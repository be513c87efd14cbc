name: bad_index
description: From 5 s on the selections carry set index 255, outside the catalog; the controller holds the last valid set, then falls back to the default set.
track: oval
laps: 1
policy: auto
faults:
  - {type: bad_index, value: 255, start: 5.0}
criteria:
  max_abs_lat_m: {max: 2.0}
  safe_stop: {equals: false}
  rejected.range: {min: 10}
  fallbacks: {equals: 1}
