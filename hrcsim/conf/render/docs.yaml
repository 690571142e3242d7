# Small pictures for the documentation (docs/pictures/): `hrcsim render render=docs ...`.
defaults:
  - default
  - _self_

frame_period_s: 6.0
max_frames: 120
height: 300
fps: 8.0
