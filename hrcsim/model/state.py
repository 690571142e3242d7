"""The state of one collaboration as the jitted engine carries it (the paper's algorithm, §III-D).

Pytrees of one episode (the engine vmaps them over the batch): its inputs
(``EpisodeParams``), the counts of the episode table (``Counters``), what the
event loop advances (``EpisodeState``) and what the host reads to plan
(``DecisionView``). ``EpisodeState.phys`` is the dynamics backend's own
pytree (``Dynamics.init_state``); every other field means the same under
every backend. Also here: the robot's phases, the queries on a state that the
engine and the backends' round loops share, and the layout of the action log
that the tables and the pictures read.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from hrcsim.model import estimator, human, task

INF = jnp.float32(jnp.inf)

# Robot phases (``EpisodeState.r_phase``).
R_WAIT_FIRST = 0  # waits for the human's first action
R_NEEDS_PLAN = 1  # idle, the host must plan
R_BUSY = 2
R_IDLE = 3  # the last plan had nothing for it; re-plans when the task changes

# Columns of the action log: one row per finished action (tablet actions included).
# sa_start/sa_end: the robot's interval at SA of the manipulation; pass_start/pass_end: its other
# stay inside the SA zone in the same action (driving off at the start of a placement, arriving back
# at the end of a return; NaN where the backend has none).
LOG_COLUMNS = ("t_start", "t_end", "agent", "act", "spot", "color", "wrong", "sa_start", "sa_end",
               "pass_start", "pass_end")
LOG_FIELDS = len(LOG_COLUMNS)
AGENT_HUMAN = 0
AGENT_ROBOT = 1
R_ASSIGN = 2  # R2 in the log
R_REJECT = 6  # R6 in the log


class EpisodeParams(NamedTuple):
    """Per-episode inputs: the human and the planner variant."""

    human: human.HumanParams
    adaptive: jax.Array  # bool: beliefs are updated and used
    fixed_p_f: jax.Array
    fixed_p_e: jax.Array
    oracle: jax.Array  # bool: the planner uses the human's true current p_follow, p_error
    key: jax.Array
    dyn: jax.Array  # (K,) the dynamics backend's per-episode data (``Dynamics.episode_data``)


class Counters(NamedTuple):
    wrong_placements: jax.Array
    wrong_assignments: jax.Array
    assigned_to_human: jax.Array  # R2
    assigned_to_robot: jax.Array  # H2
    followed: jax.Array  # H4
    robot_rejects: jax.Array  # R6
    human_rejects: jax.Array  # H6
    robot_returns: jax.Array  # R3
    human_returns: jax.Array  # H3
    human_by_robot: jax.Array  # the robot did a spot it had assigned to the human
    decisions: jax.Array
    events: jax.Array


class EpisodeState(NamedTuple):
    t: jax.Array
    status: jax.Array
    key: jax.Array
    spot_state: jax.Array  # (20,)
    spot_block: jax.Array  # (20,) color on the spot, -1 empty
    human_stock: jax.Array  # (4,)
    robot_stock: jax.Array  # (4,)
    h_act: jax.Array
    h_spot: jax.Array
    h_color: jax.Array
    h_wrong: jax.Array
    h_end: jax.Array  # when the human's action completes (inf: not yet known, or none)
    h_start: jax.Array
    h_eta: jax.Array  # nominal end of the human's action: what the planner is told
    h_waiting: jax.Array
    # The human's decision latency (``HumanParams.think_s``): when its last action ended (or the
    # episode's start) and until when it is thinking before an own placement (no action, no spot).
    h_free: jax.Array
    h_ready: jax.Array
    h_own: jax.Array  # bool: the human thought about an own placement; it leads when it decides next
    p_follow: jax.Array  # current behaviour (after any drift)
    p_error: jax.Array
    t_drift: jax.Array  # when the human's behaviour changed (human.drift; inf: not, or not yet)
    r_phase: jax.Array  # R_* above
    r_act: jax.Array
    r_spot: jax.Array
    r_seen_pending: jax.Array  # bool: assignments to the human were pending at the robot's last decision
    r_carry: jax.Array  # R3: color of the wrong block the robot went for (-1 none); read with
    # scenario.release_correction_on_start, where the spot is freed when the return starts
    r_end: jax.Array  # when the robot's action completes (inf: not yet known, or none)
    r_start: jax.Array
    r_sa_start: jax.Array  # the robot's stays in its SA zone during the action (LOG_COLUMNS)
    r_sa_end: jax.Array
    r_pass_start: jax.Array
    r_pass_end: jax.Array
    belief: estimator.Belief
    n: Counters
    placed: jax.Array  # (2, 4) correct placements by agent (0 human, 1 robot) and color
    h_idle: jax.Array
    r_idle: jax.Array
    h_red_wait: jax.Array
    h_travel: jax.Array
    r_travel: jax.Array
    traj_t: jax.Array  # (D,) belief trajectory at robot decisions
    traj_pf: jax.Array
    traj_pe: jax.Array
    traj_assigned: jax.Array  # cumulative R2 count after each decision
    traj_true_pf: jax.Array  # the human's current P_follow, P_error at each decision (after any drift)
    traj_true_pe: jax.Array
    log: jax.Array  # (L, LOG_FIELDS) float32 action log, rows in completion order; unused rows NaN
    n_log: jax.Array
    phys: Any  # the dynamics backend's own state (``Dynamics.init_state``)


class DecisionView(NamedTuple):
    """What the host needs to plan: one row per episode, one transfer per round."""

    pending: jax.Array  # (B,) bool
    spot_state: jax.Array
    human_spot: jax.Array  # spot the human physically works on, -1 none
    human_remaining: jax.Array
    robot_can: jax.Array
    human_can: jax.Array
    b_f: jax.Array  # beliefs; the host takes their means in float64 so that plans
    b_e: jax.Array  # do not depend on how the batch is vectorised
    adaptive: jax.Array
    fixed_p_f: jax.Array
    fixed_p_e: jax.Array
    oracle: jax.Array
    p_follow: jax.Array  # the human's true current values (planner=oracle)
    p_error: jax.Array


def running(s: EpisodeState) -> jax.Array:
    """The episode goes on without the host: it has not ended and no robot plan is pending."""
    return (s.status == task.RUNNING) & (s.r_phase != R_NEEDS_PLAN)


def human_decides(s: EpisodeState) -> jax.Array:
    """The human is free and not waiting for the robot: it chooses its next action now."""
    return (s.h_act == task.H_NONE) & ~s.h_waiting & (s.t >= s.h_ready)


def action_ends(s: EpisodeState) -> tuple[jax.Array, jax.Array]:
    """(human, robot): when each agent's current action completes; inf for an agent with none."""
    # A thinking human (no action, ``h_ready`` ahead) has its think's end as its next event.
    th = jnp.where(s.h_act != task.H_NONE, s.h_end, jnp.where(s.h_ready > s.t, s.h_ready, INF))
    tr = jnp.where(s.r_phase == R_BUSY, s.r_end, INF)
    return th, tr
