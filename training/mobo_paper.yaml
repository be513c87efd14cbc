# The paper's MOBO budget (section IV; ../shared/data/reference/bo_config.yaml): 50 Sobol points, then
# 400 batches of 5, groups alternating, on Monteblanco and Modena (the authors' reference speeds, from
# the shared data folder). On this 2-core machine it does not fit the session: see docs/mobo.md for the
# measured per-evaluation and per-iteration cost and the projected wall time.
name: paper
seed: 0
tracks: [monteblanco, modena]
evaluation:
  max_lat_dev: 2.0
  max_gg_ratio: 1.02
  segmentation: paper   # the authors' 10 overlapping segments a lap (track.segments.paper_segments)
bounds:
  q_xy: [1, 30]
  q_psi: [0, 5]
  q_v: [1, 30]
  r_j: [0, 6]
  r_w: [20, 400]
  L1: [500, 2000]
  L2: [500, 2000]
budget:
  n_initial: 50
  n_iterations: 400
  batch_size: 5
strategy: mobo
optimizer:
  ref_point: {curve: [0.5, 0.75], straight: [0.4, 0.9]}   # R0, R1 (the config writes them negated)
  k: 1.0
  epsilon: 0.8                                            # paper text; its table says 0.9
  refit_every: 5      # re-optimise GP hyper-parameters every 5th proposal of a group (docs/mobo.md, bench)
smoke:
  budget: {n_initial: 6, n_iterations: 2, batch_size: 2}
  evaluation: {max_segments_per_group: 1, max_segment_length: 30.0}
  optimizer: {num_restarts: 1, raw_samples: 16, mc_samples: 8, acq_maxiter: 5, fit_maxiter: 10,
              feasibility_samples: 16}
  workers: 1
