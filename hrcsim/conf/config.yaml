# hrcsim: one scenario, one population cell, one planner.
defaults:
  - run_schema
  - human: cell
  - planner: adaptive
  - dynamics: mjx  # SPEC §8 default; dynamics=event is the fast cross-check
  - solver: cpsat
  - population: cell
  # The world last: scenario=sim2022 also sets human, robot, estimator and planner keys.
  - scenario: kitting
  - render: default
  - _self_

n_humans: 200
seed: 0

hydra:
  run:
    dir: results/runs/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: results/multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    chdir: false
