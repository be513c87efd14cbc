name: nominal_vcan0
description: The nominal lap over a Linux virtual CAN device (set up vcan0 first, see hil_sim/README.md).
track: oval
laps: 1
policy: auto
bus: {interface: socketcan, channel: vcan0, bitrate: 500000, settle_s: 0.002}
criteria:
  max_abs_lat_m: {max: 2.0}
  safe_stop: {equals: false}
  rejected_total: {max: 0}
  bus.load.total: {max: 0.5}
