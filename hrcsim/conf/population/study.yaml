# @package _global_
# Humans fitted to the real study's dev sessions, per pattern; the simulated
# robot runs at the real robot's measured action times and learns on the real
# robot's belief grid (docs/study.md).
population:
  kind: study
  # logit shift of the fitted assignment rates, calibrated by simulation on the
  # dev split (docs/study.md, "Calibration"); p_follow as measured
  assign_logit_shift: 1.0
  follow_logit_shift: 0.0
robot:
  durations: measured
human:
  # the dev sessions' median time from the human's previous event to an
  # assignment to the robot (hrcsim.userstudy.fit.assign_gap_s)
  assign_time_s: 28.6
estimator:
  grid_f: 6  # the study robot's alpha_f grid [0, 0.2, ..., 1] (study/README.md; replay.STUDY_GRID_F)
