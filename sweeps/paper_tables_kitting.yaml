# The grid of the paper's Tables III and IV in the user-study room (scenario=kitting,
# The kitting task (paper §IV-A)): the world of the real participants, with its much slower robot. Set
# beside sweeps/paper_tables.yaml (the paper's own simulation world) to see what the
# world does to the findings.
#
#   hrcsim sweep sweeps/paper_tables_kitting.yaml n_humans=1000 dynamics=event out=results/sweeps/paper_tables_kitting
#   hrcsim report results/sweeps/paper_tables_kitting
description: the grid of Tables III and IV in the kitting room; P_follow x P_error x planner
overrides:
  scenario: kitting
params:
  human.p_follow: [0.3, 0.6, 0.9]
  human.p_error: [0.1, 0.4, 0.8]
  planner: [adaptive, nonadaptive_e0, nonadaptive_e035]
