"""Regret against the oracle: a planner's episode metrics minus the oracle's, human by human.

Episode ``i`` of every cell of a run meets the same human (the PRNG stream ``fold_in(seed, i)``,
``hrcsim.run.population``), so the difference of two cells' episode ``i`` is what planning without
knowing that human's true P_follow and P_error cost it (``planner=oracle`` plans with them). A
positive regret is a cost: more errors, a longer makespan, more idle time.
"""

from __future__ import annotations

import pandas as pd

from hrcsim import stats

# Metrics whose difference is a regret; the assignments are kept as a difference, not a cost.
REGRET_METRICS = ("n_human_errors", "makespan", "human_idle_s", "robot_idle_s", "n_assigned_to_human")
# What must be equal for two episodes to be the same human.
SAME_HUMAN = ("episode", "seed", "p_follow", "p_error", "speed", "drift_at", "p_follow_after", "p_error_after")


def paired(episodes: pd.DataFrame, oracle: pd.DataFrame, metrics=REGRET_METRICS) -> pd.DataFrame:
    """Per-episode regret of ``episodes`` against ``oracle`` (two cells' episode tables).

    Episodes are joined on their index; a ValueError says which episodes lack a partner or meet
    another human (other seed, levels or drift), since their difference would not be a regret.
    """
    a = episodes.set_index("episode", drop=False)
    b = oracle.set_index("episode", drop=False)
    missing = a.index.symmetric_difference(b.index)
    if len(missing):
        raise ValueError(f"regret: {len(missing)} episodes are in one table only (e.g. {list(missing[:5])})")
    b = b.loc[a.index]
    for k in SAME_HUMAN:
        if k in a and not a[k].equals(b[k]):
            bad = a.index[~((a[k] == b[k]) | (a[k].isna() & b[k].isna()))]
            if len(bad):
                raise ValueError(f"regret: episodes {list(bad[:5])} meet another human ({k} differs)")
    out = pd.DataFrame({"episode": a["episode"].to_numpy()})
    for m in metrics:
        out[f"regret_{m}"] = a[m].to_numpy() - b[m].to_numpy()
    return out


def summary(regret: pd.DataFrame) -> pd.DataFrame:
    """Mean regret per metric with its 95 % t interval (paired differences, so one sample each)."""
    rows = []
    for c in regret.columns:
        if c.startswith("regret_"):
            mean, lo, hi, n = stats.mean_ci(regret[c])
            rows.append({"metric": c[len("regret_"):], "mean": mean, "lo": lo, "hi": hi, "n": n})
    return pd.DataFrame(rows)
