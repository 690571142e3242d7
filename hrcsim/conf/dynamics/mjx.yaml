# Both agents stepped in MJX inside the jitted round loop (docs/mjx.md).
defaults:
  - dynamics_schema
name: mjx
duration_noise: 0.0  # relative sd of the handling / dwell times
control_period_s: 0.05  # one controller update and one mjx.step per period; timers are whole periods
robot_speed_mps: 0.4  # robot base speed cap
red_light_zone_m: 1.0  # red light while the busy robot is within this distance of its SA stand point
steps_per_iteration: 16  # physics operations per burst of the round loop (speed only: results do not depend on it)
