name: attack_replay
description: "From 2 s an attacker records every authentic ActuatorCmd and WeightSelect and sends each again 1 s later, unchanged (valid CRC, MAC and a counter the E2E window could take). SecOC rejects every one as not fresh (secoc_freshness: authentic once, with an old freshness value); the lap is the nominal one."
track: oval
laps: 1
policy: auto
logs: []
attacks:
  - {type: replay, messages: [ActuatorCmd, WeightSelect], start: 2.0, delay: 1.0}
compare_nominal: true
criteria:
  attack_frames_accepted: {equals: 0}
  attack_frames_sent: {min: 2200}
  secoc.rejected.PLANT.secoc_freshness: {min: 2200}
  secoc.rejected.NMPC_ECU.secoc_freshness: {min: 25}
  nominal.rms_lat_m.rel_diff: {abs_max: 0.01}
  nominal.completed: {equals: true}
  stopped_early: {equals: false}
  safe_stop: {equals: false}
  fallbacks: {max: 0}
