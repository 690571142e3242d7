# Cells as SLURM array tasks through submitit (pip install .[slurm]: hydra-submitit-launcher, submitit):
#   hrcsim sweep sweeps/paper_tables.yaml n_humans=2000 out=/shared/hrcsim/paper \
#       hydra/launcher=slurm hydra.launcher.partition=cpu
# Edit partition, timeout_min and array_parallelism for your cluster (docs/study.md, SLURM).
# The sweep folder must be on a file system that the compute nodes share.
# Each cell is one array task; a cell resumes or is skipped like a local one: a pre-empted
# task is re-queued by submitit, and re-running the sweep computes only cells without a manifest.
# hydra/launcher=submitit_local runs the same tasks as local processes (a test on one machine).
defaults:
  - submitit_slurm

timeout_min: 120
nodes: 1
tasks_per_node: 1
cpus_per_task: 8          # CP-SAT worker processes of the cell: solver.processes=0 uses them all
mem_gb: 16
partition: null
array_parallelism: 64     # cells running at once
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
setup:
  - export HRCSIM_JAX_CACHE=${hydra.sweep.dir}/.jax_cache
