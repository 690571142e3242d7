# Cells as local processes through joblib (hydra-joblib-launcher, installed):
#   hrcsim sweep sweeps/paper_tables.yaml hydra/launcher=local hydra.launcher.n_jobs=4
# Each process pays JAX start-up and compilation once (the persistent compile
# cache in ~/.cache/hrcsim/jax makes that a few seconds) and runs one cell at a
# time. A cell with >= solver.min_batch_for_pool pending decisions also starts
# its own CP-SAT worker pool (solver.processes, 0 = one per core): with n_jobs
# cells at once, set solver.processes to about cores / n_jobs.
defaults:
  - joblib

n_jobs: -1        # concurrent cells; -1: one per core
prefer: processes
verbose: 0
