# Action times in closed form, jumping from event to event (docs/model.md).
defaults:
  - dynamics_schema
name: event
duration_noise: 0.0
# room: walks add the MJX room's servo transients and the red light covers the robot's
# passes through its zone (robot_speed_mps, red_light_zone_m); nominal: the planner's times.
kinematics: room
robot_speed_mps: 0.4
red_light_zone_m: 1.0
