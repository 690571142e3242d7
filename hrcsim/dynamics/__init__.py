"""Dynamics backends: how long actions take and when the shared area is busy.

Every backend offers the same small interface (``base.Dynamics``) so that the
episode engine does not know which one runs: ``event`` jumps from event to
event with nominal times; ``mjx`` (next) steps a MuJoCo scene of the room.
"""

from __future__ import annotations


def make(dynamics_cfg, scenario, human_cfg, robot_cfg):
    """The backend named by ``dynamics.name``."""
    name = dynamics_cfg.name
    if name == "event":
        from hrcsim.dynamics.event import EventDynamics

        return EventDynamics(scenario, human_cfg, robot_cfg, dynamics_cfg)
    if name == "mjx":
        from hrcsim.dynamics.mjx import MjxDynamics

        return MjxDynamics(scenario, human_cfg, robot_cfg, dynamics_cfg)
    raise ValueError(f"dynamics.name={name!r}: unknown backend; allowed: ['event', 'mjx']")
