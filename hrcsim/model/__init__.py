"""The jitted model of one collaboration: the task graph, the scenario's numbers, the synthetic
human and the robot's beliefs about it.

Pure functions over explicit state, written for one episode and vmapped by the caller.
May import: jax, numpy, scipy and ``hrcsim.model`` only.
"""
