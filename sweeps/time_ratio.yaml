# How the paper's findings depend on the robot's speed relative to the human's.
# The 27 cells of Tables III and IV (3 P_follow x 3 P_error x 3 planners) in the
# paper's own simulation world (scenario=sim2022), once per robot/human time
# ratio: scenario.robot_time_ratio scales every robot time so that the robot's
# total time over the 20 subtasks is that multiple of the human's. 5 x 27 = 135 cells.
#
#   hrcsim sweep sweeps/time_ratio.yaml n_humans=200 dynamics=event out=results/sweeps/time_ratio
#   hrcsim report results/sweeps/time_ratio
#
# The report writes one group per ratio (groups/robot_time_ratio=R/: tables,
# paper match, findings, figures), never pooling two ratios, and
# findings_by_time_ratio.md with figures/findings_by_time_ratio.png: each finding
# at each ratio, and the means at P_error 0.8 against the ratio.
description: Tables III and IV in the sim2022 world at five robot/human time ratios
overrides:
  scenario: sim2022
params:
  scenario.robot_time_ratio: [1, 1.5, 2, 3, 4.5]
  human.p_follow: [0.3, 0.6, 0.9]
  human.p_error: [0.1, 0.4, 0.8]
  planner: [adaptive, nonadaptive_e0, nonadaptive_e035]
