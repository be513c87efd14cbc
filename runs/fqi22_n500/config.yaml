name: rl_paper
out_dir: null
catalog: null
n_envs: 16
total_timesteps: 1500000
seed: 0
checkpoint_every: 50000
eval_every: 50000
eval_episodes: 2
env:
  tracks:
  - monteblanco
  - modena
  switching_time: 1.6
  episode_length: 128
  max_lat_dev: 2.0
  random_start: true
  start_index: 0
  usage_lat: 0.85
  usage_lon: 0.85
  observation:
    n_preview: 10
    lookahead: 3.04
    v_max: 40.0
    yaw_rate_max: 1.0
  reward:
    amplitude: 1.0
    sigma_lat: 0.1
    sigma_vel: 0.5
    lat_bounds:
    - 0.0
    - 0.4
    vel_bounds:
    - 0.0
    - 1.0
  profile: null
  start: consistent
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
  net_arch:
  - 128
  - 256
  - 128
catalog_hash: 2ef896fc462ddc58f927f1f1ede2eca2b6622f6ade5a4284d8d4bd8513d8b820
catalog_source: wmpc_fmi/data/catalog_default.json
fqi:
  states: 500
  explore: 0.3
  gamma: 0.8
  iterations: 25
  epochs: 20
  batch_size: 512
  lr: 0.001
  net_arch:
  - 128
  - 128
  seed: 0
  checkpoint_every: 50
