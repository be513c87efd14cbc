# The shipped artefacts rebuilt (issue 25, item 5): the catalog from the paper-budget MOBO run under today's
# evaluation (runs/mobo_paper_r2, adopted after 10 of its θ are evaluated again and hold), certified from
# 9 spread starts with run-in, the group rule and a fitted-Q policy on that catalog, evaluated from 8 spread
# starts per training track, exported (ONNX and the C package). Needs ../shared/data (Monteblanco, Modena).
#   wmpc pipeline run training/pipeline_paper.yaml     # about 1 h on an idle 2-core machine (docs/pipeline.md)
#   wmpc pipeline verify training/pipeline_paper.yaml
# Then copy runs/pipeline_paper/certify/catalog.json -> src/wmpc_fmi/data/catalog_default.json,
# export/policy.onnx -> data/policy.onnx, rule/rule.json -> data/rule_default.json (docs/pipeline.md).
name: paper
out: ../runs/pipeline_paper
mobo:
  file: mobo_paper.yaml          # the run's configuration (its evaluation settings key the stage)
  run: ../runs/mobo_paper_r2     # adopt this run's trial file instead of running MOBO again
  recheck: 10                    # θ of it evaluated again; the stage fails unless they hold today:
  max_label_changes: 1           # measured 2026-12-22: J unchanged (median 0.0 %), 1 of 10 labels flipped (a θ at a limit)
  workers: 2
reduce: {per_group: 15, seed: 0}
certify:
  tracks: [monteblanco, modena]
  starts: 9
  start: consistent
  run_in_s: 2.0
  workers: 2
rule: {w: 0.35, duration: 110.0}
learn:
  learner: fqi
  file: rl_paper.yaml            # the environment: Monteblanco and Modena, consistent mid-lap starts
  fqi: {states: 2500, explore: 0.3, gamma: 0.8, iterations: 25, epochs: 20, batch_size: 512, net_arch: [128, 128]}
export: {onnx: true, controller: true}
evaluate:
  tracks: [monteblanco, modena]
  starts: 8
  duration: 110.0
