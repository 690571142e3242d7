"""The interface every dynamics backend implements.

The engine asks a backend, inside jit and for one episode at a time, how
long a human or robot action lasts once started and during which interval
the robot occupies the shared area (the red light). Per-episode data a
backend needs (the human's trip times at its speed) is computed once per
batch on the host by ``episode_data`` and passed in as ``dyn``.
"""

from __future__ import annotations

from typing import Protocol

import jax


class Dynamics(Protocol):
    name: str

    def episode_data(self, speed) -> "np.ndarray":
        """(B, K) per-episode data computed on the host before the rounds (e.g. trip times)."""

    def human_duration(self, dyn: jax.Array, speed: jax.Array, act: jax.Array, spot: jax.Array, color: jax.Array,
                       key: jax.Array) -> jax.Array:
        """Seconds from the human's decision to the end of its action (placement or tablet)."""

    def human_lag(self, dyn: jax.Array, act: jax.Array) -> jax.Array:
        """Seconds a human action lasts beyond ``human_duration``, which the planner is not told."""

    def robot_timing(self, act: jax.Array, spot: jax.Array, key: jax.Array) -> tuple[jax.Array, ...]:
        """(duration, start, end of the red light around the manipulation at SA, start, end of
        the other pass through the zone in the action; inf if none), offsets from the action's start."""

    def human_travel(self, act: jax.Array, spot: jax.Array, color: jax.Array) -> jax.Array:
        """Metres the human walks for an action."""

    def robot_travel(self, act: jax.Array, spot: jax.Array) -> jax.Array:
        """Metres the robot base travels for an action."""
