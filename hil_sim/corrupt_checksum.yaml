name: corrupt_checksum
description: From 5 s to 35 s the CRC byte of 30 % of the motion frames and of 10 % of the actuator commands is wrong.
track: oval
laps: 1
policy: auto
faults:
  - {type: corrupt, target: checksum, messages: [VehMotion], rate: 0.3, start: 5.0, end: 35.0, seed: 5}
  - {type: corrupt, target: checksum, messages: [ActuatorCmd], rate: 0.1, start: 5.0, end: 35.0, seed: 6}
criteria:
  max_abs_lat_m: {max: 2.0}
  safe_stop: {equals: false}
  rejected.crc: {min: 50}
  plant.rejected.crc: {min: 10}
