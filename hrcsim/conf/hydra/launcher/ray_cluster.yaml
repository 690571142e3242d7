# Cells as Ray tasks on a running Ray cluster (pip install .[ray]: hydra-ray-launcher, ray):
#   ray start --head --num-cpus=8            # or an existing cluster
#   hrcsim sweep sweeps/paper_tables.yaml n_humans=2000 out=/shared/hrcsim/paper \
#       hydra/launcher=ray_cluster hydra.launcher.ray.init.address=HOST:6379
# The sweep process is Ray's driver: it submits one task per cell and waits for
# them. The sweep folder must be on a file system that every Ray node shares,
# and every node needs hrcsim installed (the same version: a cell's manifest
# records the source it ran). A killed driver takes its running cells with it;
# re-running the same command skips the finished ones (docs/study.md).
defaults:
  - ray

ray:
  init:
    address: auto         # the running cluster (RAY_ADDRESS, or the one `ray start` left); null starts a local one
    # The plugin would set 75 MB, which Ray refuses when it joins a running cluster; the
    # cells send nothing through the object store (they write their own folders).
    object_store_memory: null
  remote:
    num_cpus: 4           # per cell: its CP-SAT worker processes (set solver.processes=4)
    max_calls: 1          # a fresh worker process per cell
