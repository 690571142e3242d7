# The paper's sensitivity figures: belief trajectories (p_f, p_e over the task)
# by P_follow, and the cumulative number of subtasks assigned to the human by
# P_error. The 9 human cells with the adaptive planner (the only one that learns).
#
#   hrcsim sweep sweeps/sensitivity.yaml n_humans=200
#   hrcsim report results/sweeps/sensitivity_n200
description: belief trajectories and cumulative assignments of the adaptive planner, 9 human cells
overrides:
  planner: adaptive
params:
  human.p_follow: [0.3, 0.6, 0.9]
  human.p_error: [0.1, 0.4, 0.8]
