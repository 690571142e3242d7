# The paper grid with the oracle (planner=oracle: the adaptive planner given the human's true
# P_follow and P_error) beside the paper's three planners, on the same humans: every planner's
# regret against the oracle, cell by cell (regret.md of the report; hrcsim.run.regret).
#
#   hrcsim sweep sweeps/oracle_regret.yaml n_humans=200 dynamics=event
#   hrcsim report results/sweeps/oracle_regret_n200
description: the paper grid with the oracle beside the three planners; regret against it
overrides:
  scenario: sim2022
params:
  human.p_follow: [0.3, 0.6, 0.9]
  human.p_error: [0.1, 0.4, 0.8]
  planner: [oracle, adaptive, nonadaptive_e0, nonadaptive_e035]
