"""The paper's simulation study: P_follow x P_error x planner cells in one run.

All cells go into one batch (episode ``i`` of every cell shares a PRNG
stream), and the result is one record per episode plus the tables of mean
errors and mean subtasks assigned to the human per cell.
"""

from __future__ import annotations

import pandas as pd

from hrcsim.run import population
from hrcsim import stats, tables

# The paper's Table III (errors) and IV (assigned to the human), 15 runs per cell:
# {(p_follow, p_error): (non-adaptive e=0, non-adaptive e=0.35, adaptive)}.
PAPER_ERRORS = {
    (0.3, 0.1): (1.07, 1.13, 1.0), (0.3, 0.4): (4.53, 3.8, 2.8), (0.3, 0.8): (10.93, 7.86, 9.2),
    (0.6, 0.1): (0.27, 0.67, 0.47), (0.6, 0.4): (2.67, 1.73, 1.87), (0.6, 0.8): (4.87, 4.8, 4.0),
    (0.9, 0.1): (0.2, 0.0, 0.2), (0.9, 0.4): (0.6, 0.2, 0.78), (0.9, 0.8): (1.33, 1.27, 1.67),
}
PAPER_ASSIGNED = {
    (0.3, 0.1): (8.93, 7.8, 6.8), (0.3, 0.4): (9.67, 8.87, 8.0), (0.3, 0.8): (11.07, 9.5, 10.07),
    (0.6, 0.1): (7.73, 8.0, 8.47), (0.6, 0.4): (8.47, 9.86, 8.53), (0.6, 0.8): (9.87, 10.07, 10.19),
    (0.9, 0.1): (9.86, 9.93, 9.86), (0.9, 0.4): (9.6, 9.93, 10.0), (0.9, 0.8): (10.13, 10.53, 10.67),
}
PAPER_PLANNER_ORDER = ("nonadaptive_e0", "nonadaptive_e035", "adaptive")
# The paper prints each adaptive mean in both halves of its tables (the same runs); one of them twice
# differently: Table IV, adaptive, P_follow 0.9, P_error 0.1 reads 9.86 in the alpha_e = 0 half and 8.86 in
# the alpha_e = 0.35 half. PAPER_ASSIGNED takes the first (equal to the non-adaptive mean beside it); every
# paper count is also given with the other ({metric: {(planner, P_follow, P_error): other value}}).
PAPER_OTHER_READING = {"n_assigned_to_human": {("adaptive", 0.9, 0.1): 8.86}}


def cells(study_cfg, planner_cfgs: dict, human_cfg) -> list[population.Cell]:
    """One cell per (p_follow, p_error, planner) of the study grid."""
    base = population.cell_from_config(human_cfg, planner_cfgs[study_cfg.planners[0]])
    out = []
    for pf in study_cfg.p_follow:
        for pe in study_cfg.p_error:
            for name in study_cfg.planners:
                p = planner_cfgs[name]
                out.append(
                    population.Cell(
                        p_follow=float(pf),
                        p_error=float(pe),
                        planner=name,
                        adaptive=bool(p.adaptive),
                        fixed_p_f=float(p.fixed_p_f),
                        fixed_p_e=float(p.fixed_p_e),
                        oracle=bool(p.oracle),
                        speed=base.speed,
                        drift_at=base.drift_at,
                        drift_to=base.drift_to,
                        p_follow_after=base.p_follow_after,
                        p_error_after=base.p_error_after,
                    )
                )
    return out


def table(df: pd.DataFrame, metric: str, digits: int = 2) -> pd.DataFrame:
    """Rows P_follow, columns (planner, P_error): 'mean [95% CI]'."""
    out = {}
    for (pf, planner, pe), g in df.groupby(["p_follow", "planner", "p_error"]):
        out.setdefault(pf, {})[(planner, pe)] = stats.fmt_ci(g[metric], digits)
    t = pd.DataFrame.from_dict(out, orient="index")
    t.index.name = "P_follow"
    order = [p for p in PAPER_PLANNER_ORDER if p in df.planner.unique()] + sorted(
        set(df.planner.unique()) - set(PAPER_PLANNER_ORDER)
    )
    cols = [(p, e) for p in order for e in sorted(df.p_error.unique())]
    return t[[c for c in cols if c in t.columns]]


def markdown(t: pd.DataFrame, title: str) -> str:
    """A ``table`` under a ``###`` title, one column per (planner, P_error)."""
    named = t.set_axis([f"{p} e={e}" for p, e in t.columns], axis=1)
    return f"### {title}\n\n" + tables.markdown(named, index=True)
