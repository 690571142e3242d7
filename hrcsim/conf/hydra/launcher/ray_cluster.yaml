# Cells as Ray tasks on a running Ray cluster. Needs the plugin, which is NOT a
# dependency of hrcsim:  pip install hydra-ray-launcher
#   ray start --head            # or an existing cluster (RAY_ADDRESS)
#   hrcsim sweep sweeps/paper_tables.yaml n_humans=2000 out=/shared/hrcsim/paper \
#       hydra/launcher=ray_cluster
# The sweep folder must be on a file system that every Ray node shares.
defaults:
  - ray

ray:
  init:
    address: auto         # connect to the running cluster; null starts a local one
  remote:
    num_cpus: 4           # per cell: its CP-SAT worker processes (set solver.processes=4)
    max_calls: 1          # a fresh worker process per cell
