# OR-Tools CP-SAT, one search worker per solve; decisions spread over processes.
defaults:
  - solver_schema
