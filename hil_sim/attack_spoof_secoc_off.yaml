name: attack_spoof_secoc_off
description: "The negative control of attack_spoof.yaml: the same forged frames with SecOC switched off (an unsafe configuration that still runs). E2E alone accepts them (valid CRC and counter): the forged commands take over the car, which leaves the track (the run aborts at 10 m lateral deviation)."
track: oval
laps: 1
policy: auto
logs: []
secoc: {enabled: false}
attacks:
  - {type: spoof, messages: [ActuatorCmd, WeightSelect], start: 2.0, seed: 1}
criteria:
  secoc.enabled: {equals: false}
  attack_frames_accepted: {min: 50}
  stopped_early: {equals: true}
  max_abs_lat_m: {min: 10.0}
