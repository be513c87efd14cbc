# The paper's MOBO budget (section IV; ../shared/data/reference/bo_config.yaml): 50 Sobol points, then
# 400 batches of 5, groups alternating, on Monteblanco and Modena (the authors' reference speeds, from
# the shared data folder), under the paper's closed loop (evaluation.profile: paper, the default).
# Measured on this 2-core machine: 1180 evaluations in 38 min; the whole budget projects to about 1.1 h
# (docs/mobo.md, "The paper's problem at scale"). runs/mobo_paper/trials.jsonl is the shipped catalog's run.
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
# batch b+1 is proposed in a thread while batch b is evaluated, and the evaluation processes run at niceness
# +10 so that the proposal gets a core when they contend (docs/mobo.md, "The optimiser's share"). The run's
# first 1180 trials were evaluated one batch after the other (pipeline: false, worker_nice: 0).
pipeline: true
worker_nice: 10
optimizer:
  # The paper's R0 = [0.5, 0.75], R1 = [0.4, 0.9] with J0 scaled to this loop: for the authors' 26 catalog
  # sets, this evaluation's J0 is 1.98x (curve) and 2.37x (straight) what the authors' MOBO log records for
  # the same theta, J1 1.03x and 1.00x (docs/mobo.md: their MOBO ran a gentler loop than their own full laps,
  # whose per-segment maxima match ours). The paper's points would leave the curve front almost empty.
  ref_point: {curve: [1.0, 0.75], straight: [0.95, 0.9]}
  k: 1.0
  epsilon: 0.8                                            # paper text; its table says 0.9
  refit_every: 5      # re-optimise GP hyper-parameters every 5th proposal of a group (docs/mobo.md, bench)
  warm_start: false   # refits start from the defaults: warm-started from an earlier fit the classifier stayed
                      # degenerate (a constant class) and the BO batches went 0 of 50 feasible (docs/mobo.md)
  max_train: 300      # each GP trains on at most 300 trials (front layers / recent + random): 4-5 s a batch at any n
smoke:
  budget: {n_initial: 6, n_iterations: 2, batch_size: 2}
  evaluation: {max_segments_per_group: 1, max_segment_length: 30.0}
  optimizer: {num_restarts: 1, raw_samples: 16, mc_samples: 8, acq_maxiter: 5, fit_maxiter: 10,
              feasibility_samples: 16}
  workers: 1
