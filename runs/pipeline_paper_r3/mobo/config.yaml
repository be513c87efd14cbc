bounds:
  L1:
  - 500
  - 2000
  L2:
  - 500
  - 2000
  q_psi:
  - 0
  - 5
  q_v:
  - 1
  - 30
  q_xy:
  - 1
  - 30
  r_j:
  - 0
  - 6
  r_w:
  - 20
  - 400
budget:
  batch_size: 5
  n_initial: 50
  n_iterations: 400
evaluation:
  max_gg_ratio: 1.02
  max_lat_dev: 2.0
  segmentation: paper
name: paper
optimizer:
  epsilon: 0.8
  k: 1.0
  max_train: 300
  ref_point:
    curve:
    - 1.0
    - 0.75
    straight:
    - 0.95
    - 0.9
  refit_every: 5
  warm_start: false
pipeline: true
seed: 0
smoke_test: false
strategy: mobo
tracks:
- monteblanco
- modena
worker_nice: 10
