# The bound: the robot plans with the simulated human's true current P_follow and P_error
# (its beliefs are still updated and recorded); every planner's regret is measured against it.
defaults:
  - planner_schema
name: oracle
adaptive: true
oracle: true
