name: attack_wrong_key
description: "From 2 s an attacker provisioned with another AES-128 key sends, every cycle, ActuatorCmd and WeightSelect frames with a valid E2E CRC and counter, the right next freshness value and a real CMAC under its key. SecOC rejects every one (secoc_mac); the lap is the nominal one."
track: oval
laps: 1
policy: auto
logs: []
attacks:
  - {type: wrong_key, messages: [ActuatorCmd, WeightSelect], start: 2.0}
compare_nominal: true
criteria:
  attack_frames_accepted: {equals: 0}
  attack_frames_sent: {min: 4500}
  secoc.rejected.PLANT.secoc_mac: {min: 2250}
  secoc.rejected.NMPC_ECU.secoc_mac: {min: 2250}
  nominal.rms_lat_m.rel_diff: {abs_max: 0.01}
  nominal.completed: {equals: true}
  stopped_early: {equals: false}
  safe_stop: {equals: false}
