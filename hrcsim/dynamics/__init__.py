"""Dynamics backends: how the agents move, how long actions take and when the shared area is busy.

Every backend implements ``base.Dynamics``, the whole of what the episode
engine asks of one, and keeps its own part of the episode state, so that the
engine does not know which one runs: ``event`` jumps from event to event with
closed-form times (``times``, ``kinematics``); ``mjx`` steps both agents in a
MuJoCo scene of the room (``room``, ``mjx_trip``) between the events.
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
