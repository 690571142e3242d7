# Q3 of the paper's open questions: how wrong can the adaptive planner's priors be before it loses
# its advantage? The paper fixes them (its estimation section; sim2022: prior_f 0.8, prior_e 0.1).
# The adaptive planner with prior_f (the Binomial prior over the P_follow grid) and prior_e (over
# P_error) across their range, for an error-prone leader and an accurate follower, beside the two
# non-adaptive planners and the oracle on the same humans: each planner's regret against the oracle
# (regret.md of the report) says where a prior costs the adaptive planner its lead.
#
#   hrcsim sweep sweeps/open_questions_priors.yaml n_humans=200 dynamics=event
#   hrcsim report results/sweeps/open_questions_priors_n200
description: the adaptive planner's priors across their range against the non-adaptive planners and the oracle
overrides:
  scenario: sim2022
grids:
  - {planner: adaptive, estimator.prior_f: [0.2, 0.5, 0.8, 1.0], estimator.prior_e: [0.0, 0.1, 0.3, 0.5],
     human.p_follow: 0.3, human.p_error: 0.8}
  - {planner: adaptive, estimator.prior_f: [0.2, 0.5, 0.8, 1.0], estimator.prior_e: [0.0, 0.1, 0.3, 0.5],
     human.p_follow: 0.9, human.p_error: 0.1}
  - {planner: [oracle, nonadaptive_e0, nonadaptive_e035], human.p_follow: [0.3], human.p_error: 0.8}
  - {planner: [oracle, nonadaptive_e0, nonadaptive_e035], human.p_follow: [0.9], human.p_error: 0.1}
