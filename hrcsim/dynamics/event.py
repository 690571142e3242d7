"""Event dynamics: nominal action times, jumping from one event to the next.

Human physical actions last (round trip + handling distance) / speed; tablet
actions last their configured times; robot actions last the scenario's
executed robot times. With ``dynamics.duration_noise`` > 0 every duration is
scaled by a random factor (mean 1, that relative sd, floored at
``MIN_NOISE_FACTOR``).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from hrcsim import task

MIN_NOISE_FACTOR = 0.1  # keeps a noisy duration positive


class EventDynamics:
    name = "event"
    physical = False  # the engine jumps from event to event (no stepped agents)

    def __init__(self, scenario, human_cfg, robot_cfg, dynamics_cfg):
        self.human_trip = jnp.asarray(scenario.human_trip_m, jnp.float32)
        self.robot_trip = jnp.asarray(scenario.robot_trip_m, jnp.float32)
        self.d_handle = float(scenario.d_handle_m)
        self.colors = jnp.asarray(scenario.colors)
        self.robot_exec = jnp.asarray(scenario.robot_exec_s, jnp.float32)
        self.robot_return = jnp.asarray(scenario.robot_return_exec_s, jnp.float32)
        self.assign_time = float(human_cfg.assign_time_s)
        self.reject_time = float(human_cfg.reject_time_s)
        self.sa_dwell = float(robot_cfg.sa_dwell_s)
        self.noise = float(dynamics_cfg.duration_noise)

    def _noisy(self, d, key):
        if self.noise == 0.0:
            return d
        f = 1.0 + self.noise * jax.random.normal(key)
        return d * jnp.maximum(f, MIN_NOISE_FACTOR)

    def episode_data(self, speed: np.ndarray) -> np.ndarray:
        """(B, 4) seconds of the human's round trip per block color, at each human's speed."""
        return np.asarray(self.human_trip)[None, :] / np.asarray(speed, np.float32)[:, None]

    def human_duration(self, dyn, speed, act, color, key):
        c = jnp.maximum(color, 0)
        walk = dyn[c] + self.d_handle / speed
        d = jnp.select(
            [act == task.H_ASSIGN, act == task.H_REJECT],
            [jnp.float32(self.assign_time), jnp.float32(self.reject_time)],
            walk,
        )
        return self._noisy(d, key)

    def robot_timing(self, act, spot, key):
        s = jnp.maximum(spot, 0)
        d = jnp.where(act == task.R_RETURN, self.robot_return[s], self.robot_exec[self.colors[s]])
        d = self._noisy(d, key)
        dwell = jnp.minimum(self.sa_dwell, d)
        # Placing: at the shared area at the end; returning: at the start.
        sa_start = jnp.where(act == task.R_RETURN, 0.0, d - dwell)
        sa_end = jnp.where(act == task.R_RETURN, dwell, d)
        return d, sa_start, sa_end

    def human_travel(self, act, color):
        physical = (act == task.H_DO) | (act == task.H_DO_ASSIGNED) | (act == task.H_RETURN)
        return jnp.where(physical, self.human_trip[jnp.maximum(color, 0)], 0.0)

    def robot_travel(self, act, spot):
        s = jnp.maximum(spot, 0)
        # A returned block goes to the conveyor, beside the robot's near table.
        near = self.robot_trip.min()
        return jnp.where(act == task.R_NONE, 0.0, jnp.where(act == task.R_RETURN, near, self.robot_trip[self.colors[s]]))
