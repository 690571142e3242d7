# The study's kitting task (the kitting room, paper §IV-A); pattern B, C or D.
defaults:
  - scenario_schema
pattern: B
