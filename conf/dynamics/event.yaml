# Nominal action times, jumping from event to event.
defaults:
  - dynamics_schema
name: event
duration_noise: 0.0
