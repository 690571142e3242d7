# The human is assumed to follow, with a fixed error-proneness of 0.35.
defaults:
  - planner_schema
name: nonadaptive_e035
adaptive: false
fixed_p_f: 1.0
fixed_p_e: 0.35
