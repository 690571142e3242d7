"""The interface every dynamics backend implements: all the engine asks of one.

The engine (``hrcsim.run.engine``) owns the task: choices, spot states,
stocks, beliefs, the log. A backend owns how the agents move and when the
shared area is busy, and keeps whatever it needs for that in its own pytree,
``EpisodeState.phys`` (``init_state``): nothing else of the state depends on
which backend runs, and the engine never asks which one it is.

The engine calls a backend, inside jit and for one episode at a time, when a
human action starts (``human_starts``), at every event (``human_yields``,
``red_light``, ``after_event``) and when a robot action starts
(``robot_starts``); and it hands its own per-episode steps to the backend's
``round_loop``, which advances the whole batch until every episode waits for
a plan or has ended (the event backend jumps from event to event; mjx steps
the agents in between). On the host, ``episode_data`` computes per-episode
inputs before the rounds (``EpisodeParams.dyn``) and ``measures`` the
backend's columns of the episode table after them.
"""

from __future__ import annotations

import abc
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from hrcsim.model.state import EpisodeParams, EpisodeState

Step = Callable[[EpisodeParams, EpisodeState], EpisodeState]


class EpisodeSteps(NamedTuple):
    """The engine's per-episode steps that a backend's round loop drives (pure, unbatched)."""

    decide: Step  # the human chooses its next action and starts it (``state.human_decides``)
    event: Step  # the next due action completes, or the episode ends
    timeout_s: float  # simulated seconds after which an episode ends as TIMEOUT


class HumanStart(NamedTuple):
    """How a human action that starts now unfolds (seconds; absolute times)."""

    told_s: jax.Array  # its nominal duration: what the planner is told
    end: jax.Array  # when it completes; inf: the backend marks it later (``round_loop``)
    travel_m: jax.Array  # metres walked, counted now; 0 where the backend counts them as it steps


class RobotStart(NamedTuple):
    """How a robot action that starts now unfolds (absolute times; inf: not (yet) known)."""

    end: jax.Array
    sa_start: jax.Array  # the red light of the manipulation at SA (``state.LOG_COLUMNS``)
    sa_end: jax.Array
    pass_start: jax.Array  # the action's other stay in the SA zone
    pass_end: jax.Array
    travel_m: jax.Array  # metres driven, counted now; 0 where the backend counts them as it steps


class EventOutcome(NamedTuple):
    """What the event that just happened did (per-episode bools), for ``after_event``."""

    human_done: jax.Array  # the human's action completed
    human_held: jax.Array  # the human's action was due but waits for the red light
    human_used_sa: jax.Array  # the human placed or removed a block at SA
    robot_done: jax.Array  # the robot's action completed


class Measures(NamedTuple):
    """What a backend measured over each episode: columns of the episode table (host, batched)."""

    min_clearance_m: np.ndarray  # smallest human-robot clearance; NaN where nothing is stepped
    human_max_speed_mps: np.ndarray
    robot_max_speed_mps: np.ndarray
    red_light_margin_m: np.ndarray  # the busy robot's smallest distance from SA at a human place/remove
    n_physics_steps: np.ndarray  # control periods stepped; 0 where nothing is stepped


class Dynamics(abc.ABC):
    """A dynamics backend: static, host-side tables plus pure functions of one episode."""

    name: str

    # ------------------------------------------------------------- host side
    @abc.abstractmethod
    def episode_data(self, speed: np.ndarray) -> np.ndarray:
        """(B, K) per-episode data computed on the host before the rounds (``EpisodeParams.dyn``)."""

    @abc.abstractmethod
    def measures(self, phys) -> Measures:
        """The backend's columns of the episode table from a batch of final ``phys`` (host arrays)."""

    # ------------------------------------------------------ one episode, jit
    @abc.abstractmethod
    def init_state(self):
        """The backend's state of an episode at its start (``EpisodeState.phys``)."""

    @abc.abstractmethod
    def human_starts(self, ep: EpisodeParams, s: EpisodeState, act, spot, color, key) -> tuple:
        """(phys, HumanStart) of the human action ``act`` chosen now in ``s``; H_NONE: none starts.

        ``key`` is the action's own draw (duration noise)."""

    @abc.abstractmethod
    def human_yields(self, s: EpisodeState, th, tr) -> jax.Array:
        """Whether the human's action, due at ``th`` together with the robot's at ``tr``, lets the robot's go first."""

    @abc.abstractmethod
    def red_light(self, s: EpisodeState, t) -> tuple[jax.Array, jax.Array]:
        """(on, off): whether the busy robot holds the shared area at ``t``, so that a human action
        due then waits, and when the light goes off."""

    @abc.abstractmethod
    def after_event(self, s: EpisodeState, ev: EventOutcome):
        """The backend's state after the event ``ev`` in state ``s`` (as it was before the event)."""

    @abc.abstractmethod
    def robot_starts(self, ep: EpisodeParams, s: EpisodeState, act, spot, key) -> tuple:
        """(phys, RobotStart) of the robot action ``act`` that starts now in ``s``.

        ``key`` is the action's own draw (duration noise). The engine keeps both
        only where the plan starts an action (``act`` is not R_NONE)."""

    # ------------------------------------------------------------ the batch
    @abc.abstractmethod
    def round_loop(self, steps: EpisodeSteps, ep: EpisodeParams, s: EpisodeState) -> EpisodeState:
        """Advance a batch (leading axis) until each episode waits for a plan or has ended
        (``state.running`` is false), by the engine's ``steps`` and the backend's own motion."""


def select_episodes(mask, new, old):
    """Per-episode select over a batched pytree: ``new`` where ``mask`` (B,), else ``old``."""
    def sel(x, y):
        return jnp.where(mask.reshape(mask.shape + (1,) * (x.ndim - 1)), x, y)

    return jax.tree.map(sel, new, old)
