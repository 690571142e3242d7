"""Every statistical computation of hrcsim: means with t-based intervals, summaries, the tests of
two samples (one-way ANOVA, Welch's and the paired t-test, Hedges' g), Holm's correction and the
resampled interval of the mean of k runs.

The tests and quantiles are scipy's and Holm's correction is statsmodels'. Three computations stay
here as short formulas, each for a reason given in its docstring: the interval arithmetic around
scipy's t quantile, Hedges' g and the k-of-n resampled interval.

May import: numpy, pandas, scipy, statsmodels; nothing of hrcsim, so that every wing may use it.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pandas as pd
from scipy import stats

CONFIDENCE = 0.95
# Below this |F| an F statistic of two samples with equal means is 0 up to rounding (scipy can give -1e-32).
F_ZERO = 1e-9
MIN_PER_SAMPLE = 2  # values a sample needs for a variance, and so for any test
# Hedges' small-sample correction 1 - 3 / (4 (n_a + n_b) - 9).
HEDGES_NUM, HEDGES_SCALE, HEDGES_OFFSET = 3, 4, 9


def _finite(x) -> np.ndarray:
    x = np.asarray(x, float)
    return x[np.isfinite(x)]


def _t_quantile(n) -> float | np.ndarray:
    """The two-sided CONFIDENCE quantile of Student's t with n - 1 degrees of freedom."""
    return stats.t.ppf(0.5 + CONFIDENCE / 2, n - 1)


def mean_ci(x) -> tuple[float, float, float, int]:
    """(mean, lower, upper, n) of the finite values of x: the t interval of the mean.

    The interval is ``scipy.stats.t.interval(CONFIDENCE, n - 1, loc=mean, scale=sem)``; it is
    computed as mean ± t · sd / √n around scipy's quantile because t.interval rounds differently
    in the last bit, and the report's CSV files are kept bit for bit."""
    x = _finite(x)
    n = len(x)
    if n == 0:
        return (np.nan, np.nan, np.nan, 0)
    m = float(x.mean())
    if n == 1:
        return (m, np.nan, np.nan, 1)
    half = float(_t_quantile(n) * x.std(ddof=1) / np.sqrt(n))
    return (m, m - half, m + half, n)


def count_mean_ci(x) -> tuple[float, float, float, int]:
    """(mean, lower, upper, n) of the finite values of x, a sample of counts (>= 0).

    As ``mean_ci``, with the lower bound clipped at 0 (a count's mean cannot be negative).
    A sample with no event at all has a t interval of zero width, [0, 0], which would claim
    the rate is exactly 0; it gets the exact (Garwood) Poisson interval of a zero total instead,
    [0, chi2(1 - (1 - CONFIDENCE) / 2; 2) / 2n] (3.69 / n at 95 %, the two-sided "rule of three").
    """
    m, lo, hi, n = mean_ci(x)
    if n == 0:
        return m, lo, hi, n
    if m == 0.0:
        return m, 0.0, float(stats.chi2.ppf(0.5 + CONFIDENCE / 2, 2) / (2 * n)), n
    return m, (max(lo, 0.0) if np.isfinite(lo) else lo), hi, n


def mean_ci_columns(y: np.ndarray) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """(mean, lower, upper) of each column of y (rows: samples), as ``mean_ci``; no bounds for one row."""
    n = y.shape[0]
    m = y.mean(axis=0)
    if n < MIN_PER_SAMPLE:
        return m, None, None
    half = _t_quantile(n) * y.std(axis=0, ddof=1) / math.sqrt(n)
    return m, m - half, m + half


def fmt_ci(x, digits: int = 2) -> str:
    """``mean [lower, upper]`` of the finite values of x ("n/a" when none)."""
    m, lo, hi, n = mean_ci(x)
    if n == 0:
        return "n/a"
    if n == 1:
        return f"{m:.{digits}f} (n=1)"
    return f"{m:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def summary(df: pd.DataFrame, columns=("n_human_errors", "n_assigned_to_human", "makespan")) -> pd.DataFrame:
    """One row per column: mean, its interval and n."""
    rows = []
    for c in columns:
        m, lo, hi, n = mean_ci(df[c])
        rows.append({"metric": c, "mean": m, "ci_low": lo, "ci_high": hi, "n": n})
    return pd.DataFrame(rows)


def describe(x) -> dict:
    """Mean, sd (n - 1) and median of the finite values of x, and their number n (NaN where undefined)."""
    x = _finite(x)
    n = len(x)
    return {"mean": float(x.mean()) if n else np.nan,
            "sd": float(x.std(ddof=1)) if n >= MIN_PER_SAMPLE else np.nan,
            "median": float(np.median(x)) if n else np.nan,
            "n": n}


def resampled_mean_interval(x, k: int, n_resamples: int, rng, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Percentile interval of the mean of ``k`` values drawn with replacement from the finite values of x.

    Where the mean of ``k`` episodes like these would fall with probability ``confidence``: the
    spread a study of ``k`` runs per cell would show. ``rng`` is a numpy Generator (fix its seed
    for a reproducible interval). (nan, nan) when x has no finite value.

    Not ``scipy.stats.bootstrap``: that draws resamples as large as x (an interval of x's own mean),
    while this one draws ``k`` of them, the size of another study.
    """
    x = _finite(x)
    if len(x) == 0 or k < 1:
        return (np.nan, np.nan)
    means = x[rng.integers(0, len(x), size=(int(n_resamples), int(k)))].mean(axis=1)
    a = (1 - confidence) / 2
    lo, hi = np.quantile(means, [a, 1 - a])
    return (float(lo), float(hi))


def hedges_g(a, b) -> float:
    """Standardised mean difference (a - b) / pooled sd, small-sample corrected (Hedges' g).

    scipy has no Hedges' g; statsmodels' ``meta_analysis.effectsize_smd`` computes the same value
    (same correction) from rounded standard deviations, so it differs in the last bit and its API
    is marked unstable: the formula stays here."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    na, nb = len(a), len(b)
    if na < MIN_PER_SAMPLE or nb < MIN_PER_SAMPLE:
        return float("nan")
    sp = math.sqrt(((na - 1) * a.var(ddof=1) + (nb - 1) * b.var(ddof=1)) / (na + nb - 2))
    diff = a.mean() - b.mean()
    if sp == 0:
        return 0.0 if diff == 0 else float("nan")
    return float((1 - HEDGES_NUM / (HEDGES_SCALE * (na + nb) - HEDGES_OFFSET)) * diff / sp)


def compare(a, b, paired: tuple | None = None) -> dict:
    """Tests of a against b (finite values): one-way ANOVA, Welch's t, Hedges' g; the paired t-test over
    ``paired`` = (a', b'), matched values, when given.

    Returns n_a, n_b, mean_a, mean_b, diff, F, p_anova, t, p_welch, g, p_paired. Two constant samples
    get the limits scipy leaves undefined: no difference (p = 1) when equal, a certain one (p = 0) when not.
    """
    a, b = _finite(a), _finite(b)
    out = {"n_a": len(a), "n_b": len(b), "mean_a": a.mean() if len(a) else np.nan,
           "mean_b": b.mean() if len(b) else np.nan}
    out["diff"] = out["mean_a"] - out["mean_b"]
    nan = float("nan")
    enough = len(a) >= MIN_PER_SAMPLE and len(b) >= MIN_PER_SAMPLE
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if enough and (a.var() > 0 or b.var() > 0):
            f = stats.f_oneway(a, b)
            w = stats.ttest_ind(a, b, equal_var=False)
            F, p = float(f.statistic), float(f.pvalue)
            if not math.isfinite(p) and abs(F) < F_ZERO:
                F, p = 0.0, 1.0
            out.update(F=F, p_anova=p, t=float(w.statistic), p_welch=float(w.pvalue))
        elif enough:  # both constant
            same = a[0] == b[0]
            out.update(F=0.0 if same else float("inf"), p_anova=1.0 if same else 0.0, t=0.0 if same else nan,
                       p_welch=1.0 if same else 0.0)
        else:
            out.update(F=nan, p_anova=nan, t=nan, p_welch=nan)
        out["g"] = hedges_g(a, b)
        out["p_paired"] = nan
        if paired is not None:
            pa, pb = (np.asarray(x, float) for x in paired)
            ok = np.isfinite(pa) & np.isfinite(pb)
            if ok.sum() >= MIN_PER_SAMPLE and np.any(pa[ok] != pb[ok]):
                out["p_paired"] = float(stats.ttest_rel(pa[ok], pb[ok]).pvalue)
            elif ok.sum() >= MIN_PER_SAMPLE:
                out["p_paired"] = 1.0
    return out


def holm(pvals) -> np.ndarray:
    """Holm's step-down adjusted p-values over the finite ones (NaN kept where it was)."""
    # statsmodels takes about a second to import: only the callers of this function pay for it.
    from statsmodels.stats.multitest import multipletests

    p = np.asarray(pvals, float)
    adj = np.full_like(p, np.nan)
    ok = np.isfinite(p)
    if ok.any():
        adj[ok] = multipletests(p[ok], method="holm")[1]
    return adj
