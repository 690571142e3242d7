"""The robot's belief over the human's following preference and error-proneness (the paper's belief updates, §IV-B).

Two discrete beliefs on evenly spaced grids over [0, 1]: ``b_f`` over alpha_f
(0 = prefers to lead, 1 = prefers to follow) and ``b_e`` over alpha_e
(0 = accurate, 1 = error-prone). Each belief keeps a bounded history of the
last ``k`` observation classes; the likelihood of an observation is computed
from that history *before* the observation is appended. With ``forgetting``
below 1 the belief is flattened (raised to that power) before each update.

Everything here except ``make_params`` and ``transition_matrix`` is a pure JAX
function of one human; callers add ``vmap`` and ``jit``. Updates take an
``active`` flag instead of branching so that a batch can update only some of
its humans.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from scipy import stats

from hrcsim.model.task import E_CORRECT, E_WRONG, F_ASSIGN, F_FOLLOW, F_OTHER

DTYPE = jnp.float32


class EstimatorParams(NamedTuple):
    """Constant arrays of the estimator, built once on the host by ``make_params``."""

    grid_f: jax.Array  # (Gf,) grid of alpha_f
    grid_e: jax.Array  # (Ge,) grid of alpha_e
    prior_f: jax.Array  # (Gf,)
    prior_e: jax.Array  # (Ge,)
    t_wrong: jax.Array  # (Ge, Ge) T[y, y'] after a wrong action (mass moves up)
    t_correct: jax.Array  # (Ge, Ge) after a correct action (mass moves down)
    lead_weight: float  # a: weight of an assignment to the robot among leading actions
    eps: float  # floor of every likelihood
    empty_lead: float  # likelihood factor of an assignment seen with an empty history
    empty_informative: bool = True  # False: an empty history gives a flat likelihood to every action
    forgetting: float = 1.0  # exponent applied to the belief before each update (1: none)


class Belief(NamedTuple):
    """One human's beliefs and observation histories (oldest first, 0 = empty slot)."""

    b_f: jax.Array  # (Gf,)
    b_e: jax.Array  # (Ge,)
    hist_f: jax.Array  # (k,) int32 follow classes F_*
    hist_e: jax.Array  # (k,) int32 error classes E_*


# ---------------------------------------------------------------------------
# Host side


def unit_grid(size: int) -> np.ndarray:
    """``size`` evenly spaced points from 0 to 1 (float64)."""
    if size < 2:
        raise ValueError(f"a belief grid needs at least 2 points, got {size}")
    return np.linspace(0.0, 1.0, size)


def binomial_prior(size: int, p: float) -> np.ndarray:
    """Binomial(size - 1, p) pmf over the grid indices (float64)."""
    return stats.binom.pmf(np.arange(size), size - 1, p)


def transition_matrix(grid, scale, shape, loc_cap, normalise) -> np.ndarray:
    """The kernel T[y, y'] applied after a wrong action, as float64 numpy.

    Row ``i`` is the skew-normal SN(loc = min(loc_cap, g_u(grid[i])), scale,
    shape) integrated over the cells [grid[j], grid[j+1]); the top cell
    extends one grid span above the top point, so that it catches the upper
    tail. g_u is the next grid point above, and one step above the top for
    the top point. Mass below the first point is lost unless ``normalise``
    rescales each row to sum to 1.
    """
    grid = np.asarray(grid, dtype=np.float64)
    if grid.ndim != 1 or grid.size < 2:
        raise ValueError("the grid must be a 1-d array of at least 2 points")
    step = grid[1] - grid[0]
    span = grid[-1] - grid[0]
    upper = np.append(grid[1:], grid[-1] + step)  # g_u(y) for every grid point
    loc = np.minimum(loc_cap, upper)
    edges = np.append(grid, grid[-1] + span)
    cdf = stats.skewnorm.cdf(edges[None, :], shape, loc=loc[:, None], scale=scale)
    t = np.diff(cdf, axis=1)
    if normalise:
        t = t / t.sum(axis=1, keepdims=True)
    return t


def make_params(cfg) -> EstimatorParams:
    """Build the estimator's arrays from an ``EstimatorConfig`` (or anything with its fields)."""
    grid_f = unit_grid(cfg.grid_f)
    grid_e = unit_grid(cfg.grid_e)
    t_wrong = transition_matrix(
        grid_e, cfg.sn_scale, cfg.sn_shape, cfg.sn_loc_cap, cfg.normalise_transition
    )
    as_jax = lambda x: jnp.asarray(x, dtype=DTYPE)  # noqa: E731
    return EstimatorParams(
        grid_f=as_jax(grid_f),
        grid_e=as_jax(grid_e),
        prior_f=as_jax(binomial_prior(cfg.grid_f, cfg.prior_f)),
        prior_e=as_jax(binomial_prior(cfg.grid_e, cfg.prior_e)),
        t_wrong=as_jax(t_wrong),
        t_correct=as_jax(t_wrong[::-1, ::-1].copy()),
        lead_weight=float(cfg.lead_weight),
        eps=float(cfg.eps),
        empty_lead=float(cfg.empty_lead),
        empty_informative=bool(cfg.empty_assign_informative),
        forgetting=float(cfg.forgetting),
    )


# ---------------------------------------------------------------------------
# What the robot learns from (shared by the engine and the replay of real sessions)


def follow_class(follows, assigns, wrong_assign=False, wrong_assign_class=F_ASSIGN):
    """The following class of one human action (numpy or JAX; booleans in).

    ``follows``: it did a subtask the robot assigned (F2). ``assigns``: it
    assigned one to the robot (F1, or ``wrong_assign_class`` when the named
    color was wrong). Anything else it did is F3.
    """
    xp = jnp if any(isinstance(x, jax.Array) for x in (follows, assigns, wrong_assign)) else np
    a_cls = xp.where(wrong_assign, wrong_assign_class, F_ASSIGN)
    return xp.where(follows, F_FOLLOW, xp.where(assigns, a_cls, F_OTHER))


def follow_observed(cls, pending_before):
    """Whether an action of class ``cls`` is a following observation (the paper's belief updates, §IV-B).

    An action counts while assignments were pending before it (robot to
    human, or human to robot); an assignment to the robot is itself pending,
    so it counts even when nothing was pending before it, the episode's first
    action included. Real-choice filtering is the caller's.
    """
    xp = jnp if any(isinstance(x, jax.Array) for x in (cls, pending_before)) else np
    return xp.asarray((cls == F_ASSIGN) | ((cls != 0) & pending_before))


# ---------------------------------------------------------------------------
# Jitted core (one human)


def init_belief(params: EstimatorParams, window: int) -> Belief:
    """The priors with empty histories of length ``window``."""
    empty = jnp.zeros((window,), dtype=jnp.int32)
    return Belief(
        b_f=jnp.asarray(params.prior_f, dtype=DTYPE),
        b_e=jnp.asarray(params.prior_e, dtype=DTYPE),
        hist_f=empty,
        hist_e=empty,
    )


def init_belief_batch(params: EstimatorParams, window: int, n: int) -> Belief:
    """``n`` copies of ``init_belief`` stacked along a leading axis."""
    one = init_belief(params, window)
    return jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (n,) + x.shape), one)


def _count(hist: jax.Array, code: int) -> jax.Array:
    return jnp.sum(hist == code).astype(DTYPE)


def _push(hist: jax.Array, code: jax.Array) -> jax.Array:
    """Append ``code`` as the newest entry and drop the oldest."""
    if hist.shape[0] == 0:  # static: a zero-length window remembers nothing
        return hist
    return jnp.concatenate([hist[1:], jnp.asarray(code, dtype=hist.dtype)[None]])


def _normalise(unnorm: jax.Array, fallback: jax.Array) -> jax.Array:
    """``unnorm / sum``; keeps ``fallback`` if the sum is not positive and finite."""
    total = jnp.sum(unnorm)
    ok = jnp.isfinite(total) & (total > 0)
    return jnp.where(ok, unnorm / jnp.where(ok, total, 1), fallback)


def _forget(b: jax.Array, forgetting) -> jax.Array:
    """Exponential forgetting: ``b ** forgetting``, renormalised; ``b`` itself, exactly, at 1.

    Raising the belief to a power below 1 before the likelihood flattens what earlier
    observations taught it, so a belief follows a human whose behaviour changes.
    """
    return jnp.where(forgetting == 1.0, b, _normalise(b ** forgetting, b))


def _select(active: jax.Array, new: Belief, old: Belief) -> Belief:
    return jax.tree_util.tree_map(lambda n, o: jnp.where(active, n, o), new, old)


def follow_likelihood(params: EstimatorParams, hist_f: jax.Array, obs: jax.Array) -> jax.Array:
    """pi(obs | y) on the alpha_f grid, from the history before ``obs``."""
    y = params.grid_f
    f1 = _count(hist_f, F_ASSIGN)
    f2 = _count(hist_f, F_FOLLOW)
    f3 = _count(hist_f, F_OTHER)
    lead = f3 + params.lead_weight * f1
    d = f2 + lead
    empty = d == 0
    safe_d = jnp.where(empty, 1, d)
    pi_follow = jnp.maximum(params.eps, y * f2 / safe_d)
    pi_lead = jnp.maximum(params.eps, (1 - y) * lead / safe_d)
    pi = jnp.where(obs == F_FOLLOW, pi_follow, pi_lead)
    # With nothing remembered only an assignment to the robot is informative (if at all).
    pi_empty = jnp.where(
        (obs == F_ASSIGN) & params.empty_informative,
        jnp.maximum(params.eps, (1 - y) * params.empty_lead),
        jnp.ones_like(y),
    )
    return jnp.where(empty, pi_empty, pi)


def error_likelihood(params: EstimatorParams, hist_e: jax.Array, wrong: jax.Array) -> jax.Array:
    """pi(wrong or correct | y) on the alpha_e grid, from the history before this action."""
    y = params.grid_e
    m1 = _count(hist_e, E_WRONG)
    m2 = _count(hist_e, E_CORRECT)
    n = m1 + m2
    empty = n == 0
    safe_n = jnp.where(empty, 1, n)
    pi = jnp.where(
        wrong,
        jnp.maximum(params.eps, y * m1 / safe_n),
        jnp.maximum(params.eps, (1 - y) * m2 / safe_n),
    )
    return jnp.where(empty, jnp.ones_like(y), pi)


def update_follow(params: EstimatorParams, belief: Belief, obs, active) -> Belief:
    """Bayes update of alpha_f on a following observation (identity transition).

    ``obs`` is F_ASSIGN, F_FOLLOW or F_OTHER; any other code (e.g. 0, empty)
    is treated as no observation, as is ``active = False``.
    """
    obs = jnp.asarray(obs, dtype=jnp.int32)
    valid = (obs == F_ASSIGN) | (obs == F_FOLLOW) | (obs == F_OTHER)
    pi = follow_likelihood(params, belief.hist_f, obs)
    prior = _forget(belief.b_f, params.forgetting)
    new = belief._replace(
        b_f=_normalise(pi * prior, prior),
        hist_f=_push(belief.hist_f, obs),
    )
    return _select(jnp.asarray(active, dtype=bool) & valid, new, belief)


def update_error(params: EstimatorParams, belief: Belief, wrong, active) -> Belief:
    """Bayes update of alpha_e on a placement or assignment judged wrong or correct.

    The likelihood reweights the belief, then the skew-normal kernel shifts it
    up a step after a wrong action and down a step after a correct one.
    """
    wrong = jnp.asarray(wrong, dtype=bool)
    weighted = error_likelihood(params, belief.hist_e, wrong) * _forget(belief.b_e, params.forgetting)
    # Both products, then a select: under vmap a select of the matrices would
    # materialise one (Ge, Ge) kernel per human.
    moved = jnp.where(wrong, weighted @ params.t_wrong, weighted @ params.t_correct)
    code = jnp.where(wrong, E_WRONG, E_CORRECT)
    new = belief._replace(
        b_e=_normalise(moved, belief.b_e),
        hist_e=_push(belief.hist_e, code),
    )
    return _select(jnp.asarray(active, dtype=bool), new, belief)


def means(params: EstimatorParams, belief: Belief) -> tuple[jax.Array, jax.Array]:
    """(p_f, p_e): the posterior means E[alpha_f] and E[alpha_e] the planner uses.

    Also works on a batch of beliefs (leading axis), giving (n,) arrays.
    """
    return belief.b_f @ params.grid_f, belief.b_e @ params.grid_e


def host_means(params: EstimatorParams, b_f, b_e, dtype=np.float64) -> tuple[np.ndarray, np.ndarray]:
    """(p_f, p_e) of a batch of beliefs (n, G), on the host in numpy.

    float64 (the default) is what the planner uses: the means then do not
    depend on how the device vectorised the batch. The episode table's
    ``final_p_f`` / ``final_p_e`` have been float32 means (``dtype=np.float32``).
    Each row is reduced on its own (not a BLAS matrix-vector product, whose
    blocking makes a row's last bits depend on the rows beside it), so a mean
    does not depend on the batch either: a shard's episodes get the whole run's.
    """
    p_f = (np.asarray(b_f, dtype) * np.asarray(params.grid_f, dtype)).sum(axis=-1)
    p_e = (np.asarray(b_e, dtype) * np.asarray(params.grid_e, dtype)).sum(axis=-1)
    return p_f, p_e


# Batched conveniences: params shared, one belief / observation / flag per human.
update_follow_batch = jax.jit(jax.vmap(update_follow, in_axes=(None, 0, 0, 0)))
update_error_batch = jax.jit(jax.vmap(update_error, in_axes=(None, 0, 0, 0)))
