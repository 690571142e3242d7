# hrcsim: one scenario, one population cell, one planner.
defaults:
  - run_schema
  - human: cell
  - planner: adaptive
  - dynamics: mjx  # docs/mjx.md default; dynamics=event is the fast cross-check
  - solver: cpsat
  - population: cell
  # The world last: scenario=sim2022 also sets human, robot, estimator and planner keys.
  - scenario: kitting
  - render: default
  - _self_

n_humans: 200
seed: 0

# Where Hydra writes. Without out=: these folders, under ./results, as Hydra does. With out=:
# Hydra's run folder (multirun: its sweep folder) is out= itself and no .hydra copy is written,
# unless hydra.run.dir / hydra.sweep.dir / hydra.output_subdir are set on the command line; the
# output callback checks and locks the folder first, and a refused command writes nothing
# (hrcsim/app/output.py, docs/study.md "Output folders").
hydra:
  run:
    dir: results/runs/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: results/multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    chdir: false
  callbacks:
    output:
      _target_: hrcsim.app.output.HydraOutput
