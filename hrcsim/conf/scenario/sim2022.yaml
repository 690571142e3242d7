# @package _global_
# The paper's own 2022 simulation world (the 2022 simulator), where its Tables III and IV come from:
# four chains at four workspaces, one shared table, durations by workspace from the pixel
# geometry, the reference human and estimator, and the reference planner's objective.
# Every constant is a key of its own section; docs/model.md says where each comes from.
defaults:
  - /scenario/scenario_schema@scenario
  - _self_

scenario:
  name: sim2022
  pattern: sim2022
  human_stock: 7       # one table, 7 blocks of each color (the 2022 task set, main.py:16-29)
  robot_stock: 0
  shared_stock: true
  release_on_selection: true  # a taken spot releases its chain successor (the 2022 human, human.py:162-345)
human:
  policy: sim2022
  assign_time_s: 0.0   # an assignment to the robot puts the block on its tray at once
  close_weight: 2.0
  far_weight: 2.0
robot:
  waits_for_first_action: false  # the reference robot plans at t = 0
estimator:
  grid_f: 6
  prior_f: 0.8
  empty_assign_informative: false
  error_observed_at: selection
  # The learnability check against the robot's copy of its assignments to the human, refreshed at its
  # decisions and assignments (robot.py:405, 456, 471).
  pending_check: robot
dynamics:
  # mjx: at the kitting room's 0.05 s, near-ties at the table exclusion are lost on the grid and 2 of 81
  # cell means of the paper grid leave event's CIs; at 0.025 s all 81 agree (docs/mjx.md).
  control_period_s: 0.025
planner:
  robot_switch: tr_pf
  correction_load: false
  # The non-adaptive planners: the 2022 code's only non-adaptive allocation, with the error term at the
  # planner's fixed p_e (0 or 0.35) as the paper describes them; reference: the block's literal 0 (docs/model.md).
  fixed_allocation: reference_pe
  # The set the robot keeps one startable subtask of leaves out the spots assigned to the human unless it
  # holds no other (the 2022 code, planner.py:141-147, 207-213).
  keep_one_assigned: fallback
  # The 2022 scheduler's lags: the human starts no earlier than 3 s, a newly assigned spot 4 s after its
  # chain predecessor starts (planner.py:261, 306-307; tasks.py:191-193).
  schedule_lags: code2022
