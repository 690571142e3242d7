"""The robot's planning on the host: the CP-SAT allocation and scheduling models (``planner``),
the same models written straight into CP-SAT's proto (``proto``, the default build path), the
pool that solves a round's decisions in parallel with a cache (``pool``), and the offline
makespan-optimal allocation (``offline``).

May import: ``hrcsim.model``, ``hrcsim.config``; never the run, study, app or CLI wings.
"""

from hrcsim.planning import proto  # noqa: E402,F401  (registers the proto build path with the planner)
