name: rl_paper
out_dir: null
catalog: ../certify/catalog.json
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
catalog_hash: 7d99b0cc5c43b4f54c7a69285236d130f6f9f2e750f17b8ed0c982f1987e0f9a
catalog_source: ../certify/catalog.json
evaluation_version:
  format: wmpc-evaluation-version/1
  metric_version: 2
  profile: paper
  profile_digest: 4e53775798ca22408a221b064ea5867773905604401388523d5e19b0aea53d7b
  tracks:
    monteblanco: bfc782753a27766a0906766f7c04023316b9a88d20b758bc609165b70efd05cd
    modena: a094ce23ea7f7dc097d18241587083dd9b01360ae942ab87700b46b4d4b280c2
  vehicle_digest: 1cc05f219434d9a056b493c5412ee8ce5d105b2c31d3452c9fc9fc08a02af5c6
  id: 3bfb202a3bb3f0be
fqi:
  states: 1000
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
  loss: mse
  members: 5
  head: q
  target: max
  steps: 20
  reward: env
  reward_w: 0.35
