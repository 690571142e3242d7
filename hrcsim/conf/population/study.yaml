# @package _global_
# Humans fitted to the real study's dev sessions, per pattern; the simulated
# robot runs at the real robot's measured action times, learns on the real
# robot's belief grid and plans by the real robot's rules where its code
# differs from the paper's synthetic human (docs/study.md, docs/model.md).
defaults:
  # the event backend: the human's think time (population.think_time) is event-only
  - override /dynamics: event
population:
  kind: study
  # logit shift of the fitted assignment rates, calibrated by simulation on the
  # dev split (compare.calibrate_shift; docs/study.md, "Calibration"); p_follow as measured
  assign_logit_shift: 0.5
  follow_logit_shift: 0.0
  # each human's first decision as long after the start as in its real session
  start_delay: true
  # each human thinks before an own placement as long as its real session's human did
  # (fit.session_think: the median time beyond the walk; docs/study.md, "Think time")
  think_time: true
robot:
  durations: measured
  # the real robot's mean action times (hrcsim.userstudy.fit.robot_action_means; the
  # default measured_s are its medians): a fixed time per action then gives the
  # real mean makespan
  measured_s: {RT1: 148.8, RT2: 162.2, return: 173.0}
  # the study robot's first plan waited for the human's first own selection
  # (its human_v2.py: wait_human ends on a 'Human' box state), not for an assignment
  first_plan_after: own_move
planner:
  # the study robot's allocation (its planner.py): the robot side pays t_r p_f for
  # a spot assigned to the human, and corrections are not part of either load
  robot_switch: tr_pf
  correction_load: false
  # among makespan-optimal schedules, a subtask the human assigned first
  # (the real robot served it next in 73 % of cases; docs/study.md)
  first_action: human_assigned
  # the robot assigns only what its schedule starts before its own first action ends: with the
  # think time, 0.73-0.77 assignments per physical robot action (the logs 0.64-0.74; feasible 0.82-0.91)
  assign_when: needed
human:
  # the dev sessions' median time from the human's previous event to an
  # assignment to the robot (hrcsim.userstudy.fit.assign_gap_s)
  assign_time_s: 28.6
estimator:
  grid_f: 6  # the study robot's alpha_f grid [0, 0.2, ..., 1] (study/README.md; replay.STUDY_GRID_F)
