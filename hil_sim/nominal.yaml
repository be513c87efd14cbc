name: nominal
description: One lap of the oval with the policy choosing the weight set, no faults; checked against the in-process evaluation.
track: oval
laps: 1
policy: auto
compare_in_process: true
bus: {interface: virtual, channel: wmpc_sil, bitrate: 500000}
criteria:
  max_abs_lat_m: {max: 2.0}
  safe_stop: {equals: false}
  rejected_total: {max: 0}
  fallbacks: {max: 0}
  bus.load.total: {max: 0.5}
  in_process_completed: {equals: true}
  in_process.rms_lat_m.ok: {equals: true}       # within 5 % (or the bus-resolution floor, docs/sil.md)
  in_process.max_abs_lat_m.ok: {equals: true}
  in_process.rms_vel_mps.ok: {equals: true}
  in_process.max_abs_vel_mps.ok: {equals: true}
