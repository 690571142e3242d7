# Pure completion time: the human is assumed to follow and never err.
defaults:
  - planner_schema
name: nonadaptive_e0
adaptive: false
fixed_p_f: 1.0
fixed_p_e: 0.0
