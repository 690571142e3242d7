# Travel times and the red light from the MuJoCo/MJX room scene (hrcsim/assets/room.xml).
defaults:
  - dynamics_schema
name: mjx
duration_noise: 0.0
