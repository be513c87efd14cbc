name: nominal_vcan0_realtime
description: 20 s over vcan0 paced to the wall clock (50 cycles per second); watch it with `candump vcan0` or `python -m can.viewer -i socketcan -c vcan0`.
track: oval
duration: 20.0
policy: auto
realtime: true
bus: {interface: socketcan, channel: vcan0, bitrate: 500000}
criteria:
  max_abs_lat_m: {max: 2.0}
  safe_stop: {equals: false}
  realtime_overruns: {max: 50}
