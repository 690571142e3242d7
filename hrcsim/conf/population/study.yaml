# @package _global_
# Humans fitted to the real study's dev sessions, per pattern; the simulated
# robot runs at the real robot's measured action times (docs/study.md).
population:
  kind: study
robot:
  durations: measured
human:
  # the dev sessions' median time from the human's previous event to an
  # assignment to the robot (hrcsim.userstudy.fit.assign_gap_s)
  assign_time_s: 28.7
