# Humans who change part-way through the task. The drift happens when
# human.drift.at_fraction of the 20 spots are placed correctly (0.5: after 10);
# from then on the human's p_follow and/or p_error are the drift values.
#
#   preference change: a leader (P_follow 0.3) becomes a follower (0.9), and back
#   fatigue:           an accurate human (P_error 0.1) becomes error-prone (0.8)
#
# Each drifting human comes with the constant humans at both ends, and every
# human meets all three planners. 5 grids (one Hydra multirun each), 21 cells.
#
#   hrcsim sweep sweeps/changing_humans.yaml n_humans=200
#   hrcsim report results/sweeps/changing_humans_n200
description: preference and error drift mid-task, with the constant humans at both ends
params:
  planner: [adaptive, nonadaptive_e0, nonadaptive_e035]
grids:
  # constant humans: the ends of the preference change (P_error 0.1)
  - {human.p_follow: [0.3, 0.9], human.p_error: 0.1}
  # a leader becomes a follower half-way
  - {human.p_follow: 0.3, human.p_error: 0.1, human.drift.at_fraction: 0.5, human.drift.p_follow: 0.9}
  # a follower becomes a leader half-way
  - {human.p_follow: 0.9, human.p_error: 0.1, human.drift.at_fraction: 0.5, human.drift.p_follow: 0.3}
  # constant humans: the ends of the fatigue (P_follow 0.6)
  - {human.p_follow: 0.6, human.p_error: [0.1, 0.8]}
  # fatigue: errors rise from 0.1 to 0.8 half-way
  - {human.p_follow: 0.6, human.p_error: 0.1, human.drift.at_fraction: 0.5, human.drift.p_error: 0.8}
