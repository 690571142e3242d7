"""hrcsim.stats: intervals, the tests of two samples, Hedges' g, Holm, the 15-run interval."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats as sps

from hrcsim import stats

# --- intervals of the mean ---------------------------------------------------------------------


def test_mean_ci_covers_a_known_mean_95_percent_of_the_time():
    rng = np.random.default_rng(0)
    mu, reps = 3.0, 4000
    hits = 0
    for _ in range(reps):
        _, lo, hi, n = stats.mean_ci(rng.normal(mu, 2.0, 10))
        hits += lo <= mu <= hi
    # binomial sd of the coverage is sqrt(0.95 * 0.05 / 4000) = 0.0034: 0.015 is over four of them
    assert hits / reps == pytest.approx(stats.CONFIDENCE, abs=0.015)


def test_mean_ci_is_scipys_t_interval():
    x = np.array([1.0, 4.0, 2.0, 8.0, 5.0, np.nan])
    m, lo, hi, n = stats.mean_ci(x)
    f = x[np.isfinite(x)]
    assert (m, n) == (f.mean(), 5)
    assert (lo, hi) == pytest.approx(sps.t.interval(stats.CONFIDENCE, 4, loc=f.mean(), scale=sps.sem(f)), rel=1e-12)


def test_mean_ci_of_too_few_values():
    assert stats.mean_ci([2.0, np.nan])[0] == 2.0 and np.isnan(stats.mean_ci([2.0])[1])
    assert stats.mean_ci([np.nan])[3] == 0 and np.isnan(stats.mean_ci([])[0])
    assert stats.fmt_ci([]) == "n/a" and stats.fmt_ci([2.0]) == "2.00 (n=1)"
    assert stats.fmt_ci([1.0, 3.0], 1) == "2.0 [{:.1f}, {:.1f}]".format(*stats.mean_ci([1.0, 3.0])[1:3])


def test_count_mean_ci_of_no_event_is_the_exact_poisson_bound():
    m, lo, hi, n = stats.count_mean_ci(np.zeros(8))
    assert (m, lo, n) == (0.0, 0.0, 8) and hi > 0
    # The bound is the total rate at which a zero total has probability (1 - CONFIDENCE) / 2.
    assert sps.poisson.pmf(0, n * hi) == pytest.approx((1 - stats.CONFIDENCE) / 2, rel=1e-9)


def test_count_mean_ci_clips_at_zero_and_keeps_the_t_upper_bound():
    x = np.array([0.0, 0.0, 0.0, 0.0, 5.0])
    m, lo, hi, n = stats.count_mean_ci(x)
    assert lo == 0.0 and stats.mean_ci(x)[1] < 0 and hi == stats.mean_ci(x)[2]
    y = np.array([3.0, 4.0, 5.0])
    assert stats.count_mean_ci(y) == stats.mean_ci(y)


def test_count_mean_ci_covers_a_rare_rate_where_the_t_interval_does_not():
    """Eight sessions of a rate of 0.1 errors: most samples have no error at all."""
    rng = np.random.default_rng(3)
    samples = rng.poisson(0.1, (2000, 8)).astype(float)
    cover = np.mean([lo <= 0.1 <= hi for _, lo, hi, _ in map(stats.count_mean_ci, samples)])
    cover_t = np.mean([lo <= 0.1 <= hi for _, lo, hi, _ in map(stats.mean_ci, samples)])
    assert cover >= 0.9 > 0.6 > cover_t


def test_mean_ci_columns_is_mean_ci_of_each_column():
    y = np.random.default_rng(1).poisson(4, (12, 3)).astype(float)
    m, lo, hi = stats.mean_ci_columns(y)
    for j in range(3):
        assert (m[j], lo[j], hi[j]) == pytest.approx(stats.mean_ci(y[:, j])[:3], rel=1e-14)
    m1, lo1, hi1 = stats.mean_ci_columns(y[:1])
    assert m1 == pytest.approx(y[0]) and lo1 is None and hi1 is None


def test_describe():
    d = stats.describe([1.0, 2.0, 6.0, np.nan])
    assert d == {"mean": 3.0, "sd": pytest.approx(np.std([1, 2, 6], ddof=1)), "median": 2.0, "n": 3}
    one = stats.describe([5.0])
    assert one["mean"] == 5.0 and np.isnan(one["sd"]) and one["n"] == 1
    assert np.isnan(stats.describe([])["median"])


# --- two samples -------------------------------------------------------------------------------


def test_hedges_g_value_and_sign():
    a, b = [1, 2, 3, 4], [2, 3, 4, 5]
    # pooled sd sqrt(5/3), difference -1, correction 1 - 3 / (4 * 8 - 9)
    assert stats.hedges_g(a, b) == pytest.approx(-1 / np.sqrt(5 / 3) * (1 - 3 / 23))
    assert stats.hedges_g(b, a) == -stats.hedges_g(a, b) > 0
    assert stats.hedges_g([1, 1], [1, 1]) == 0.0 and np.isnan(stats.hedges_g([1], [1, 2]))


def test_hedges_g_is_statsmodels_standardised_mean_difference():
    from statsmodels.stats.meta_analysis import effectsize_smd

    rng = np.random.default_rng(2)
    a, b = rng.normal(1.0, 2.0, 17), rng.normal(0.0, 1.0, 9)
    g, _ = effectsize_smd(a.mean(), a.std(ddof=1), len(a), b.mean(), b.std(ddof=1), len(b))
    assert stats.hedges_g(a, b) == pytest.approx(g, rel=1e-12)


def test_compare_is_scipys_tests():
    rng = np.random.default_rng(3)
    a, b = rng.poisson(5, 20).astype(float), rng.poisson(4, 20).astype(float)
    r = stats.compare(np.r_[a, np.nan], b, paired=(a, b))
    assert (r["n_a"], r["n_b"], r["diff"]) == (20, 20, pytest.approx(a.mean() - b.mean()))
    assert (r["F"], r["p_anova"]) == pytest.approx(tuple(sps.f_oneway(a, b)))
    assert (r["t"], r["p_welch"]) == pytest.approx(tuple(sps.ttest_ind(a, b, equal_var=False)))
    assert r["p_paired"] == pytest.approx(sps.ttest_rel(a, b).pvalue)
    # two samples: one-way ANOVA is the pooled t-test, F = t^2 with the same p
    pooled = sps.ttest_ind(a, b)
    assert r["F"] == pytest.approx(pooled.statistic ** 2) and r["p_anova"] == pytest.approx(pooled.pvalue)
    assert r["g"] == stats.hedges_g(a, b)


def test_compare_of_constant_and_short_samples():
    same = stats.compare([2.0, 2.0, 2.0], [2.0, 2.0])
    assert (same["F"], same["p_anova"], same["p_welch"]) == (0.0, 1.0, 1.0)
    apart = stats.compare([2.0, 2.0], [3.0, 3.0])
    assert apart["F"] == np.inf and apart["p_anova"] == 0.0 and apart["p_welch"] == 0.0
    short = stats.compare([1.0], [1.0, 2.0], paired=([1.0], [2.0]))
    assert all(np.isnan(short[k]) for k in ("F", "p_anova", "t", "p_welch", "g", "p_paired"))
    assert stats.compare([1.0, 2.0], [3.0, 4.0], paired=([1.0, 2.0], [1.0, 2.0]))["p_paired"] == 1.0


# --- Holm --------------------------------------------------------------------------------------


def test_holm_by_hand():
    # sorted 0.005, 0.01, 0.03, 0.04 times 4, 3, 2, 1: 0.02, 0.03, 0.06, 0.04 -> running max 0.02, 0.03, 0.06, 0.06
    assert stats.holm([0.01, 0.04, 0.03, 0.005]) == pytest.approx([0.03, 0.06, 0.06, 0.02])
    assert stats.holm([0.5, 0.6]) == pytest.approx([1.0, 1.0])  # capped at 1
    # NaN is no hypothesis: two p-values, so 2 * 0.01 and max(0.02, 0.04)
    adj = stats.holm([np.nan, 0.01, 0.04])
    assert np.isnan(adj[0]) and adj[1:] == pytest.approx([0.02, 0.04])
    assert np.isnan(stats.holm([np.nan, np.nan])).all() and len(stats.holm([])) == 0


def test_holm_never_lowers_a_p_value_and_keeps_their_order():
    p = np.random.default_rng(4).uniform(0, 0.1, 30)
    adj = stats.holm(p)
    assert (adj >= p).all() and (adj <= 1).all()
    order = np.argsort(p)
    assert (np.diff(adj[order]) >= 0).all()
    assert adj.min() == pytest.approx(len(p) * p.min())


# --- the 15-run interval -----------------------------------------------------------------------


def test_resampled_mean_interval():
    rng = np.random.default_rng(0)
    assert stats.resampled_mean_interval(np.full(30, 4.0), 15, 1000, rng) == (4.0, 4.0)
    # half 0, half 2: the mean of 15 is 2 * Binomial(15, 1/2) / 15, whose 2.5% / 97.5% points are 4 / 11
    lo, hi = stats.resampled_mean_interval(np.r_[np.zeros(10), 2 * np.ones(10)], 15, 10_000, rng)
    assert (lo, hi) == pytest.approx((8 / 15, 22 / 15))
    assert all(np.isnan(stats.resampled_mean_interval([np.nan], 15, 10, rng)))
    a, b = (stats.resampled_mean_interval(np.arange(20.0), 15, 500, np.random.default_rng(9)) for _ in range(2))
    assert a == b  # a fixed seed, the same interval
