"""regret.md / regret.csv: each cell against the oracle cell of the same humans, and how closely the
planner's P_follow and P_error followed the human's true ones.

Written when a folder holds ``planner=oracle`` cells. A cell is paired with the oracle cell whose
episodes meet the same humans (seed, levels, drift, N: ``hrcsim.run.regret.SAME_HUMAN``); its regret
is the mean per-episode difference with its 95 % t interval. The tracking error of a cell is the mean
over its episodes of the mean |P used - the human's current P| over the episode's decisions
(``hrcsim.run.metrics.tracking_columns``).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy import stats

from hrcsim import tables
from hrcsim.paper.report.collect import Cell, Collection
from hrcsim.paper.report.common import DIGITS, ORACLE
from hrcsim.run import metrics
from hrcsim.run import regret as regret_lib

BELIEFS = {"p_f": "P_follow", "p_e": "P_error"}  # the beliefs tracked (hrcsim.run.metrics.TRACKED)
REGRET_SHOWN = {"n_human_errors": "errors", "makespan": "makespan, s", "human_idle_s": "human idle, s",
                "n_assigned_to_human": "assigned to human"}


def _human_key(ep: pd.DataFrame) -> tuple:
    first = ep.iloc[0]
    return (len(ep), *(None if pd.isna(first[k]) else float(first[k]) for k in regret_lib.SAME_HUMAN
                       if k in ep and k != "episode"))


def tracking_error(c: Cell) -> tuple[float, float]:
    """(P_follow, P_error) tracking errors of a cell: the mean over its episodes of their own
    (``tracking_p_f``, ``tracking_p_e`` in episodes.parquet); NaN where the table has none."""
    ep = c.episodes
    return tuple(float(ep[f"tracking_{p}"].mean()) if f"tracking_{p}" in ep else float("nan") for p in BELIEFS)


def tracking_lag(ep: pd.DataFrame, p: str) -> tuple[float, float, int]:
    """(median lag in s, censored share, episodes with a change) of belief ``p`` (p_f, p_e) over a cell's
    episodes: the Kaplan-Meier median (scipy's ``ecdf`` of right-censored data), NaN where the estimate
    stays above one half (more than half censored) or nothing changed."""
    if f"lag_{p}_s" not in ep:
        return float("nan"), float("nan"), 0
    lag, censored = ep[f"lag_{p}_s"].to_numpy(float), ep[f"lag_{p}_censored"].to_numpy(bool)
    changed = np.isfinite(lag)
    if not changed.any():
        return float("nan"), float("nan"), 0
    lag, censored = lag[changed], censored[changed]
    if censored.all():
        return float("nan"), 1.0, int(changed.sum())
    sf = stats.ecdf(stats.CensoredData(uncensored=lag[~censored], right=lag[censored])).sf
    below = sf.probabilities <= 0.5
    median = float(sf.quantiles[below][0]) if below.any() else float("nan")
    return median, float(censored.mean()), int(changed.sum())


def regret_table(col: Collection) -> pd.DataFrame:
    """One row per non-oracle cell that has an oracle cell of the same humans."""
    oracles = {_human_key(c.episodes): c for c in col.cells if c.planner == ORACLE}
    rows = []
    for c in col.cells:
        o = oracles.get(_human_key(c.episodes))
        if c.planner == ORACLE or o is None:
            continue
        s = regret_lib.summary(regret_lib.paired(c.episodes, o.episodes)).set_index("metric")
        tf, te = tracking_error(c)
        row = {"cell": c.name, "planner": c.planner, "human": c.human, "oracle": o.name, "n": len(c.episodes)}
        for m in REGRET_SHOWN:
            row.update({f"regret_{m}": s.loc[m, "mean"], f"regret_{m}_lo": s.loc[m, "lo"],
                        f"regret_{m}_hi": s.loc[m, "hi"]})
        row.update({"tracking_p_f": tf, "tracking_p_e": te})
        for p in BELIEFS:
            median, share, n = tracking_lag(c.episodes, p)
            row.update({f"lag_{p}_median_s": median, f"lag_{p}_censored": share, f"lag_{p}_n": n})
        rows.append(row)
    return pd.DataFrame(rows)


def _lag(x) -> str:
    return "—" if not np.isfinite(x) else f"{x:.1f}"


def _num(x) -> str:
    return "—" if not np.isfinite(x) else f"{x:.3f}"


def _ci(r, m) -> str:
    return f"{r[f'regret_{m}']:+.{DIGITS}f} [{r[f'regret_{m}_lo']:+.{DIGITS}f}, {r[f'regret_{m}_hi']:+.{DIGITS}f}]"


def regret_markdown(col: Collection, df: pd.DataFrame) -> str:
    """regret.md from ``regret_table``'s rows."""
    lines = [f"# Regret against the oracle: {col.root}", "",
             "Each cell's mean per-episode difference from the oracle cell of the same humans (`planner=oracle`: "
             "the adaptive planner given the true P_follow and P_error), with its 95 % t interval; positive = worse "
             "than the oracle. The oracle plans with the paper's cost model, so it bounds what better estimation buys "
             "within that model; a negative regret means the planner's beliefs did better than the truth there "
             "(docs/model.md, \"The oracle\"). Tracking: mean |P used - true P| over the decisions of an episode, "
             "averaged over the episodes.", ""]
    head = ["cell", "planner", "N", *REGRET_SHOWN.values(), "tracking P_follow", "tracking P_error"]
    rows = [[r["cell"], r["planner"], str(r["n"]), *(_ci(r, m) for m in REGRET_SHOWN),
             _num(r["tracking_p_f"]), _num(r["tracking_p_e"])] for r in df.to_dict("records")]
    lines.append(tables.markdown(pd.DataFrame(rows, columns=head)))
    lag_rows = [[r["cell"], r["planner"], BELIEFS[p], str(r[f"lag_{p}_n"]), _lag(r[f"lag_{p}_median_s"]),
                 f"{100 * r[f'lag_{p}_censored']:.0f} %"]
                for r in df.to_dict("records") for p in BELIEFS if r.get(f"lag_{p}_n", 0)]
    if lag_rows:
        lines += ["", "## Tracking lag after the change", "",
                  "Seconds from the human's change (`t_drift`) to the first decision whose belief is within "
                  f"{metrics.LAG_TOLERANCE} of the human's current value: the Kaplan-Meier median over the episodes, "
                  "episodes that never get there counted as censored at the end of their episode (— : more than "
                  "half never do).", ""]
        lines.append(tables.markdown(pd.DataFrame(
            lag_rows, columns=["cell", "planner", "belief", "episodes changed", "median lag, s", "censored"])))
    return "\n".join(lines) + "\n"
