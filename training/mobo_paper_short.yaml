# The paper's problem (Monteblanco + Modena with the authors' reference speeds, the paper's bounds and
# settings, whole segments) on a budget that fits a session on this 2-core machine: 20 Sobol points, then
# 4 batches of 5. docs/mobo.md compares its catalog with the authors' 26 sets on Monteblanco.
name: paper_short
seed: 0
tracks: [monteblanco, modena]
evaluation:
  max_lat_dev: 2.0
  max_gg_ratio: 1.02
bounds:
  q_xy: [1, 30]
  q_psi: [0, 5]
  q_v: [1, 30]
  r_j: [0, 6]
  r_w: [20, 400]
  L1: [500, 2000]
  L2: [500, 2000]
budget:
  n_initial: 20
  n_iterations: 4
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
