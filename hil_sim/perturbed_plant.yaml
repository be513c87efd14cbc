name: perturbed_plant
description: >-
  One lap of the oval on a plant that is not the controller's model (docs/envelope.md): friction x 0.8, mass and yaw
  inertia x 1.15, 40 ms pure delay and 50 ms lag on both commands, sensor noise on what the controller measures; the
  policy chooses the weight set, no faults. Checked against the in-process evaluation on the same perturbed plant:
  the plant FMU draws its sensor noise from its own seeded stream and the in-process plant from numpy's, so the
  two runs see two realisations of the same noise and differ by more than the bus resolution (with the 17-set
  catalog: +22 % rms lateral, +17 % rms speed; docs/envelope.md). The corridor and the safe stop are the checks.
track: oval
laps: 1
policy: auto
compare_in_process: true
bus: {interface: virtual, channel: wmpc_sil, bitrate: 500000}
perturb:
  mu_scale: 0.8
  mass_scale: 1.15
  delay_s: 0.04
  lag_s: 0.05
  noise: {pos_m: 0.02, yaw_rad: 0.0035, vel_mps: 0.05, yaw_rate_rps: 0.0035, seed: 1}
criteria:
  plant_mu_scale: {equals: 0.8}                 # the plant node drove the perturbed plant
  max_abs_lat_m: {max: 2.0}
  safe_stop: {equals: false}
  rejected_total: {max: 0}
  fallbacks: {max: 0}
  in_process_completed: {equals: true}
  in_process.rms_lat_m.rel_diff: {max: 0.35}    # two noise realisations (above), not the bus resolution
  in_process.rms_vel_mps.rel_diff: {max: 0.35}
