"""Summary statistics of episode records: means with t-based 95% intervals."""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy import stats

CONFIDENCE = 0.95


def mean_ci(x) -> tuple[float, float, float, int]:
    """(mean, lower, upper, n) of the finite values of x."""
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    n = len(x)
    if n == 0:
        return (np.nan, np.nan, np.nan, 0)
    m = float(x.mean())
    if n == 1:
        return (m, np.nan, np.nan, 1)
    half = float(stats.t.ppf(0.5 + CONFIDENCE / 2, n - 1) * x.std(ddof=1) / np.sqrt(n))
    return (m, m - half, m + half, n)


def fmt_ci(x, digits: int = 2) -> str:
    m, lo, hi, n = mean_ci(x)
    if n == 0:
        return "n/a"
    if n == 1:
        return f"{m:.{digits}f} (n=1)"
    return f"{m:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def summary(df: pd.DataFrame, columns=("n_human_errors", "n_assigned_to_human", "makespan")) -> pd.DataFrame:
    rows = []
    for c in columns:
        m, lo, hi, n = mean_ci(df[c])
        rows.append({"metric": c, "mean": m, "ci_low": lo, "ci_high": hi, "n": n})
    return pd.DataFrame(rows)


def resampled_mean_interval(x, k: int, n_resamples: int, rng, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Percentile interval of the mean of ``k`` values drawn with replacement from the finite values of x.

    Where the mean of ``k`` episodes like these would fall with probability ``confidence``: the
    spread a study of ``k`` runs per cell would show. ``rng`` is a numpy Generator (fix its seed
    for a reproducible interval). (nan, nan) when x has no finite value.
    """
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if len(x) == 0 or k < 1:
        return (np.nan, np.nan)
    means = x[rng.integers(0, len(x), size=(int(n_resamples), int(k)))].mean(axis=1)
    a = (1 - confidence) / 2
    lo, hi = np.quantile(means, [a, 1 - a])
    return (float(lo), float(hi))
