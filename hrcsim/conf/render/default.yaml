# Pictures of one episode written by `hrcsim render` (docs/render.md).
# Schema and allowed values: hrcsim/config.py RenderConfig, hrcsim/validate.py.
frame_period_s: 2.0   # sim time between frames (rounded up to whole 0.05 s model steps)
max_frames: 400       # at most this many frames; a longer episode gets a longer period
t_end_s: null         # render up to this sim time (s); null = the whole episode
height: 560           # pixels of the room view; the frame's width follows from the room's shape
fps: 10.0             # playback rate of room.gif
frames: true          # write frames/frame_NNNN.png
gif: true             # write room.gif
