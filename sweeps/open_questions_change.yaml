# Q1 of the paper's open questions: when a human's preference or performance changes mid-task, do the
# non-adaptive planners fail, and how fast does the adaptive one recover? The paper leaves this
# untested (its results discussion). Four changes, each a step when half the spots are placed
# correctly, in the paper's own world; every planner and the oracle (planner=oracle: the adaptive
# planner given the human's true current P_follow and P_error) meet the same humans, so each planner's
# regret, tracking error and tracking lag can be read off pair by pair (regret.md of the report).
#
#   hrcsim sweep sweeps/open_questions_change.yaml n_humans=200 dynamics=event
#   hrcsim report results/sweeps/open_questions_change_n200
description: four mid-task changes of preference and error; the three planners against the oracle on the same humans
overrides:
  scenario: sim2022
params:
  planner: [oracle, adaptive, nonadaptive_e0, nonadaptive_e035]
grids:
  # a leader becomes a follower, and a follower a leader (P_error 0.4)
  - {human.p_follow: 0.3, human.p_error: 0.4, human.drift.at_fraction: 0.5, human.drift.p_follow: 0.9}
  - {human.p_follow: 0.9, human.p_error: 0.4, human.drift.at_fraction: 0.5, human.drift.p_follow: 0.3}
  # an accurate human becomes error-prone, and an error-prone one accurate (P_follow 0.6)
  - {human.p_follow: 0.6, human.p_error: 0.1, human.drift.at_fraction: 0.5, human.drift.p_error: 0.8}
  - {human.p_follow: 0.6, human.p_error: 0.8, human.drift.at_fraction: 0.5, human.drift.p_error: 0.1}
