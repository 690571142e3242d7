"""Tests of the belief estimator (the paper's belief updates, §IV-B) against an independent numpy reference.

The reference below is written from the spec in plain float64 numpy, with its
own transition kernel built by quadrature of the skew-normal density, so that
it shares no code with ``hrcsim.model.estimator``.
"""

from __future__ import annotations

import collections
import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import integrate, stats

from hrcsim.model import estimator as est
from hrcsim.config import EstimatorConfig
from hrcsim.model.task import E_CORRECT, E_WRONG, F_ASSIGN, F_FOLLOW, F_OTHER

ATOL = 1e-6  # agreement of float32 JAX probabilities with the float64 reference
FOLLOW_CODES = (F_ASSIGN, F_FOLLOW, F_OTHER)

# The study robot's constants, written out as the spec gives them.
PAPER_CFG = EstimatorConfig(
    grid_f=11, grid_e=11, prior_f=0.7, prior_e=0.1, window=3, lead_weight=10.0, eps=1e-3,
    empty_lead=0.95, sn_scale=0.1, sn_shape=0.1, sn_loc_cap=1.1, normalise_transition=True,
)


def cfg_with(**kw) -> EstimatorConfig:
    return dataclasses.replace(PAPER_CFG, **kw)


# ---------------------------------------------------------------------------
# Numpy reference


@functools.lru_cache(maxsize=None)
def _raw_kernel(size, scale, shape, loc_cap):
    """T_wrong by adaptive quadrature of the skew-normal pdf over each grid cell."""
    w = np.linspace(0.0, 1.0, size)
    step = w[1] - w[0]
    t = np.zeros((size, size))
    for i in range(size):
        g_u = w[i + 1] if i + 1 < size else w[-1] + step
        loc = min(loc_cap, g_u)
        for j in range(size):
            hi = w[j + 1] if j + 1 < size else w[-1] + 1.0
            t[i, j] = integrate.quad(
                stats.skewnorm.pdf, w[j], hi, args=(shape, loc, scale), epsabs=1e-14, epsrel=1e-12
            )[0]
    t.setflags(write=False)
    return t


def ref_kernel(size, scale, shape, loc_cap, normalise):
    t = _raw_kernel(size, scale, shape, loc_cap)
    return t / t.sum(axis=1, keepdims=True) if normalise else t.copy()


class Reference:
    """One human's estimator, step by step, in float64."""

    def __init__(self, cfg):
        self.cfg = cfg
        self.yf = np.linspace(0.0, 1.0, cfg.grid_f)
        self.ye = np.linspace(0.0, 1.0, cfg.grid_e)
        self.b_f = stats.binom.pmf(np.arange(cfg.grid_f), cfg.grid_f - 1, cfg.prior_f)
        self.b_e = stats.binom.pmf(np.arange(cfg.grid_e), cfg.grid_e - 1, cfg.prior_e)
        self.hist_f = collections.deque(maxlen=cfg.window)
        self.hist_e = collections.deque(maxlen=cfg.window)
        self.t_wrong = ref_kernel(cfg.grid_e, cfg.sn_scale, cfg.sn_shape, cfg.sn_loc_cap,
                                  cfg.normalise_transition)
        self.t_correct = np.flip(self.t_wrong)

    def padded(self, hist):
        return [0] * (self.cfg.window - len(hist)) + list(hist)

    def forget(self, b):
        """Exponential forgetting: the belief raised to the power ``forgetting`` and renormalised."""
        g = self.cfg.forgetting
        return b if g == 1.0 else b ** g / np.sum(b ** g)

    def follow(self, obs):
        c, y = self.cfg, self.yf
        self.b_f = self.forget(self.b_f)
        f1, f2, f3 = (self.hist_f.count(k) for k in FOLLOW_CODES)
        d = f2 + f3 + c.lead_weight * f1
        if d == 0:
            pi = np.maximum(c.eps, (1 - y) * c.empty_lead) if obs == F_ASSIGN else np.ones_like(y)
        elif obs == F_FOLLOW:
            pi = np.maximum(c.eps, y * f2 / d)
        else:
            pi = np.maximum(c.eps, (1 - y) * (f3 + c.lead_weight * f1) / d)
        post = pi * self.b_f
        self.b_f = post / post.sum()
        self.hist_f.append(obs)

    def error(self, wrong):
        c, y = self.cfg, self.ye
        self.b_e = self.forget(self.b_e)
        m1, m2 = self.hist_e.count(E_WRONG), self.hist_e.count(E_CORRECT)
        if m1 + m2 == 0:
            pi = np.ones_like(y)
        elif wrong:
            pi = np.maximum(c.eps, y * m1 / (m1 + m2))
        else:
            pi = np.maximum(c.eps, (1 - y) * m2 / (m1 + m2))
        t = self.t_wrong if wrong else self.t_correct
        post = np.array([sum(t[i, j] * pi[i] * self.b_e[i] for i in range(len(y)))
                         for j in range(len(y))])
        self.b_e = post / post.sum()
        self.hist_e.append(E_WRONG if wrong else E_CORRECT)


# ---------------------------------------------------------------------------
# Helpers


def belief(params, b_f=None, b_e=None, hist_f=(), hist_e=(), window=3):
    """A single-human Belief with the given (oldest-first, left-padded) histories."""
    pad = lambda h: jnp.asarray([0] * (window - len(h)) + list(h), dtype=jnp.int32)  # noqa: E731
    return est.Belief(
        b_f=params.prior_f if b_f is None else jnp.asarray(b_f, jnp.float32),
        b_e=params.prior_e if b_e is None else jnp.asarray(b_e, jnp.float32),
        hist_f=pad(hist_f),
        hist_e=pad(hist_e),
    )


follow_jit = jax.jit(est.update_follow)
error_jit = jax.jit(est.update_error)


# ---------------------------------------------------------------------------
# (1) Random mixed sequences: JAX (jit + vmap) vs the reference at every step

RANDOM_CASES = [
    cfg_with(grid_f=6, grid_e=11),  # the study robot's grids
    cfg_with(grid_f=11, grid_e=11),
    cfg_with(grid_f=6, grid_e=11, normalise_transition=False),
    cfg_with(grid_f=2, grid_e=2, window=1),
    cfg_with(grid_f=21, grid_e=7, window=5, lead_weight=3.0, eps=1e-2, empty_lead=0.9,
             prior_f=0.4, prior_e=0.3, normalise_transition=False),
    cfg_with(grid_f=6, grid_e=11, window=0),
    cfg_with(grid_f=6, grid_e=11, window=20, forgetting=0.7),  # exponential forgetting, long memory
    cfg_with(grid_f=11, grid_e=11, window=5, forgetting=0.3, normalise_transition=False),
]


@pytest.mark.parametrize("cfg", RANDOM_CASES, ids=lambda c: f"f{c.grid_f}e{c.grid_e}k{c.window}"
                         f"{'n' if c.normalise_transition else 'u'}g{c.forgetting}")
@pytest.mark.slow
def test_random_sequences_match_reference(cfg):
    n, length = 48, 60
    rng = np.random.default_rng(1234 + cfg.grid_f * 31 + cfg.grid_e + cfg.window)
    params = est.make_params(cfg)
    jb = est.init_belief_batch(params, cfg.window, n)
    refs = [Reference(cfg) for _ in range(n)]
    # Per-sequence tendencies, drawn near 0 or 1 so that long streaks are common.
    p_kind = rng.beta(0.5, 0.5, n)
    p_wrong = rng.beta(0.5, 0.5, n)
    p_codes = rng.dirichlet([0.3, 0.3, 0.3], n)
    n_follow = n_error = 0
    for _ in range(length):
        is_follow = rng.random(n) < p_kind
        active = rng.random(n) < 0.85
        obs = np.array([rng.choice(FOLLOW_CODES, p=p) for p in p_codes], dtype=np.int32)
        wrong = rng.random(n) < p_wrong
        do_f, do_e = jnp.asarray(is_follow & active), jnp.asarray(~is_follow & active)
        jb = est.update_follow_batch(params, jb, jnp.asarray(obs), do_f)
        jb = est.update_error_batch(params, jb, jnp.asarray(wrong), do_e)
        for i, r in enumerate(refs):
            if active[i] and is_follow[i]:
                r.follow(int(obs[i]))
                n_follow += 1
            elif active[i]:
                r.error(bool(wrong[i]))
                n_error += 1
        np.testing.assert_allclose(np.asarray(jb.b_f), [r.b_f for r in refs], rtol=0, atol=ATOL)
        np.testing.assert_allclose(np.asarray(jb.b_e), [r.b_e for r in refs], rtol=0, atol=ATOL)
        np.testing.assert_array_equal(np.asarray(jb.hist_f), [r.padded(r.hist_f) for r in refs])
        np.testing.assert_array_equal(np.asarray(jb.hist_e), [r.padded(r.hist_e) for r in refs])
        p_f, p_e = est.means(params, jb)
        np.testing.assert_allclose(p_f, [r.yf @ r.b_f for r in refs], rtol=0, atol=ATOL)
        np.testing.assert_allclose(p_e, [r.ye @ r.b_e for r in refs], rtol=0, atol=ATOL)
    assert n_follow > length and n_error > length  # both kinds were exercised


# ---------------------------------------------------------------------------
# Memory variants: the window k and exponential forgetting, on a step change


def _step_change(cfg, first, then, n_first=8, n_then=4):
    """(JAX, reference) follow beliefs after ``n_first`` observations ``first`` and then ``n_then`` of ``then``."""
    params = est.make_params(cfg)
    b, ref = est.init_belief(params, cfg.window), Reference(cfg)
    for obs in [first] * n_first + [then] * n_then:
        b = follow_jit(params, b, jnp.int32(obs), True)
        ref.follow(obs)
    np.testing.assert_allclose(np.asarray(b.b_f), ref.b_f, rtol=0, atol=ATOL)
    return float(est.means(params, b)[0]), float(ref.yf @ ref.b_f)


@pytest.mark.parametrize("window", [3, 20, 256])
def test_forgetting_moves_the_belief_further_after_a_step_change(window):
    # A follower who starts to lead: forgetting below 1 discounts the evidence of the early follows,
    # so the belief moves further towards leading than the paper's update after the same observations.
    kept, _ = _step_change(cfg_with(window=window), F_FOLLOW, F_OTHER)
    forgot, ref = _step_change(cfg_with(window=window, forgetting=0.6), F_FOLLOW, F_OTHER)
    assert forgot == pytest.approx(ref, abs=ATOL)
    assert forgot < kept - 0.01
    # And the other way: a leader who starts to follow.
    kept, _ = _step_change(cfg_with(window=window), F_OTHER, F_FOLLOW)
    forgot, _ = _step_change(cfg_with(window=window, forgetting=0.6), F_OTHER, F_FOLLOW)
    assert forgot > kept + 0.01


def test_forgetting_keeps_the_error_belief_nearer_the_middle_on_a_long_streak():
    cfg, cfg_g = cfg_with(grid_f=6, grid_e=11), cfg_with(grid_f=6, grid_e=11, forgetting=0.5)
    params, params_g = est.make_params(cfg), est.make_params(cfg_g)
    b, b_g, ref_g = est.init_belief(params, 3), est.init_belief(params_g, 3), Reference(cfg_g)
    for _ in range(12):
        b, b_g = error_jit(params, b, False, True), error_jit(params_g, b_g, False, True)
        ref_g.error(False)
    np.testing.assert_allclose(np.asarray(b_g.b_e), ref_g.b_e, rtol=0, atol=ATOL)
    assert float(np.asarray(b_g.b_e).max()) < float(np.asarray(b.b_e).max())  # less concentrated


def test_a_longer_memory_moves_the_belief_less_after_a_step_change():
    short, _ = _step_change(cfg_with(window=3), F_FOLLOW, F_OTHER)
    long_, _ = _step_change(cfg_with(window=20), F_FOLLOW, F_OTHER)
    assert long_ > short  # the 8 follows still count in the long memory


# ---------------------------------------------------------------------------
# (2) Hand-computed cases


def test_priors_are_the_study_binomials():
    params = est.make_params(cfg_with(grid_f=6, grid_e=11))
    np.testing.assert_allclose(
        params.prior_f, [0.00243, 0.02835, 0.1323, 0.3087, 0.36015, 0.16807], atol=1e-7)
    np.testing.assert_allclose(params.grid_f, [0, 0.2, 0.4, 0.6, 0.8, 1.0], atol=1e-7)
    p_f, p_e = est.means(params, est.init_belief(params, 3))
    assert p_f == pytest.approx(0.7, abs=1e-6) and p_e == pytest.approx(0.1, abs=1e-6)


@pytest.mark.parametrize("grid_f", [6, 11])
def test_first_assignment_with_empty_history(grid_f):
    params = est.make_params(cfg_with(grid_f=grid_f))
    y = np.linspace(0, 1, grid_f)
    prior = stats.binom.pmf(np.arange(grid_f), grid_f - 1, 0.7)
    expected = prior * np.maximum(1e-3, (1 - y) * 0.95)
    expected /= expected.sum()
    out = follow_jit(params, est.init_belief(params, 3), F_ASSIGN, True)
    np.testing.assert_allclose(out.b_f, expected, atol=ATOL)
    np.testing.assert_array_equal(out.hist_f, [0, 0, F_ASSIGN])
    assert est.means(params, out)[0] < 0.7 - 0.05  # an assignment to the robot reads as leading
    np.testing.assert_array_equal(out.b_e, params.prior_e)  # the other belief is untouched


@pytest.mark.parametrize("obs", [F_FOLLOW, F_OTHER])
def test_other_observations_with_empty_history_only_fill_history(obs):
    params = est.make_params(PAPER_CFG)
    out = follow_jit(params, est.init_belief(params, 3), obs, True)
    np.testing.assert_allclose(out.b_f, params.prior_f, atol=1e-7)
    np.testing.assert_array_equal(out.hist_f, [0, 0, obs])


def test_follow_likelihoods_by_hand():
    params = est.make_params(PAPER_CFG)
    y = np.linspace(0, 1, 11)
    prior = np.asarray(params.prior_f, dtype=np.float64)
    cases = [
        # (history, observation, likelihood over y); D = f2 + f3 + 10 f1
        ((F_ASSIGN,), F_OTHER, np.maximum(1e-3, (1 - y) * 10 / 10)),
        ((F_FOLLOW, F_OTHER, F_ASSIGN), F_FOLLOW, np.maximum(1e-3, y * 1 / 12)),
        ((F_FOLLOW, F_OTHER, F_ASSIGN), F_ASSIGN, np.maximum(1e-3, (1 - y) * 11 / 12)),
        ((F_FOLLOW, F_FOLLOW, F_OTHER), F_OTHER, np.maximum(1e-3, (1 - y) * 1 / 3)),
    ]
    for hist, obs, lik in cases:
        out = follow_jit(params, belief(params, hist_f=hist), obs, True)
        expected = prior * lik / (prior * lik).sum()
        np.testing.assert_allclose(out.b_f, expected, atol=ATOL, err_msg=str((hist, obs)))
        assert int(out.hist_f[-1]) == obs


@pytest.mark.parametrize("hist, obs", [
    ((F_FOLLOW,) * 3, F_OTHER),
    ((F_FOLLOW,) * 3, F_ASSIGN),
    ((F_ASSIGN,) * 3, F_FOLLOW),
    ((F_OTHER,) * 3, F_FOLLOW),
    ((F_ASSIGN, F_OTHER, F_ASSIGN), F_FOLLOW),
])
def test_single_follow_action_against_a_streak_moves_nothing(hist, obs):
    params = est.make_params(PAPER_CFG)
    b = np.random.default_rng(7).dirichlet(np.ones(11))
    lik = est.follow_likelihood(params, belief(params, hist_f=hist).hist_f, obs)
    np.testing.assert_allclose(lik, PAPER_CFG.eps, rtol=1e-6)  # every likelihood at the floor
    out = follow_jit(params, belief(params, b_f=b, hist_f=hist), obs, True)
    np.testing.assert_allclose(out.b_f, b, atol=ATOL)
    np.testing.assert_array_equal(out.hist_f, list(hist[1:]) + [obs])


@pytest.mark.parametrize("hist, wrong", [((E_CORRECT,) * 3, True), ((E_WRONG,) * 3, False)])
def test_single_error_action_against_a_streak_only_transitions(hist, wrong):
    """The likelihood is flat at eps, so the update is the kernel alone, as with no history."""
    params = est.make_params(PAPER_CFG)
    lik = est.error_likelihood(params, belief(params, hist_e=hist).hist_e, wrong)
    np.testing.assert_allclose(lik, PAPER_CFG.eps, rtol=1e-6)
    against = error_jit(params, belief(params, hist_e=hist), wrong, True)
    fresh = error_jit(params, belief(params), wrong, True)
    np.testing.assert_allclose(against.b_e, fresh.b_e, atol=ATOL)


def test_one_wrong_action_on_the_prior_moves_p_e_up():
    params = est.make_params(PAPER_CFG)
    prior = stats.binom.pmf(np.arange(11), 10, 0.1)
    t = ref_kernel(11, 0.1, 0.1, 1.1, True)
    expected = prior @ t / (prior @ t).sum()  # flat likelihood: kernel only
    b0 = est.init_belief(params, 3)
    np.testing.assert_array_equal(est.error_likelihood(params, b0.hist_e, True), 1.0)
    p_e0 = float(est.means(params, b0)[1])
    up = error_jit(params, b0, True, True)
    down = error_jit(params, b0, False, True)
    np.testing.assert_allclose(up.b_e, expected, atol=ATOL)
    assert float(est.means(params, up)[1]) > p_e0 + 0.02
    assert float(est.means(params, down)[1]) < p_e0
    np.testing.assert_array_equal(up.hist_e, [0, 0, E_WRONG])
    np.testing.assert_array_equal(down.hist_e, [0, 0, E_CORRECT])
    np.testing.assert_array_equal(up.b_f, params.prior_f)


def test_error_likelihood_with_mixed_history_by_hand():
    params = est.make_params(PAPER_CFG)
    y = np.linspace(0, 1, 11)
    b = np.random.default_rng(3).dirichlet(np.ones(11))
    t = ref_kernel(11, 0.1, 0.1, 1.1, True)
    for wrong, lik in [(True, np.maximum(1e-3, y / 3)), (False, np.maximum(1e-3, (1 - y) * 2 / 3))]:
        tt = t if wrong else t[::-1, ::-1]
        expected = (lik * b) @ tt
        expected /= expected.sum()
        out = error_jit(params, belief(params, b_e=b, hist_e=(E_WRONG, E_CORRECT, E_CORRECT)),
                        wrong, True)
        np.testing.assert_allclose(out.b_e, expected, atol=ATOL)


def test_inactive_and_invalid_observations_change_nothing():
    params = est.make_params(PAPER_CFG)
    b = belief(params, hist_f=(F_FOLLOW, F_ASSIGN), hist_e=(E_WRONG,))
    for out in (follow_jit(params, b, F_ASSIGN, False), follow_jit(params, b, 0, True),
                error_jit(params, b, True, False)):
        for got, want in zip(out, b):
            np.testing.assert_array_equal(got, want)
    # In a batch only the active rows move.
    batch = est.init_belief_batch(params, 3, 4)
    active = jnp.asarray([True, False, True, False])
    out = est.update_follow_batch(params, batch, jnp.full(4, F_ASSIGN), active)
    out = est.update_error_batch(params, out, jnp.ones(4, bool), active)
    moved = np.any(np.asarray(out.b_f) != np.asarray(batch.b_f), axis=1)
    moved_e = np.any(np.asarray(out.b_e) != np.asarray(batch.b_e), axis=1)
    np.testing.assert_array_equal(moved, active)
    np.testing.assert_array_equal(moved_e, active)


def test_batched_updates_compile_once():
    traces = []

    def counted(params, b, obs, active):
        traces.append(1)
        return est.update_follow(params, b, obs, active)

    fn = jax.jit(jax.vmap(counted, in_axes=(None, 0, 0, 0)))
    batch = est.init_belief_batch(est.make_params(PAPER_CFG), 3, 8)
    for eps, obs in [(1e-3, F_ASSIGN), (1e-2, F_FOLLOW), (0.05, F_OTHER)]:
        params = est.make_params(cfg_with(eps=eps))  # same shapes, new values
        batch = fn(params, batch, jnp.full(8, obs), jnp.ones(8, bool))
    assert len(traces) == 1


# ---------------------------------------------------------------------------
# (3) The transition kernel


@pytest.mark.parametrize("size", [2, 6, 11, 21])
@pytest.mark.parametrize("normalise", [True, False])
def test_kernel_matches_quadrature(size, normalise):
    cfg = cfg_with(grid_e=size, normalise_transition=normalise)
    ref = ref_kernel(size, cfg.sn_scale, cfg.sn_shape, cfg.sn_loc_cap, normalise)
    host = est.transition_matrix(np.linspace(0, 1, size), cfg.sn_scale, cfg.sn_shape,
                                 cfg.sn_loc_cap, normalise)
    np.testing.assert_allclose(host, ref, rtol=0, atol=1e-10)
    params = est.make_params(cfg)
    np.testing.assert_allclose(params.t_wrong, ref, rtol=0, atol=1e-7)
    np.testing.assert_allclose(params.t_correct, ref[::-1, ::-1], rtol=0, atol=1e-7)
    if normalise:
        np.testing.assert_allclose(host.sum(axis=1), 1.0, atol=1e-12)


@pytest.mark.parametrize("size", [6, 11])
def test_kernel_shifts_mass_up_after_wrong_and_down_after_correct(size):
    params = est.make_params(cfg_with(grid_e=size))
    y = np.asarray(params.grid_e, dtype=np.float64)
    t_wrong = np.asarray(params.t_wrong, dtype=np.float64)
    t_correct = np.asarray(params.t_correct, dtype=np.float64)
    interior = slice(0, size - 1)  # the top point cannot move further up
    assert np.all((t_wrong @ y)[interior] > y[interior])
    assert np.all((t_correct @ y)[1:] < y[1:])


def test_unnormalised_kernel_loses_the_mass_outside_the_grid():
    cfg = PAPER_CFG
    grid = np.linspace(0, 1, 11)
    raw = est.transition_matrix(grid, cfg.sn_scale, cfg.sn_shape, cfg.sn_loc_cap, False)
    norm = est.transition_matrix(grid, cfg.sn_scale, cfg.sn_shape, cfg.sn_loc_cap, True)
    loss = 1 - raw.sum(axis=1)
    step = grid[1] - grid[0]
    # Row 0 is centred one step above 0: it loses exactly the tail below 0.
    below0 = stats.skewnorm.cdf(0.0, cfg.sn_shape, loc=step, scale=cfg.sn_scale)
    assert loss[0] == pytest.approx(below0, abs=1e-9)
    assert loss[0] > 0.1
    assert np.all(np.diff(loss) <= 1e-15) and loss[-1] < 1e-9  # higher rows lose less
    np.testing.assert_allclose(norm, raw / raw.sum(axis=1, keepdims=True), atol=1e-15)
    # The option changes the posterior: row 0 is down-weighted, so p_e ends higher.
    p_norm = est.make_params(cfg)
    p_raw = est.make_params(cfg_with(normalise_transition=False))
    b_norm = error_jit(p_norm, est.init_belief(p_norm, 3), True, True)
    b_raw = error_jit(p_raw, est.init_belief(p_raw, 3), True, True)
    assert np.max(np.abs(np.asarray(b_norm.b_e) - np.asarray(b_raw.b_e))) > 1e-3
    assert float(est.means(p_raw, b_raw)[1]) > float(est.means(p_norm, b_norm)[1])


def test_grids_below_two_points_are_rejected():
    with pytest.raises(ValueError):
        est.make_params(cfg_with(grid_e=1))
    with pytest.raises(ValueError):
        est.transition_matrix(np.array([0.0]), 0.1, 0.1, 1.1, True)


# ---------------------------------------------------------------------------
# (4) Numerics over many long sequences

# Sequence kinds of the stress test.
MIXED, ALL_FOLLOW, ALL_ASSIGN, ALL_OTHER, ALL_WRONG, ALL_CORRECT, ALT_FOLLOW, ALT_ERROR, \
    RANDOM_FOLLOW, RANDOM_ERROR = range(10)
N_KINDS = 10


def _stress(params, window, n, length, key):
    """Run ``n`` sequences of ``length`` steps; return the worst normaliser error and more."""
    kinds = jnp.arange(n) % N_KINDS

    def step(carry, t):
        b, worst, finite, nonneg = carry
        k_kind, k_obs, k_wrong, k_act = jax.random.split(jax.random.fold_in(key, t), 4)
        coin = jax.random.bernoulli(k_kind, 0.5, (n,))
        rand_obs = jax.random.randint(k_obs, (n,), F_ASSIGN, F_OTHER + 1)
        rand_wrong = jax.random.bernoulli(k_wrong, 0.5, (n,))
        act = jax.random.bernoulli(k_act, 0.9, (n,))
        even = t % 2 == 0
        is_follow = jnp.select(
            [kinds == MIXED, kinds <= ALL_OTHER, kinds <= ALL_CORRECT, kinds == ALT_FOLLOW,
             kinds == ALT_ERROR, kinds == RANDOM_FOLLOW],
            [coin, True, False, True, False, True], False)
        obs = jnp.select(
            [kinds == ALL_FOLLOW, kinds == ALL_ASSIGN, kinds == ALL_OTHER, kinds == ALT_FOLLOW],
            [F_FOLLOW, F_ASSIGN, F_OTHER, jnp.where(even, F_FOLLOW, F_ASSIGN)], rand_obs)
        wrong = jnp.select([kinds == ALL_WRONG, kinds == ALL_CORRECT, kinds == ALT_ERROR],
                           [True, False, even], rand_wrong)
        streak = (kinds != MIXED) & (kinds != RANDOM_FOLLOW) & (kinds != RANDOM_ERROR)
        act = act | streak  # streaks are never interrupted
        upd_f = jax.vmap(est.update_follow, in_axes=(None, 0, 0, 0))
        upd_e = jax.vmap(est.update_error, in_axes=(None, 0, 0, 0))
        b = upd_f(params, b, obs, act & is_follow)
        b = upd_e(params, b, wrong, act & ~is_follow)
        dev = jnp.maximum(jnp.max(jnp.abs(b.b_f.sum(-1) - 1)), jnp.max(jnp.abs(b.b_e.sum(-1) - 1)))
        fin = jnp.all(jnp.isfinite(b.b_f)) & jnp.all(jnp.isfinite(b.b_e))
        nn = jnp.all(b.b_f >= 0) & jnp.all(b.b_e >= 0)
        return (b, jnp.maximum(worst, dev), finite & fin, nonneg & nn), None

    init = (est.init_belief_batch(params, window, n), jnp.float32(0), jnp.bool_(True),
            jnp.bool_(True))
    (b, worst, finite, nonneg), _ = jax.lax.scan(step, init, jnp.arange(length))
    p_f, p_e = est.means(params, b)
    return b, worst, finite, nonneg, p_f, p_e, kinds


@pytest.mark.parametrize("cfg", [cfg_with(grid_f=6, grid_e=11),
                                 cfg_with(grid_f=11, grid_e=11, normalise_transition=False)],
                         ids=["f6e11n", "f11e11u"])
@pytest.mark.slow
def test_many_long_sequences_stay_finite_and_normalised(cfg):
    n, length = 100_000, 200
    params = est.make_params(cfg)
    run = jax.jit(_stress, static_argnums=(1, 2, 3))
    b, worst, finite, nonneg, p_f, p_e, kinds = run(params, cfg.window, n, length,
                                                    jax.random.PRNGKey(2024))
    assert bool(finite) and bool(nonneg)
    assert float(worst) < 1e-5
    hist = np.asarray(b.hist_f), np.asarray(b.hist_e)
    assert np.all(np.isin(hist[0], (0,) + FOLLOW_CODES))
    assert np.all(np.isin(hist[1], (0, E_WRONG, E_CORRECT)))
    # Streaks drive the means to the matching end of the grid.
    p_f, p_e, kinds = np.asarray(p_f), np.asarray(p_e), np.asarray(kinds)
    assert np.all(p_f[kinds == ALL_FOLLOW] > 0.9)
    assert np.all(p_f[kinds == ALL_ASSIGN] < 0.1)
    assert np.all(p_f[kinds == ALL_OTHER] < 0.1)
    assert np.all(p_e[kinds == ALL_WRONG] > 0.9)
    assert np.all(p_e[kinds == ALL_CORRECT] < 0.1)
    # Streak sequences are deterministic, so they all end identical.
    for k in (ALL_FOLLOW, ALL_WRONG, ALT_ERROR):
        rows = np.asarray(b.b_e if k == ALT_ERROR or k == ALL_WRONG else b.b_f)[kinds == k]
        np.testing.assert_array_equal(rows, np.broadcast_to(rows[0], rows.shape))


# ---------------------------------------------------------------------------
# What counts as a following observation: one rule for the engine and the replay (the paper's belief updates, §IV-B).


def _engine_observations(seq):
    """(class, observed) of each crafted (spot states, action) through the engine's rule."""
    import jax.numpy as jnp

    from conftest import compose_cfg
    from hrcsim.run import population, simulate
    from hrcsim.model import task as T

    cfg = compose_cfg("dynamics=event", "solver.processes=1")
    _, eng, pool = simulate.build(cfg)
    pool.close()
    table = population.episodes([population.cell_from_config(cfg.human, cfg.planner)], 1)
    ep_one = population.params(table, np.arange(1), 0)
    s0 = eng.init(ep_one._replace(dyn=jnp.zeros((1, 1), jnp.float32)))
    out = []
    for states, act in seq:
        s = jax.tree_util.tree_map(lambda x: x[0], s0)
        st = np.full(T.N_SPOTS, T.INITIAL, np.int32)
        for spot, code in states.items():
            st[spot] = code
        s = s._replace(spot_state=jnp.asarray(st))
        cls, seen = eng.follow_observation(s, jnp.int32(act), jnp.bool_(False), jnp.bool_(True), jnp.bool_(True))
        out.append(int(cls) if bool(seen) else 0)
    return out


def _replay_observations(rules):
    """The same crafted sequence as a logged session, through the replay's rule."""
    from hrcsim.userstudy import replay as R

    # Robot decisions (estimate rows) at 0, 10, 20, 30, 40 s; human events between them.
    est_t = np.array([0.0, 10.0, 20.0, 30.0, 40.0])
    human = [(1.0, R.H_ASSIGN), (11.0, R.H_SELF), (31.0, R.H_FOLLOW), (35.0, R.H_SELF)]
    robot = [(12.0, R.R_DO_ASSIGNED), (21.0, R.R_ASSIGN_HUMAN)]
    s = R.Session(
        id=0, task=1, pattern="B", first_commit_date="2023-07-01", interview_code="",
        est_t=est_t, est_t_norm=est_t / 40, est_p_f=np.zeros(5), est_p_e=np.zeros(5),
        est_repeat=np.zeros(5, int),
        human_t=np.array([t for t, _ in human]), human_type=[k for _, k in human],
        human_dist=np.full(len(human), 7.0),
        robot_t=np.array([t for t, _ in robot]), robot_end=np.array([t + 5 for t, _ in robot]),
        robot_type=[k for _, k in robot], robot_color=["green"] * len(robot),
        belief_t=np.zeros(0), belief_prob=np.zeros((0, 6)),
    )
    return [c for step in R.build_steps(s, rules) for c in step.follow]


@pytest.mark.parametrize("apply_at", ["robot_step", "event_time"])
def test_engine_and_replay_learn_from_the_same_actions(apply_at):
    """First action an assignment to the robot with nothing pending (counted: it is itself pending);
    an own move while only the human's own assignment to the robot is pending (counted, leading);
    a follow (counted); an own move with nothing pending (not counted)."""
    import dataclasses

    from hrcsim.userstudy import replay as R
    from hrcsim.model import task as T

    seq = [
        ({}, T.H_ASSIGN),
        ({0: T.ASSIGNED_ROBOT_CORRECT}, T.H_DO),
        ({5: T.ASSIGNED_HUMAN}, T.H_DO_ASSIGNED),
        ({}, T.H_DO),
    ]
    engine_codes = [c for c in _engine_observations(seq) if c]
    replay_codes = _replay_observations(dataclasses.replace(R.DEFAULT_RULES, apply_at=apply_at))
    assert engine_codes == [T.F_ASSIGN, T.F_OTHER, T.F_FOLLOW]
    assert replay_codes == engine_codes
    # The same observations give the same belief in both.
    params = est.make_params(EstimatorConfig())
    b = est.init_belief(params, 3)
    for c in engine_codes:
        b = est.update_follow(params, b, c, True)
    assert float(est.means(params, b)[0]) < float(est.means(params, est.init_belief(params, 3))[0])


def test_follow_observed_rule():
    got = {(c, p): bool(est.follow_observed(c, p)) for c in (0, F_ASSIGN, F_FOLLOW, F_OTHER) for p in (False, True)}
    assert got[(F_ASSIGN, False)] and got[(F_ASSIGN, True)]
    assert not got[(F_OTHER, False)] and got[(F_OTHER, True)]
    assert not got[(0, True)] and not got[(0, False)]
    # A wrong-color assignment coded as "other" (the 2022 code) counts only while something is pending.
    cls = est.follow_class(False, True, True, F_OTHER)
    assert cls == F_OTHER and not est.follow_observed(cls, False)
    assert est.follow_class(False, True, True, F_ASSIGN) == F_ASSIGN
