# Quick budget for this 2-core machine (shared): own tracks, 2 env processes, ~25 min wall.
# The paper's hyper-parameters except the rollout/batch sizes (a 4096 batch needs 16 x 512 steps):
# 2 envs x 256 steps per rollout, minibatches of 128.
name: rl_quick
catalog: null
n_envs: 2
total_timesteps: 12000
seed: 0
checkpoint_every: 2048
eval_every: 4000
eval_episodes: 2
env:
  tracks: [tech, flow]
  switching_time: 1.6
  episode_length: 128
  max_lat_dev: 2.0
  random_start: true
  usage_lat: 0.85             # speed profile: 85 % of the g-g-v limits, as MOBO optimised the catalog
  usage_lon: 0.85
  observation: {n_preview: 10, lookahead: 3.04, v_max: 40.0, yaw_rate_max: 1.0}
  reward: {amplitude: 1.0, sigma_lat: 0.1, sigma_vel: 0.5, lat_bounds: [0.0, 0.4], vel_bounds: [0.0, 1.0]}
ppo:
  lr_initial: 0.005
  lr_final: 0.0001
  lr_decay: 0.4
  n_steps: 256
  batch_size: 128
  n_epochs: 5
  gamma: 0.8
  gae_lambda: 0.98
  clip_range: 0.2
  ent_coef: 0.006
  vf_coef: 0.5
  max_grad_norm: 0.5
  net_arch: [128, 256, 128]
smoke:
  n_envs: 1
  total_timesteps: 48
  checkpoint_every: 24
  eval_every: 24
  eval_episodes: 1
  env: {tracks: [oval], episode_length: 8}
  ppo: {n_steps: 24, batch_size: 24, n_epochs: 1, net_arch: [16, 16]}
