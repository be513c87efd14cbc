name: attack_flood_partial
description: "From 2 s the highest-priority flood takes 90 % of the bus time of every cycle. The nodes' frames need 7.5 % (worst-case stuffing, CAN FD data phase at 2 Mbit/s for the secured frames), so every one still wins bus time in its cycle: nothing is lost and the lap is the nominal one. (Above about 92 % frames are lost; attack_flood.yaml saturates.)"
track: oval
laps: 1
policy: auto
logs: []
attacks:
  - {type: flood, load: 0.9, frame_id: 0, start: 2.0}
compare_nominal: true
criteria:
  attack_frames_accepted: {equals: 0}
  attack_frames_sent: {min: 150000}
  lost_arbitration.ActuatorCmd: {max: 0}
  lost_arbitration.VehPosition: {max: 0}
  nominal.rms_lat_m.rel_diff: {abs_max: 0.01}
  nominal.completed: {equals: true}
  safe_stop: {equals: false}
