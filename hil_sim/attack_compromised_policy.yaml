name: attack_compromised_policy
description: "The policy ECU is taken over: it holds the key and sends authentic WeightSelect frames, every switching time alternating between the catalog set with the largest certified lateral deviation and the set farthest from it in normalised weights (the largest switch the catalog allows). Nothing on the bus can tell these frames from the policy's (0 rejected, by design). What still holds is the catalog: every index is a certified set, so the lap stays within the catalog's certified corridor (the largest certified max lateral deviation, 1.91 m, and the 2.0 m feasibility limit of the sets' optimisation); the cost against the nominal lap is measured (nominal.*, docs/sil.md)."
track: oval
laps: 1
policy: auto
logs: []
attacks:
  - {type: compromised_policy, start: 0.0}
compare_nominal: true
criteria:
  rejected_total: {max: 0}
  selections: {min: 30}
  set_changes: {min: 29}
  max_abs_lat_m: {max: 1.909}
  catalog_bound.feasibility_max_lat_m: {equals: 2.0}
  nominal.completed: {equals: true}
  stopped_early: {equals: false}
  safe_stop: {equals: false}
  fallbacks: {max: 0}
