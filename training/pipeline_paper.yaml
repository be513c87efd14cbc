# The shipped artefacts rebuilt (issue 25, item 5): the MOBO run of the paper's budget under today's
# evaluation (training/mobo_paper.yaml, 2050 evaluations: runs/mobo_paper_r3, made after issue 29's NMPC
# change and adopted here after a recheck of 10 of its θ), reduced, certified from 9 spread starts with
# run-in, the group rule and a fitted-Q policy on that catalog, evaluated from 8 spread starts per training
# track, exported (ONNX and the C package). Needs ../shared/data (Monteblanco, Modena).
#   nice -n 10 wmpc pipeline run training/pipeline_paper.yaml   # about 1 h on an idle 2-core machine (2 h with
#   the MOBO run made afresh: drop `run:` below)
#   wmpc pipeline verify training/pipeline_paper.yaml --recheck 5
# Then copy runs/pipeline_paper_r3/certify/catalog.json -> src/wmpc_fmi/data/catalog_default.json,
# export/policy.onnx -> data/policy.onnx, rule/rule.json -> data/rule_default.json (docs/pipeline.md).
#
# Why not adopt runs/mobo_paper_r2 (mobo: {run: ../runs/mobo_paper_r2, recheck: 10}): after the NMPC change
# of branch i29, 10 of its feasible θ evaluated again keep their J (median change <= 0.1 %) but 3 of them
# (trials 126, 476, 1987) are infeasible now (measured 2026-12-22 with this file's adopt variant).
name: paper
out: ../runs/pipeline_paper_r3
mobo:
  file: mobo_paper.yaml          # the paper's MOBO (its evaluation settings key the stage); resumes if killed
  run: ../runs/mobo_paper_r3     # adopt this run's trial file if 10 of its θ evaluated again hold
  recheck: 10
  workers: 2
reduce: {per_group: 15, seed: 0}
certify:
  tracks: [monteblanco, modena]
  starts: 9
  start: consistent
  run_in_s: 2.0
  # the usage of computed speed profiles this catalog is certified for: Monteblanco and Modena keep their own
  # speed (the laps are the same), but laps, RL and SIL on other tracks load their profiles with it
  # (Catalog.track_options; the MOBO conditions, training/rl_paper.yaml). Without it the SIL on the oval
  # drives the sets at the full g-g-v limits and leaves the corridor (tests/can/test_sil.py).
  track_options: {usage_lat: 0.85, usage_lon: 0.85}
  workers: 2
rule: {w: 0.35, duration: 110.0}
learn:
  learner: fqi
  file: rl_paper.yaml            # the environment: Monteblanco and Modena, consistent mid-lap starts
  fqi: {states: 500, explore: 0.3, gamma: 0.8, iterations: 25, epochs: 20, batch_size: 512, net_arch: [128, 128]}
export:                          # ONNX, the C package (host and aarch64), the four vECU FMUs and their SSP
  onnx: true
  controller: true
  aarch64: true
  fmus: [plant, controller, policy, bus]
  ssp: true
evaluate:
  tracks: [monteblanco, modena]
  starts: 8
  duration: 110.0
  run_in_s: 2.0                  # as certification places a car (the default with starts > 1, written out)
  start_set: report
