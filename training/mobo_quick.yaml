# Quick MOBO on the project's own tracks (no shared data needed): the budget of the shipped default
# catalog (src/wmpc_fmi/data/catalog_default.json, see docs/mobo.md). SMOKE_TEST=1 shrinks it for tests.
name: quick
seed: 0
tracks: [tech, flow]
# the built-in tracks' speed profiles use the full g-g-v table (ratio 1.0 by construction, so every θ
# crosses 1.02 at once); MOBO and certification on them use 85 % of the limits
track_options: {usage_lat: 0.85, usage_lon: 0.85}
evaluation:
  max_lat_dev: 2.0
  max_gg_ratio: 1.02
  max_segments_per_group: 6      # of 16 curve / 16 straight segments on tech + flow
  max_segment_length: 150.0      # m
budget:
  n_initial: 30
  n_iterations: 10
  batch_size: 5
strategy: mobo
optimizer:
  ref_point: {curve: [0.5, 0.75], straight: [0.4, 0.9]}
  k: 1.0
  epsilon: 0.8
workers: 2
smoke:
  budget: {n_initial: 6, n_iterations: 2, batch_size: 2}
  evaluation: {max_segments_per_group: 1, max_segment_length: 30.0}
  optimizer: {num_restarts: 1, raw_samples: 16, mc_samples: 8, acq_maxiter: 5, fit_maxiter: 10,
              feasibility_samples: 16}
  workers: 1
