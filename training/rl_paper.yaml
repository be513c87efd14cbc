# PPO with the paper's hyper-parameters (Zarrouki et al., Table "PPO hyperparameters"; DESIGN.md).
# 1.5 M steps x ~30-60 ms per env step is ~12-25 core-hours here: run it on a 16-core machine.
name: rl_paper
catalog: null                 # null: the shipped catalog (wmpc_fmi/data/catalog_default.json), else the paper's
n_envs: 16
total_timesteps: 1500000
seed: 0
checkpoint_every: 50000
eval_every: 50000
eval_episodes: 2
env:
  tracks: [monteblanco, modena]   # the paper's training tracks (shared data); use [tech, flow] without it
  switching_time: 1.6         # T_sw [s] = 80 closed-loop steps of 0.02 s
  episode_length: 128         # env steps (the authors' episode_length)
  max_lat_dev: 2.0            # [m] ends an episode (terminated)
  random_start: true
  start: consistent           # mid-lap starts on the path's own motion (docs/nmpc.md "Starts"); null: the profile's
  usage_lat: 0.85             # computed speed profiles only (reftraj files keep their own speed):
  usage_lon: 0.85             # the catalog's MOBO conditions (training/mobo_*.yaml track_options)
  observation:
    n_preview: 10             # preview samples over the look-ahead
    lookahead: 3.04           # [s]
    v_max: 40.0               # [m/s] speed normalisation bound
    yaw_rate_max: 1.0         # [rad/s] yaw-rate normalisation bound
  reward:
    amplitude: 1.0
    sigma_lat: 0.1
    sigma_vel: 0.5
    lat_bounds: [0.0, 0.4]    # [m]
    vel_bounds: [0.0, 1.0]    # [m/s]
ppo:
  lr_initial: 0.005
  lr_final: 0.0001
  lr_decay: 0.4
  n_steps: 512
  batch_size: 4096
  n_epochs: 5
  gamma: 0.8
  gae_lambda: 0.98
  clip_range: 0.2
  ent_coef: 0.006
  vf_coef: 0.5
  max_grad_norm: 0.5
  net_arch: [128, 256, 128]
smoke:                        # SMOKE_TEST=1: dozens of steps, 16-unit nets
  n_envs: 1
  total_timesteps: 48
  checkpoint_every: 24
  eval_every: 24
  eval_episodes: 1
  env: {tracks: [oval], episode_length: 8}
  ppo: {n_steps: 24, batch_size: 24, n_epochs: 1, net_arch: [16, 16]}
