"""The 2022 simulator's own runs on the paper's grid, and how hrcsim's cells agree with them.

The runs (``hrcsim/data/ref2022/<run>/``: episodes.csv, solves.csv.gz, run.json) come from
``python -m benchmarks ref2022``, which runs ``aslali/lead-follow-cobot-simulation`` headless, its
MILPs solved by HiGHS. A run's finished episodes (status ``done``) are its sample: crashed ones (the
2022 code's thread races) are counted apart. An hrcsim cell agrees with the 2022 code on a metric when
the difference of the two means lies within the combined 95 % interval,
|m - m_2022| <= z_0.975 sqrt(se^2 + se_2022^2).

Which 2022 variant an hrcsim planner is compared with follows the run's ``planner.fixed_allocation``:
the adaptive planner always with the adaptive code; with ``reference_pe`` the non-adaptive planners with
the 2022 non-adaptive block at p_e 0 and 0.35 (the paper's two planners); with ``reference`` both with
the block as written (its error term times 0: the block at p_e 0); with ``spec`` there is no 2022
counterpart.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.stats import norm

from hrcsim import stats

RUNS_DIR = Path(__file__).resolve().parents[1] / "data" / "ref2022"
METRICS = ("n_human_errors", "n_assigned_to_human")
Z = float(norm.ppf(0.5 + stats.CONFIDENCE / 2))
ADAPTIVE = "adaptive"
# hrcsim planner -> the 2022 variant it is compared with, per planner.fixed_allocation.
COUNTERPART = {
    "reference_pe": {"adaptive": "adaptive", "nonadaptive_e0": "nonadaptive_e0",
                     "nonadaptive_e035": "nonadaptive_e035"},
    # The block as written (error term times 0) is the same MILP as the block at p_e = 0.
    "reference": {"adaptive": "adaptive", "nonadaptive_e0": "nonadaptive_e0", "nonadaptive_e035": "nonadaptive_e0"},
    "spec": {"adaptive": "adaptive"},
}


@dataclass(frozen=True)
class Run:
    """One run of the 2022 code: its episodes and its record (commit, machine, options)."""

    label: str
    episodes: pd.DataFrame
    meta: dict

    @property
    def solve_clock(self) -> str:
        return str(self.meta.get("options", {}).get("solve_clock", "wall"))

    def machine(self) -> str:
        parts = self.meta.get("parts") or [self.meta]
        m = parts[0].get("machine_before", {})
        return f"{m.get('cores', '?')} cores, {m.get('platform', '?')}"


@lru_cache(maxsize=None)
def runs(root: Path = RUNS_DIR) -> tuple[Run, ...]:
    """Every committed run, in label order (read once per process: a report of several groups reuses them)."""
    out = []
    for d in sorted(p for p in Path(root).glob("*") if (p / "episodes.csv").exists()):
        meta = json.loads((d / "run.json").read_text()) if (d / "run.json").exists() else {}
        out.append(Run(d.name, pd.read_csv(d / "episodes.csv"), meta))
    return tuple(out)


def _mean_se(x) -> tuple[float, float, int]:
    """Mean, standard error and number of the finite values of ``x``."""
    d = stats.describe(x)
    return d["mean"], d["sd"] / math.sqrt(d["n"]) if d["n"] else math.nan, d["n"]


def agreement(cells: dict, run: Run, fixed_allocation: str) -> pd.DataFrame:
    """One row per (hrcsim cell with a 2022 counterpart in ``run``, metric): both means, standard errors
    and sizes, the 2022 episodes that did not finish, the difference, the combined half-width and
    ``agree``. ``cells``: {(planner, P_follow, P_error): hrcsim episodes}."""
    pairs = COUNTERPART.get(fixed_allocation, {ADAPTIVE: ADAPTIVE})
    eps = run.episodes
    rows = []
    for (planner, pf, pe), ours in sorted(cells.items()):
        variant = pairs.get(planner)
        if variant is None:
            continue
        theirs = eps[(eps.planner == variant) & np.isclose(eps.p_follow, pf) & np.isclose(eps.p_error, pe)]
        done = theirs[theirs.status == "done"]
        if len(done) < 2:
            continue
        for metric in METRICS:
            m, se, n = _mean_se(ours[metric])
            m2, se2, n2 = _mean_se(done[metric])
            half = Z * math.sqrt(se ** 2 + se2 ** 2)
            rows.append({"run": run.label, "planner": planner, "variant_2022": variant, "p_follow": pf,
                         "p_error": pe, "metric": metric, "mean": m, "se": se, "n": n, "mean_2022": m2,
                         "se_2022": se2, "n_2022": n2, "not_finished_2022": len(theirs) - len(done),
                         "diff": m - m2, "half_width": half, "agree": bool(abs(m - m2) <= half)})
    return pd.DataFrame(rows)


def resemblance(run: Run, paper: dict, paper_order: tuple) -> pd.DataFrame:
    """Which 2022 non-adaptive variant each of the paper's non-adaptive columns resembles: per (paper
    column, 2022 variant) the summed z^2 = ((paper mean - 2022 mean) / se_2022)^2 over the cells and
    metrics both have. ``paper``: {metric: {(P_follow, P_error): means in ``paper_order``}}."""
    eps = run.episodes[run.episodes.status == "done"]
    variants = [v for v in sorted(eps.planner.unique()) if v != ADAPTIVE]
    rows = []
    for column in (p for p in paper_order if p != ADAPTIVE):
        for v in variants:
            z2, n = 0.0, 0
            for metric, table in paper.items():
                for (pf, pe), means in table.items():
                    d = eps[(eps.planner == v) & np.isclose(eps.p_follow, pf) & np.isclose(eps.p_error, pe)]
                    m2, se2, n2 = _mean_se(d[metric])
                    if n2 > 1 and se2 > 0:
                        z2 += ((means[paper_order.index(column)] - m2) / se2) ** 2
                        n += 1
            if n:
                rows.append({"run": run.label, "paper_column": column, "variant_2022": v, "z2": z2, "n": n})
    return pd.DataFrame(rows)


def counts(agree: pd.DataFrame) -> dict:
    """{"adaptive" | "non-adaptive": (cell means that agree, compared)}."""
    if not len(agree):
        return {}
    out = {}
    for name, mask in (("adaptive", agree.planner == ADAPTIVE), ("non-adaptive", agree.planner != ADAPTIVE)):
        sub = agree[mask]
        if len(sub):
            out[name] = (int(sub.agree.sum()), len(sub))
    return out
