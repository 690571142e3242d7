# The paper's simulation study (Tables III and IV) in the paper's own simulation
# world (scenario=sim2022, the 2022 simulator): 3 P_follow x 3 P_error humans, each met by
# the adaptive planner and both non-adaptive ones: 27 cells.
#
#   hrcsim sweep sweeps/paper_tables.yaml n_humans=1000 dynamics=event out=results/sweeps/paper_tables
#   hrcsim report results/sweeps/paper_tables
#
# The same grid in the user-study room: sweeps/paper_tables_kitting.yaml.
# Every cell uses the same seed, so episode i of every cell draws from the same
# PRNG stream (common random numbers): paired comparisons are possible.
description: Tables III and IV of the paper in its simulation world; P_follow x P_error x planner
overrides:
  scenario: sim2022
params:
  human.p_follow: [0.3, 0.6, 0.9]
  human.p_error: [0.1, 0.4, 0.8]
  planner: [adaptive, nonadaptive_e0, nonadaptive_e035]
