# The quick pipeline: built-in tracks, small budgets, end to end on 2 cores (docs/pipeline.md has its timing).
#   wmpc pipeline run training/pipeline_quick.yaml      # again: every stage is current and skipped
#   wmpc pipeline verify training/pipeline_quick.yaml
# Paths are relative to this file. `vehicle: my_car.yaml` would make every stage use that vehicle file.
name: quick
out: ../runs/pipeline_quick
mobo:
  file: mobo_quick.yaml          # the MOBO configuration, with these changes
  override:
    budget: {n_initial: 12, n_iterations: 3, batch_size: 4}
    evaluation: {max_segments_per_group: 2, max_segment_length: 60.0}
    optimizer: {num_restarts: 2, raw_samples: 64, mc_samples: 32}
  workers: 2
reduce: {per_group: 3, seed: 0}
certify:
  tracks: [tech, flow]
  duration: 40.0                 # s from each start
  starts: 2
  start: consistent
  run_in_s: 2.0
  track_options: {usage_lat: 0.85, usage_lon: 0.85}
  workers: 2
rule: {w: 0.35, duration: 40.0}
learn:
  learner: fqi
  file: rl_quick.yaml            # the environment (tracks, observation, reward) of the learner
  fqi: {states: 300, iterations: 15, epochs: 10, batch_size: 128, net_arch: [64, 64], checkpoint_every: 40}
export:                          # ONNX, the C package (host and aarch64), the four vECU FMUs and their SSP
  onnx: true
  controller: true
  aarch64: true                  # the package cross-built for aarch64, and aarch64 binaries in the FMUs
  fmus: [plant, controller, policy, bus]
  ssp: true                      # the bus loop of those FMUs as an SSP 2.0
evaluate:
  tracks: [tech, flow]
  starts: 3
  duration: 40.0
