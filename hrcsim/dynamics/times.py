"""The scenario's action times, as both backends draw them (the kitting room, paper §IV-A, §8).

Human physical actions last (round trip + handling distance) / speed;
tablet actions last their configured times; robot actions last the
scenario's executed robot times. With ``dynamics.duration_noise`` > 0 every
duration is scaled by a random factor (mean 1, that relative sd, floored at
``MIN_NOISE_FACTOR``). The event backend times actions by these; mjx keeps
them as the nominal times its stepped agents are held to.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from hrcsim.model import task

MIN_NOISE_FACTOR = 0.1  # keeps a noisy duration positive


class ActionTimes:
    """Static tables of the action times of one scenario; pure functions of one action."""

    def __init__(self, scenario, human_cfg, dynamics_cfg):
        self.human_trip_sc = jnp.asarray(scenario.human_trip_sc, jnp.float32)
        self.d_handle = float(scenario.d_handle_m)
        factor = scenario.human_exec_factor
        self.human_factor = None if factor is None else jnp.asarray(factor, jnp.float32)
        self.assign_time = float(human_cfg.assign_time_s)
        self.reject_time = float(human_cfg.reject_time_s)
        self.robot_exec = jnp.asarray(scenario.robot_exec_spot, jnp.float32)
        self.robot_return = jnp.asarray(scenario.robot_return_exec_s, jnp.float32)
        self.noise = float(dynamics_cfg.duration_noise)

    def noisy(self, d, key):
        """``d`` scaled by the duration noise drawn from ``key`` (``d`` itself without noise)."""
        if self.noise == 0.0:
            return d
        f = 1.0 + self.noise * jax.random.normal(key)
        return d * jnp.maximum(f, MIN_NOISE_FACTOR)

    def human_s(self, speed, act, spot, color, key):
        """Seconds from the human's decision to the end of its action (placement or tablet)."""
        c = jnp.maximum(color, 0)
        walk = self.human_trip_sc[jnp.maximum(spot, 0), c] / speed + self.d_handle / speed
        if self.human_factor is not None:  # sim2022 as_run: the 2022 code's leg times
            walk = walk * self.human_factor[jnp.maximum(spot, 0)]
        d = jnp.select(
            [act == task.H_ASSIGN, act == task.H_REJECT],
            [jnp.float32(self.assign_time), jnp.float32(self.reject_time)],
            walk,
        )
        return self.noisy(d, key)

    def handle_s(self, speed, key):
        """The handling part (picking, scanning, placing) of a physical human action."""
        return self.noisy(self.d_handle / speed, key)

    def robot_s(self, act, spot, key):
        """Seconds a robot action lasts (placing or returning a block at ``spot``)."""
        s = jnp.maximum(spot, 0)
        d = jnp.where(act == task.R_RETURN, self.robot_return[s], self.robot_exec[s])
        return self.noisy(d, key)
