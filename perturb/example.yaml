# A plant that is not the NMPC's model (docs/envelope.md): wmpc lap --perturb perturb/example.yaml
mu_scale: 0.8        # friction of both axles (or mu_f_scale / mu_r_scale)
mass_scale: 1.15     # mass and yaw inertia
delay_s: 0.08        # pure delay on both commands, or {accel: .., steer: ..}
lag_s: 0.10          # first-order lag time constant on both commands, or per command
noise: {pos_m: 0.02, yaw_rad: 0.0035, vel_mps: 0.05, yaw_rate_rps: 0.0035, seed: 1}
