# One behaviour for every human of the run.
defaults:
  - human_schema
p_follow: 0.6
p_error: 0.1
speed: 1.2
