name: attack_brute_force
description: "For the whole lap an attacker sends a forged ActuatorCmd at the frame rate (50 Hz, one per cycle after the controller's), its 24-bit truncated MAC counting through the values. Each try succeeds with probability 2^-24 (P01, one freshness candidate): about 1.5e-4 over the lap's 2450 tries, so 0 accepted is the expected outcome; the summary reports the probability (attack_forgery_probability). The lap is the nominal one."
track: oval
laps: 1
policy: auto
logs: []
attacks:
  - {type: brute_force, messages: [ActuatorCmd], start: 0.0, seed: 3}
compare_nominal: true
criteria:
  attack_frames_accepted: {equals: 0}
  attack_frames_sent: {min: 2400}
  secoc.rejected.PLANT.secoc_mac: {min: 2400}
  attack_forgery_probability: {max: 0.001}
  nominal.rms_lat_m.rel_diff: {abs_max: 0.01}
  nominal.completed: {equals: true}
  stopped_early: {equals: false}
  safe_stop: {equals: false}
