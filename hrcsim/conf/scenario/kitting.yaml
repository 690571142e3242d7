# The study's kitting task (SPEC §2); pattern B, C or D.
defaults:
  - scenario_schema
pattern: B
