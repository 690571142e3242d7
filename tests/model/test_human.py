"""The synthetic human's decision rule (the paper's synthetic human, §VI), checked by sampling many decisions."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hrcsim.model import human, task

N = 20000
# Pattern-like colors: spot i has color i % 4 (green, orange, pink, blue).
COLORS = jnp.arange(task.N_SPOTS) % task.N_COLORS
HUMAN_FAR = jnp.array([False, False, True, True])
POLY = (0.3636, -1.356, 0.9982)


def consts(**kw):
    base = dict(
        p_reject=0.0, p_self_correct=0.0, close_weight=2.0, far_weight=2.0, assign_poly=POLY,
        spot_far=HUMAN_FAR[COLORS], colors=COLORS,
    )
    base.update(kw)
    return human.HumanConstants(**base)


def sample(c, p_follow, p_error, state, available, stock=None, misplaced=None, p_assign=float("nan"), own_only=False):
    stock = jnp.full(task.N_COLORS, 10) if stock is None else stock
    misplaced = jnp.zeros(task.N_SPOTS, bool) if misplaced is None else misplaced
    keys = jax.random.split(jax.random.PRNGKey(0), N)
    f = jax.jit(jax.vmap(lambda k: human.decide(c, p_follow, p_error, p_assign, k, state, available, stock, misplaced,
                                                        own_only)))
    return jax.tree.map(np.asarray, f(keys))


def first_spots(*spots):
    m = np.zeros(task.N_SPOTS, bool)
    m[list(spots)] = True
    return jnp.asarray(m)


def test_follow_probability_and_own_move_mix():
    state = jnp.full(task.N_SPOTS, task.INITIAL).at[0].set(task.ASSIGNED_HUMAN)
    avail = first_spots(0, 5, 10, 15)
    p_f = 0.6
    ch = sample(consts(), p_f, 0.0, state, avail)
    follow = ch.act == task.H_DO_ASSIGNED
    assert abs(follow.mean() - p_f) < 0.015
    assert (ch.spot[follow] == 0).all()
    g = POLY[0] * p_f**2 + POLY[1] * p_f + POLY[2]
    assign = ch.act == task.H_ASSIGN
    assert abs(assign.mean() - (1 - p_f) * g) < 0.015
    assert not np.isin(ch.spot[assign], [0]).any()  # an assigned-to-human spot is not assigned back
    assert ch.real_choice.all()


def test_a_human_that_thought_about_an_own_placement_leads():
    """own_only (after a think, HumanParams.think_s): no follow while an own spot is open; the own-move
    mix is the same as a leader's; with no own spot left it still follows."""
    state = jnp.full(task.N_SPOTS, task.INITIAL).at[0].set(task.ASSIGNED_HUMAN)
    p_f = 0.6
    ch = sample(consts(), p_f, 0.0, state, first_spots(0, 5, 10, 15), own_only=True)
    assert not (ch.act == task.H_DO_ASSIGNED).any()
    g = POLY[0] * p_f**2 + POLY[1] * p_f + POLY[2]
    assert abs((ch.act == task.H_ASSIGN).mean() - g) < 0.015
    only_assigned = sample(consts(), p_f, 0.0, state, first_spots(0), own_only=True)
    assert (only_assigned.act == task.H_DO_ASSIGNED).all()


def test_close_table_bias_and_far_bias_for_assignments():
    state = jnp.full(task.N_SPOTS, task.INITIAL)
    avail = first_spots(0, 2)  # spot 0 green (close), spot 2 pink (far)
    ch = sample(consts(), 0.6, 0.0, state, avail)
    own = ch.act == task.H_DO
    # close candidates count twice: 2/3 of self-selections go to the close spot
    assert abs((ch.spot[own] == 0).mean() - 2 / 3) < 0.02
    assign = ch.act == task.H_ASSIGN
    assert abs((ch.spot[assign] == 2).mean() - 2 / 3) < 0.03


def test_error_rate_and_wrong_colors():
    state = jnp.full(task.N_SPOTS, task.INITIAL)
    avail = first_spots(0, 5, 10, 15)
    ch = sample(consts(), 0.9, 0.4, state, avail)
    acted = (ch.act == task.H_DO) | (ch.act == task.H_ASSIGN)
    assert abs(ch.wrong[acted].mean() - 0.4) < 0.015
    right = np.asarray(COLORS)[ch.spot]
    assert (ch.color[acted & ch.wrong] != right[acted & ch.wrong]).all()
    assert (ch.color[acted & ~ch.wrong] == right[acted & ~ch.wrong]).all()


def test_single_spot_left_is_done_by_the_human():
    state = jnp.full(task.N_SPOTS, task.PLACED_CORRECT).at[7].set(task.INITIAL)
    ch = sample(consts(), 0.3, 0.0, state, first_spots(7))
    assert (ch.act == task.H_DO).all() and (ch.spot == 7).all()
    assert not ch.real_choice.any()


def test_nothing_feasible_means_wait_and_out_of_stock_is_never_placed():
    state = jnp.full(task.N_SPOTS, task.INITIAL)
    ch = sample(consts(), 0.5, 0.5, state, jnp.zeros(task.N_SPOTS, bool))
    assert (ch.act == task.H_NONE).all()
    stock = jnp.array([0, 10, 10, 10])  # no green
    ch = sample(consts(), 0.9, 0.8, state, first_spots(0, 1), stock=stock)
    placed = ch.act == task.H_DO
    assert placed.any() and (ch.color[placed] != 0).all()


@pytest.mark.parametrize("p_reject", [0.0, 0.5])
def test_reject_only_when_leading(p_reject):
    state = jnp.full(task.N_SPOTS, task.INITIAL).at[0].set(task.ASSIGNED_HUMAN)
    ch = sample(consts(p_reject=p_reject), 0.2, 0.0, state, first_spots(0, 5))
    rej = (ch.act == task.H_REJECT).mean()
    assert abs(rej - 0.8 * p_reject) < 0.015
    assert (ch.spot[ch.act == task.H_REJECT] == 0).all()


def test_fitted_assignment_rate_replaces_g():
    state = jnp.full(task.N_SPOTS, task.INITIAL)
    avail = first_spots(0, 5, 10, 15)
    ch = sample(consts(), 0.9, 0.0, state, avail, p_assign=0.45)
    assert abs((ch.act == task.H_ASSIGN).mean() - 0.45) < 0.015


def test_study_human_assigns_at_the_rate_of_its_state():
    """p_assign = [first move, robot queue empty, robot queue not empty] (docs/study.md)."""
    rates = jnp.array([0.9, 0.5, 0.2])
    avail = first_spots(0, 5, 10, 15)
    start = jnp.full(task.N_SPOTS, task.INITIAL)
    first = sample(consts(), 0.5, 0.0, start, avail, p_assign=rates)
    assert abs((first.act == task.H_ASSIGN).mean() - 0.9) < 0.015
    # Something placed, nothing waiting for the robot: the empty-queue rate.
    placed = start.at[4].set(task.PLACED_CORRECT)
    empty = sample(consts(), 0.5, 0.0, placed, avail, p_assign=rates)
    assert abs((empty.act == task.H_ASSIGN).mean() - 0.5) < 0.015
    # A spot the human assigned waits for the robot: the queued rate, over the remaining own moves.
    queued = start.at[15].set(task.ASSIGNED_ROBOT_CORRECT)
    q = sample(consts(), 0.5, 0.0, queued, avail, p_assign=rates)
    assert abs((q.act == task.H_ASSIGN).mean() - 0.2) < 0.015
    assert not (q.spot[q.act == task.H_ASSIGN] == 15).any()
    # One rate for every state is the same as a scalar.
    same = sample(consts(), 0.5, 0.0, queued, avail, p_assign=jnp.array([0.2, 0.2, 0.2]))
    scalar = sample(consts(), 0.5, 0.0, queued, avail, p_assign=0.2)
    np.testing.assert_array_equal(same.act, scalar.act)


# ---------------------------------------------------------------------------
# The 2022 reference human (the 2022 human, human.py:162-345)


def sample22(c, p_follow, p_error, state, available, pred_wrong=None, stock=None):
    stock = jnp.full(task.N_COLORS, 10) if stock is None else stock
    pred_wrong = jnp.zeros(task.N_SPOTS, bool) if pred_wrong is None else pred_wrong
    keys = jax.random.split(jax.random.PRNGKey(1), N)
    f = jax.jit(jax.vmap(lambda k: human.decide_sim2022(c, p_follow, p_error, float("nan"), k, state, available,
                                                         stock, pred_wrong)))
    return jax.tree.map(np.asarray, f(keys))


def test_sim2022_follows_uniformly_and_leads_otherwise():
    # Spots 0 (close) and 2 (far) assigned by the robot; 5 and 10 free.
    state = jnp.full(task.N_SPOTS, task.INITIAL).at[0].set(task.ASSIGNED_HUMAN).at[2].set(task.ASSIGNED_HUMAN)
    ch = sample22(consts(), 0.6, 0.0, state, first_spots(0, 2, 5, 10))
    follow = ch.act == task.H_DO_ASSIGNED
    assert abs(follow.mean() - 0.6) < 0.015
    # A voluntary follow has no distance bias (unlike the paper's synthetic human (§VI)).
    assert abs((ch.spot[follow] == 0).mean() - 0.5) < 0.02
    own = ~follow
    assert np.isin(ch.act[own], [task.H_DO, task.H_ASSIGN]).all()
    assert np.isin(ch.spot[own], [5, 10]).all()
    assert ch.real_choice.all()


def test_sim2022_forced_follow_prefers_close_and_is_no_real_choice():
    state = jnp.full(task.N_SPOTS, task.INITIAL).at[0].set(task.ASSIGNED_HUMAN).at[2].set(task.ASSIGNED_HUMAN)
    ch = sample22(consts(), 0.0, 0.0, state, first_spots(0, 2))
    assert (ch.act == task.H_DO_ASSIGNED).all()
    assert abs((ch.spot == 0).mean() - 2 / 3) < 0.02  # close counted twice
    assert not ch.real_choice.any()


def test_sim2022_assigns_only_with_more_than_one_candidate_or_assignments_pending():
    state = jnp.full(task.N_SPOTS, task.INITIAL)
    alone = sample22(consts(), 0.3, 0.0, state, first_spots(5))
    assert (alone.act == task.H_DO).all() and (alone.spot == 5).all() and not alone.real_choice.any()
    two = sample22(consts(), 0.3, 0.0, state, first_spots(5, 10))
    g = POLY[0] * 0.09 + POLY[1] * 0.3 + POLY[2]
    assert abs((two.act == task.H_ASSIGN).mean() - g) < 0.015
    assert two.real_choice.all()


def test_sim2022_cascade_only_when_erring():
    # Spot 1's predecessor holds a wrong block; nothing else is free.
    pred_wrong = first_spots(1)
    state = jnp.full(task.N_SPOTS, task.INITIAL).at[0].set(task.MISPLACED)
    careful = sample22(consts(), 0.5, 0.0, state, first_spots(1), pred_wrong)
    assert (careful.act == task.H_NONE).all()
    erring = sample22(consts(), 0.5, 1.0, state, first_spots(1), pred_wrong)
    assert (erring.act == task.H_DO).all() and (erring.spot == 1).all() and erring.wrong.all()
    # On top of a wrong block any of the four colors goes (the action is wrong whatever it is).
    assert len(np.unique(erring.color)) == task.N_COLORS
    off = sample22(consts(cascade=False), 0.5, 1.0, state, first_spots(1), pred_wrong)
    assert (off.act == task.H_NONE).all()


def test_sim2022_take_back_and_double_error():
    wrong = jnp.full(task.N_SPOTS, task.INITIAL).at[5].set(task.ASSIGNED_ROBOT_WRONG)
    ch = sample22(consts(), 0.5, 0.0, wrong, first_spots(5))
    assert (ch.act == task.H_DO).all() and (ch.spot == 5).all()
    assert ch.wrong.all() and (ch.color != np.asarray(COLORS)[5]).all()  # the double error: no p_error draw
    assert not ch.real_choice.any()
    right = jnp.full(task.N_SPOTS, task.INITIAL).at[5].set(task.ASSIGNED_ROBOT_CORRECT)
    ch = sample22(consts(), 0.5, 1.0, right, first_spots(5))
    assert (ch.act == task.H_DO).all() and not ch.wrong.any()
    assert (sample22(consts(take_back=False), 0.5, 0.0, wrong, first_spots(5)).act == task.H_NONE).all()


def test_sim2022_wrong_color_is_another_color():
    ch = sample22(consts(), 0.0, 1.0, jnp.full(task.N_SPOTS, task.INITIAL), first_spots(0, 5, 10))
    own = (ch.act == task.H_DO) | (ch.act == task.H_ASSIGN)
    assert own.all() and ch.wrong.all()
    assert (ch.color != np.asarray(COLORS)[ch.spot]).all()


def _drift_weight_np(frac, at, to):
    """The gradual change's closed form: 0 before at, linear to 1 at to, 1 after."""
    frac = np.asarray(frac, np.float64)
    return np.where(frac <= at, 0.0, np.where(frac >= to, 1.0, (frac - at) / (to - at)))


@pytest.mark.parametrize(("at", "to"), [(0.2, 0.6), (0.0, 1.0), (0.5, 0.55)])
def test_the_gradual_drift_is_its_closed_form(at, to):
    frac = np.arange(21) / 20  # every fraction of the 20 spots placed correctly
    w = jax.jit(human.drift_weight)(jnp.asarray(frac, jnp.float32), jnp.float32(at), jnp.float32(to))
    np.testing.assert_allclose(np.asarray(w), _drift_weight_np(frac, at, to), rtol=0, atol=1e-6)
