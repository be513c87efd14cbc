# perturb/example.yaml without the sensor noise: friction, mass, actuator delay and lag (docs/fmu.md: the plant FMU
# with these parameters drives the in-process plant's lap within 1e-9)
mu_scale: 0.8        # friction of both axles
mass_scale: 1.15     # mass and yaw inertia
delay_s: 0.08        # pure delay on both commands
lag_s: 0.10          # first-order lag time constant on both commands
