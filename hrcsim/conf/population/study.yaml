# @package _global_
# Humans fitted to the real study's dev sessions, per pattern; the simulated
# robot runs at the real robot's measured action times.
population:
  kind: study
robot:
  durations: measured
