# Beliefs on following preference and error-proneness, updated online.
defaults:
  - planner_schema
name: adaptive
adaptive: true
