"""The synthetic human, as pure JAX policies: the paper's synthetic human (§VI) (``decide``) and the 2022 reference (``decide_sim2022``).

Each policy is written for one human and one decision point; the engine
vmaps it. It only chooses: what the choice does to the task is applied by
the engine. Every random draw comes from the key passed in.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from hrcsim.model import task


class HumanParams(NamedTuple):
    """Per-human parameters; a population is a batch of these."""

    p_follow: jax.Array
    p_error: jax.Array
    speed: jax.Array
    drift_at: jax.Array  # fraction of spots placed correctly when the drift happens; > 1 = never
    drift_to: jax.Array  # above drift_at: the change is linear in that fraction up to here; else a step
    p_follow_after: jax.Array
    p_error_after: jax.Array
    # Chance that an own move is an assignment; NaN = g(p_follow). Shape () or (3,): [the first move
    # of the episode, later while the robot has no human-assigned subtask waiting, while it has one]
    # (the study human, docs/study.md).
    p_assign: jax.Array
    # Time of the human's first decision, s after the episode's start (0 for the paper's human; the study
    # population's measured start delay, docs/study.md). Until then nobody acts.
    start_s: jax.Array
    # Decision latency, s: an own placement (H1) is chosen no sooner than this after the human's
    # previous action ended; it is free meanwhile (0 for the paper's human; the study population's fitted
    # think time, docs/study.md).
    think_s: jax.Array


def drift_weight(frac, at, to):
    """How far a gradual change has gone at a fraction ``frac`` of spots placed correctly: 0 before
    ``at``, 1 from ``to`` on, linear between (``to`` > ``at``)."""
    span = jnp.where(to > at, to - at, 1.0)
    return jnp.clip((frac - at) / span, 0.0, 1.0)


class HumanConstants(NamedTuple):
    """Policy constants shared by every human of a run (from ``HumanConfig``)."""

    p_reject: float
    p_self_correct: float
    close_weight: float
    far_weight: float
    assign_poly: tuple
    spot_far: jax.Array  # (20,) bool: the spot's block is on the human's far side
    colors: jax.Array  # (20,) color of each spot
    cascade: bool = True  # sim2022 policy: an erring human may place on an uncorrected wrong block
    take_back: bool = True  # sim2022 policy: with nothing else to do, take a block back from the robot's tray


class Choice(NamedTuple):
    act: jax.Array  # task.H_* code; H_NONE = nothing feasible, wait
    spot: jax.Array
    color: jax.Array  # color carried (H1/H4) or named (H2)
    wrong: jax.Array  # bool: wrong color placed or named
    real_choice: jax.Array  # bool: more than one option existed


def assign_probability(poly, p_follow):
    """g(p_follow): chance that an own move is an assignment to the robot."""
    a, b, c = poly
    return jnp.clip(a * p_follow**2 + b * p_follow + c, 0.0, 1.0)


def own_assign_probability(poly, p_follow, p_assign, first, robot_queued):
    """Chance that an own move is an assignment to the robot.

    ``p_assign``: a scalar (one rate) or [rate of the episode's first move,
    later while the robot's queue of human-assigned subtasks is empty, while
    it is not]; NaN: g(p_follow).
    """
    pa = jnp.broadcast_to(jnp.asarray(p_assign, jnp.float32), (3,))
    rate = jnp.where(first, pa[0], jnp.where(robot_queued, pa[2], pa[1]))
    return jnp.where(jnp.isnan(rate), assign_probability(poly, p_follow), rate)


def _weighted_pick(key, mask, weights):
    """Index drawn with probability proportional to weights over mask (-1 if empty)."""
    w = jnp.where(mask, weights, 0.0)
    total = w.sum()
    u = jax.random.uniform(key) * total
    idx = jnp.searchsorted(jnp.cumsum(w), u, side="right")
    idx = jnp.minimum(idx, mask.shape[0] - 1)
    return jnp.where(total > 0, idx, -1)


def decide(
    consts: HumanConstants,
    p_follow,
    p_error,
    p_assign,
    key,
    spot_state,
    available,
    human_stock,
    misplaced_free,
    own_only=False,
) -> Choice:
    """One decision of an idle human.

    ``available`` marks spots that are empty, not being worked on and whose
    predecessor holds a block; ``misplaced_free`` marks wrong blocks nobody is
    removing. ``p_assign`` (NaN: g(p_follow)) is the chance that an own move
    is an assignment to the robot, one rate or two (``own_assign_probability``:
    the robot waits for a subtask the human assigned, or not). Order of the draws: follow, reject, self-correct, assign, pick,
    error color. ``own_only``: the human has already chosen to lead (it thought about an own
    placement, ``HumanParams.think_s``): it follows only when it has no own spot.
    """
    k_follow, k_reject, k_self, k_assign, k_pick, k_err, k_wrong = jax.random.split(key, 7)
    colors = consts.colors
    spot_far = consts.spot_far
    in_stock = human_stock[colors] > 0

    assigned = available & (spot_state == task.ASSIGNED_HUMAN) & in_stock
    own = available & (spot_state == task.INITIAL)
    own_doable = own & in_stock
    n_assigned = assigned.sum()
    n_own = own.sum()
    has_assigned = n_assigned > 0
    has_own = n_own > 0
    real_choice = (n_assigned + n_own) >= 2

    close_w = jnp.where(spot_far, 1.0, consts.close_weight)
    far_w = jnp.where(spot_far, consts.far_weight, 1.0)

    follow = has_assigned & (((jax.random.uniform(k_follow) < p_follow) & ~own_only) | ~has_own)
    leader = ~follow
    reject = leader & has_assigned & (jax.random.uniform(k_reject) < consts.p_reject)
    self_correct = (
        leader & ~reject & misplaced_free.any() & (jax.random.uniform(k_self) < consts.p_self_correct)
    )
    own_move = leader & ~reject & ~self_correct & has_own
    forced_self = (n_own == 1) & ~has_assigned
    robot_queued = (available & ((spot_state == task.ASSIGNED_ROBOT_CORRECT)
                                 | (spot_state == task.ASSIGNED_ROBOT_WRONG))).any()
    first = (spot_state == task.INITIAL).all()  # nothing assigned or placed yet: the episode's first move
    p_own_assign = own_assign_probability(consts.assign_poly, p_follow, p_assign, first, robot_queued)
    wants_assign = ~forced_self & (jax.random.uniform(k_assign) < p_own_assign)
    # A human out of stock for every own candidate can still assign it to the robot.
    do_assign = own_move & (wants_assign | ~own_doable.any())
    do_self = own_move & ~do_assign

    pick_assigned = _weighted_pick(k_pick, assigned, close_w)
    pick_reject = _weighted_pick(k_pick, assigned, jnp.ones_like(close_w))
    pick_self = _weighted_pick(k_pick, own_doable, close_w)
    pick_assign = _weighted_pick(k_pick, own, far_w)
    pick_return = _weighted_pick(k_pick, misplaced_free, jnp.ones_like(close_w))

    act = jnp.select(
        [follow, reject, self_correct, do_assign, do_self],
        [task.H_DO_ASSIGNED, task.H_REJECT, task.H_RETURN, task.H_ASSIGN, task.H_DO],
        task.H_NONE,
    )
    spot = jnp.select(
        [follow, reject, self_correct, do_assign, do_self],
        [pick_assigned, pick_reject, pick_return, pick_assign, pick_self],
        -1,
    )
    safe_spot = jnp.maximum(spot, 0)
    right = colors[safe_spot]

    # Errors: a wrong color, uniform over the other colors (in stock, for a placement).
    may_err = (act == task.H_DO) | (act == task.H_ASSIGN)
    err_draw = may_err & (jax.random.uniform(k_err) < p_error)
    others = jnp.arange(task.N_COLORS) != right
    others_ok = jnp.where(act == task.H_DO, others & (human_stock > 0), others)
    wrong_color = _weighted_pick(k_wrong, others_ok, jnp.ones(task.N_COLORS))
    wrong = err_draw & (wrong_color >= 0)
    color = jnp.where(wrong, wrong_color, right)
    color = jnp.where(act == task.H_NONE, -1, color)
    return Choice(act=act, spot=spot, color=color, wrong=wrong, real_choice=real_choice)


def decide_sim2022(
    consts: HumanConstants,
    p_follow,
    p_error,
    p_assign,
    key,
    spot_state,
    available,
    human_stock,
    pred_misplaced,
) -> Choice:
    """One decision of the 2022 reference human (human.py:162-345).

    ``available`` marks empty spots nobody works on whose predecessor holds a
    block; ``pred_misplaced`` marks spots whose predecessor holds a wrong
    block. One error draw per decision decides whether this action is wrong.
    In order: follow (uniform over the robot's feasible assignments, with
    probability p_follow); an own move, assigning (weight ``far_weight`` on
    far spots) or doing (weight ``close_weight`` on close spots), from the
    candidates with a correct predecessor, or, when erring, also those on top
    of a wrong block (``cascade``); a forced follow; a take-back from the
    robot's tray (a wrong block carried to its spot is the double error).
    Draw order: follow, error, assign, pick, color.
    """
    k_follow, k_err, k_assign, k_pick, k_wrong = jax.random.split(key, 5)
    colors = consts.colors
    far = consts.spot_far
    in_stock = human_stock[colors] > 0
    r_h = available & (spot_state == task.ASSIGNED_HUMAN) & in_stock
    cand = available & (spot_state == task.INITIAL)
    a_ok = cand & ~pred_misplaced
    a_casc = cand & pred_misplaced if consts.cascade else jnp.zeros_like(cand)
    e = jax.random.uniform(k_err) < p_error
    a_err = a_ok | a_casc
    n_ok = a_ok.sum()
    has_rh = r_h.any()
    pool = jnp.where(e, a_err, a_ok)

    follow = has_rh & (jax.random.uniform(k_follow) < p_follow)
    own = ~follow & (a_ok.any() | (e & a_casc.any()))
    g = own_assign_probability(consts.assign_poly, p_follow, jnp.asarray(p_assign).reshape(-1)[0], False, False)
    may_assign = (n_ok > 1) | has_rh
    do_assign = own & may_assign & (jax.random.uniform(k_assign) < g)
    doable = pool & in_stock
    # Out of stock for every candidate of its own: it can still assign one to the robot.
    do_assign = do_assign | (own & ~doable.any())
    do_self = own & ~do_assign
    forced = ~follow & ~own & has_rh
    tray = available & ((spot_state == task.ASSIGNED_ROBOT_WRONG) | (spot_state == task.ASSIGNED_ROBOT_CORRECT))
    take = ~follow & ~own & ~forced & tray.any() & consts.take_back

    close_w = jnp.where(far, 1.0, consts.close_weight)
    far_w = jnp.where(far, consts.far_weight, 1.0)
    ones = jnp.ones_like(close_w)
    pick_follow = _weighted_pick(k_pick, r_h, ones)
    pick_forced = _weighted_pick(k_pick, r_h, close_w)
    pick_assign = _weighted_pick(k_pick, pool, far_w)
    pick_self = _weighted_pick(k_pick, doable, close_w)
    pick_take = _weighted_pick(k_pick, tray & in_stock, ones)
    take = take & (pick_take >= 0)

    conds = [follow, do_assign, do_self, forced, take]
    act = jnp.select(conds, [task.H_DO_ASSIGNED, task.H_ASSIGN, task.H_DO, task.H_DO_ASSIGNED, task.H_DO], task.H_NONE)
    spot = jnp.select(conds, [pick_follow, pick_assign, pick_self, pick_forced, pick_take], -1)
    act = jnp.where(spot < 0, task.H_NONE, act)
    safe = jnp.maximum(spot, 0)
    right = colors[safe]
    casc_spot = pred_misplaced[safe]
    double = take & (spot_state[safe] == task.ASSIGNED_ROBOT_WRONG)
    own_err = (do_assign | do_self) & e
    # A wrong color: uniform over the other three, over all four on top of a wrong block.
    allowed = jnp.where(casc_spot, jnp.ones(task.N_COLORS, bool), jnp.arange(task.N_COLORS) != right)
    allowed = jnp.where(act == task.H_DO, allowed & (human_stock > 0), allowed)
    wrong_color = _weighted_pick(k_wrong, allowed, jnp.ones(task.N_COLORS))
    wrong = (own_err | double) & (wrong_color >= 0)
    color = jnp.where(wrong, wrong_color, right)
    color = jnp.where(act == task.H_NONE, -1, color)
    real = follow | do_assign | (do_self & (a_err.sum() > 1))
    return Choice(act=act, spot=spot, color=color, wrong=wrong, real_choice=real)
