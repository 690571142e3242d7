# Which memory tracks a human best? The paper chose k = 3 without a study (its §IV-B). This
# sweep crosses the window k and exponential forgetting (estimator.forgetting, docs/model.md)
# with constant and changing humans in the paper's world, and runs the oracle (planner=oracle:
# the true P_follow and P_error) on the same humans, so that each memory's regret against it can
# be read off pair by pair (hrcsim.run.regret).
#
#   hrcsim sweep sweeps/open_questions_memory.yaml n_humans=200 dynamics=event
#   hrcsim report results/sweeps/open_questions_memory_n200
description: memory (window k, forgetting) of the adaptive planner against the oracle, constant and changing humans
overrides:
  scenario: sim2022
grids:
  # the adaptive planner with each memory, constant humans
  - {planner: adaptive, estimator.window: [1, 3, 10, 256], estimator.forgetting: [1.0, 0.7],
     human.p_follow: [0.3, 0.9], human.p_error: 0.4}
  # ... a leader who becomes a follower half-way
  - {planner: adaptive, estimator.window: [1, 3, 10, 256], estimator.forgetting: [1.0, 0.7],
     human.p_follow: 0.3, human.p_error: 0.4, human.drift.at_fraction: 0.5, human.drift.p_follow: 0.9}
  # ... an accurate human who becomes error-prone half-way
  - {planner: adaptive, estimator.window: [1, 3, 10, 256], estimator.forgetting: [1.0, 0.7],
     human.p_follow: 0.6, human.p_error: 0.1, human.drift.at_fraction: 0.5, human.drift.p_error: 0.8}
  # the oracle on the same humans
  - {planner: oracle, human.p_follow: [0.3, 0.9], human.p_error: 0.4}
  - {planner: oracle, human.p_follow: 0.3, human.p_error: 0.4, human.drift.at_fraction: 0.5, human.drift.p_follow: 0.9}
  - {planner: oracle, human.p_follow: 0.6, human.p_error: 0.1, human.drift.at_fraction: 0.5, human.drift.p_error: 0.8}
