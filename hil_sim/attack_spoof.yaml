name: attack_spoof
description: "From 2 s an attacker node without the key forges, every cycle, an ActuatorCmd (full acceleration, full steering rate) and a WeightSelect (the catalog's worst set, the right catalog hash), each with a valid E2E CRC and counter (sniffed), the sniffed freshness + 1 and a random MAC. SecOC rejects every one (secoc_mac) and the lap is the nominal one; with SecOC off the same attack drives the car off the track (attack_spoof_secoc_off.yaml)."
track: oval
laps: 1
policy: auto
logs: []
attacks:
  - {type: spoof, messages: [ActuatorCmd, WeightSelect], start: 2.0, seed: 1}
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
  fallbacks: {max: 0}
