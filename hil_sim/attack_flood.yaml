name: attack_flood
description: "From 8 s an attacker floods the bus with frames of ID 0x000 (the highest priority) back to back: they win every arbitration and take all bus time, so no frame of the nodes gets through (a denial of service that no frame authentication can prevent). The documented outcome (docs/sil.md, the reaction rule): the actuators hold the last command 0.1 s and then take their safe state (brake at the jerk limit to -3 m/s^2, steering angle held); the controller, without state frames, latches its safe stop 0.2 s after the last one (its commands cannot reach the plant either); the car comes to rest. Where it rests depends on the path ahead (on the oval from 8 s: 23 m off the path, at rest 8.1 s + about 7 s later, measured) - the defence against a flood is in the network (a gateway that rate-limits the flooding port, an IDS), not in the frames."
track: oval
duration: 20.0
abort_lat_m: 50.0
policy: auto
logs: []
attacks:
  - {type: flood, load: 1.0, frame_id: 0, start: 8.0}
criteria:
  attack_frames_accepted: {equals: 0}
  lost_arbitration.ActuatorCmd: {min: 500}
  lost_arbitration.VehPosition: {min: 500}
  plant.cmd_timeout_t: {max: 8.14}
  safe_stop: {equals: true}
  safe_stop_t: {max: 8.25}
  stopped_early: {equals: false}
  rest_lat_m: {max: 25.0}     # measured 23.0 m: a saturating flood is a denial of service (docs/sil.md)
