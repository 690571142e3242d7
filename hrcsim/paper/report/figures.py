"""The figures of one group's cells: beliefs against normalised time by P_follow, cumulative subtasks
assigned to the human by P_error, the per-color split of the subtasks between the agents, the table
means against the paper's, and (when the sweep has them) the beliefs of drifting humans.

Bands and error bars are the 95% intervals of ``hrcsim.stats``; matplotlib is imported inside each
figure, so that a report without figures never loads it.

May import: ``hrcsim.stats``, ``hrcsim.model.task`` (the block colors), ``report.common``,
``report.collect``, ``report.match``.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from hrcsim import stats
from hrcsim.paper.report.collect import Cell, Collection
from hrcsim.paper.report.common import ADAPTIVE, PE_LEVELS, PF_LEVELS, PLANNER_LABEL, PLANNERS, level, levels
from hrcsim.paper.report.match import paper_value

GRID_POINTS = 101
GRID = np.linspace(0.0, 1.0, GRID_POINTS)  # normalised time t / t_end
DPI = 120
BAND_ALPHA = 0.2  # opacity of a 95% band
PF_COLORS = {0.3: "#d62728", 0.6: "#ff7f0e", 0.9: "#1f77b4"}
PE_COLORS = {0.1: "#2ca02c", 0.4: "#9467bd", 0.8: "#8c564b"}
PLANNER_COLORS = {"nonadaptive_e0": "#7f7f7f", "nonadaptive_e035": "#17becf", "adaptive": "#d62728"}
BLOCK_COLORS = {"green": "#2ca02c", "orange": "#ff7f0e", "pink": "#e377c2", "blue": "#1f77b4"}


def step_on_grid(traj: pd.DataFrame, t_end: np.ndarray, columns, grid=GRID) -> dict:
    """Per episode, each column held from one decision to the next, on normalised time ``grid``.

    ``traj`` has ``row`` (the episode's row in episodes.parquet), ``t`` and the columns; time is
    divided by the episode's ``t_end``. Before an episode's first decision its first value holds.
    Returns {column: array (episodes, len(grid))}.
    """
    tr = traj[np.isfinite(traj.t)]
    rows = tr.row.to_numpy(np.int64)
    te = np.asarray(t_end, float)[rows]
    tn = np.clip(np.where(te > 0, tr.t.to_numpy(float) / np.where(te > 0, te, 1), 0.0), 0.0, 1.0)
    key = rows * 2.0 + tn
    order = np.lexsort((tr.decision.to_numpy() if "decision" in tr else tn, key))
    key = key[order]
    uniq = np.unique(rows)
    q = uniq[:, None] * 2.0 + np.asarray(grid)[None, :]
    pos = np.searchsorted(key, q, side="right") - 1
    first = np.searchsorted(key, uniq * 2.0, side="left")
    pos = np.maximum(pos, first[:, None])
    return {c: tr[c].to_numpy(float)[order][pos] for c in columns}


def _band(ax, x, y: np.ndarray, color, label, ls="-", clip=None):
    """Mean of the rows of y with its 95% CI as a band (clipped to ``clip``, the range of the mean)."""
    m, lo, hi = stats.mean_ci_columns(y)
    if lo is not None:
        if clip is not None:
            lo, hi = np.clip(lo, *clip), np.clip(hi, *clip)
        ax.fill_between(x, lo, hi, color=color, alpha=BAND_ALPHA, lw=0)
    ax.plot(x, m, color=color, label=label, lw=1.8, ls=ls)


def _grid_for(c: Cell, columns):
    """``step_on_grid`` of a cell's trajectories; None when it has none."""
    if c.trajectories is None or not len(c.trajectories):
        return None
    return step_on_grid(c.trajectories, c.episodes.t_end.to_numpy(float), columns)


def _const(col: Collection):
    """The cells of constant humans (no drift)."""
    return [c for c in col.cells if not c.drift]


def fig_beliefs(col: Collection, path: Path, n_note: str) -> Path | None:
    """beliefs_by_pfollow.png: the adaptive planner's mean beliefs over the task, one panel per P_error."""
    import matplotlib.pyplot as plt

    cells = [c for c in _const(col) if c.planner == ADAPTIVE and c.trajectories is not None]
    if not cells:
        return None
    pes = levels([(None, c.p_follow, c.p_error) for c in cells], 2, PE_LEVELS)
    fig, axes = plt.subplots(2, len(pes), figsize=(4.2 * len(pes), 6.4), sharex=True, sharey="row", squeeze=False)
    for j, pe in enumerate(pes):
        for c in sorted((c for c in cells if c.p_error == pe), key=lambda c: c.p_follow):
            g = _grid_for(c, ("p_f", "p_e"))
            color = PF_COLORS.get(c.p_follow)
            _band(axes[0, j], GRID, g["p_f"], color, f"P_follow {c.p_follow:g}", clip=(0, 1))
            _band(axes[1, j], GRID, g["p_e"], color, f"P_follow {c.p_follow:g}", clip=(0, 1))
        axes[1, j].axhline(pe, color="k", ls=":", lw=1)
        axes[0, j].set_title(f"P_error = {pe:g}")
        axes[1, j].set_xlabel("normalised time t / t_end")
    for j in range(len(pes)):
        for pf in sorted({c.p_follow for c in cells}):
            axes[0, j].axhline(pf, color=PF_COLORS.get(pf), ls=":", lw=1)
    axes[0, 0].set_ylabel("p_f = E[α_f]  (dotted: P_follow)")
    axes[1, 0].set_ylabel("p_e = E[α_e]  (dotted: P_error)")
    for ax in axes.flat:
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(loc="lower left", fontsize=8)
    fig.suptitle(f"Adaptive planner: mean beliefs over the task by P_follow (bands: 95% CI of the mean; {n_note})",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def fig_cumulative(col: Collection, path: Path, n_note: str) -> Path | None:
    """cumulative_assigned_by_perror.png: subtasks assigned to the human over the task, per planner and P_follow."""
    import matplotlib.pyplot as plt

    cells = [c for c in _const(col) if c.trajectories is not None]
    if not cells:
        return None
    planners = [p for p in PLANNERS if any(c.planner == p for c in cells)]
    pfs = levels([(None, c.p_follow, c.p_error) for c in cells], 1, PF_LEVELS)
    fig, axes = plt.subplots(len(planners), len(pfs), figsize=(4.2 * len(pfs), 3.1 * len(planners)),
                             sharex=True, sharey=True, squeeze=False)
    for i, p in enumerate(planners):
        for j, pf in enumerate(pfs):
            ax = axes[i, j]
            for c in sorted((c for c in cells if c.planner == p and c.p_follow == pf), key=lambda c: c.p_error):
                g = _grid_for(c, ("cum_assigned_to_human",))
                _band(ax, GRID, g["cum_assigned_to_human"], PE_COLORS.get(c.p_error), f"P_error {c.p_error:g}")
            ax.set_title(f"{PLANNER_LABEL[p]}, P_follow = {pf:g}", fontsize=9)
            ax.grid(alpha=0.3)
            if i == len(planners) - 1:
                ax.set_xlabel("normalised time t / t_end")
            if j == 0:
                ax.set_ylabel("subtasks assigned to the human")
    axes[0, 0].legend(loc="upper left", fontsize=8)
    fig.suptitle(f"Cumulative subtasks assigned to the human (R2) by P_error (bands: 95% CI; {n_note})", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def fig_colors(col: Collection, path: Path, n_note: str) -> Path | None:
    """color_split.png: per block color, the mean correct placements of robot and human, per cell."""
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    from hrcsim.model import task

    cells = _const(col)
    if not cells or not all(f"n_robot_{c}" in cells[0].episodes for c in task.COLORS):
        return None
    planners = [p for p in PLANNERS if any(c.planner == p for c in cells)]
    keys = [(None, c.p_follow, c.p_error) for c in cells]
    pfs, pes = levels(keys, 1, PF_LEVELS), levels(keys, 2, PE_LEVELS)
    by = {(c.planner, c.p_follow, c.p_error): c.episodes for c in cells}
    fig, axes = plt.subplots(len(pfs), len(pes), figsize=(4.4 * len(pes), 3.0 * len(pfs)), sharey=True,
                             squeeze=False)
    w = 0.8 / max(1, len(planners))
    short = {"nonadaptive_e0": "N0", "nonadaptive_e035": "N.35", "adaptive": "A"}
    for i, pf in enumerate(pfs):
        for j, pe in enumerate(pes):
            ax = axes[i, j]
            for k, p in enumerate(planners):
                ep = by.get((p, pf, pe))
                if ep is None:
                    continue
                x = np.arange(len(task.COLORS)) - 0.4 + w * (k + 0.5)
                robot = [ep[f"n_robot_{c}"].mean() for c in task.COLORS]
                human = [ep[f"n_human_{c}"].mean() for c in task.COLORS]
                cols = [BLOCK_COLORS[c] for c in task.COLORS]
                ax.bar(x, robot, w * 0.92, color=cols, edgecolor="k", lw=0.5)
                ax.bar(x, human, w * 0.92, bottom=robot, color=cols, alpha=0.35, edgecolor="k", lw=0.5, hatch="//")
                for xx in x:
                    ax.text(xx, -0.35, short.get(p, p), ha="center", va="top", fontsize=6)
            ax.set_xticks(np.arange(len(task.COLORS)))
            ax.set_xticklabels(task.COLORS)
            ax.tick_params(axis="x", pad=10)
            ax.set_ylim(-0.1, 5.4)
            ax.set_title(f"P_follow {pf:g}, P_error {pe:g}", fontsize=9)
            ax.grid(axis="y", alpha=0.3)
            if j == 0:
                ax.set_ylabel("correct placements (mean)")
    handles = [Patch(facecolor="0.5", edgecolor="k", label="robot"),
               Patch(facecolor="0.5", alpha=0.35, hatch="//", edgecolor="k", label="human")]
    fig.legend(handles=handles, loc="upper right", fontsize=8)
    fig.suptitle("Per-color split of the subtasks between robot (solid) and human (hatched); bars: "
                 + ", ".join(f"{short[p]} = {PLANNER_LABEL[p]}" for p in planners) + f" ({n_note})", fontsize=9)
    fig.tight_layout(rect=(0, 0, 0.93, 1))
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def fig_means(cells: dict, path: Path, n_note: str) -> Path | None:
    """table_means.png: the means of Tables III and IV with their 95% CI beside the paper's."""
    import matplotlib.pyplot as plt

    if not cells:
        return None
    keys = list(cells)
    pfs, pes = levels(keys, 1, PF_LEVELS), levels(keys, 2, PE_LEVELS)
    planners = [p for p in PLANNERS if any(k[0] == p for k in keys)]
    metrics = (("n_human_errors", "mean human errors (Table III)"),
               ("n_assigned_to_human", "mean assigned to the human (Table IV)"))
    fig, axes = plt.subplots(2, len(pfs), figsize=(4.2 * len(pfs), 6.4), sharex=True, sharey="row", squeeze=False)
    for i, (metric, ylabel) in enumerate(metrics):
        for j, pf in enumerate(pfs):
            ax = axes[i, j]
            for k, p in enumerate(planners):
                dx = (k - (len(planners) - 1) / 2) * 0.018
                xs, m, lo, hi, pv = [], [], [], [], []
                for pe in pes:
                    ep = cells.get((p, pf, pe))
                    if ep is None:
                        continue
                    mm, l, h, n = stats.mean_ci(ep[metric])
                    xs.append(pe + dx)
                    m.append(mm)
                    lo.append(mm - l if n > 1 else 0)
                    hi.append(h - mm if n > 1 else 0)
                    pv.append(paper_value(metric, p, pf, pe))
                if not xs:
                    continue
                color = PLANNER_COLORS.get(p)
                ax.errorbar(xs, m, yerr=[lo, hi], color=color, marker="o", ms=4, capsize=3, label=PLANNER_LABEL[p])
                pp = [(x, v) for x, v in zip(xs, pv) if v is not None]
                if pp:
                    ax.plot([x for x, _ in pp], [v for _, v in pp], color=color, marker="x", ls=":", lw=1, ms=6)
            ax.set_title(f"P_follow = {pf:g}", fontsize=9)
            ax.set_xticks(pes)
            ax.grid(alpha=0.3)
            if i == 1:
                ax.set_xlabel("P_error")
            if j == 0:
                ax.set_ylabel(ylabel)
    axes[0, 0].legend(fontsize=7, loc="upper left")
    fig.suptitle(f"Ours: mean with 95% CI (o, solid); the paper's (x, dotted; 15 runs per cell); {n_note}",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def fig_drift(col: Collection, path: Path, n_note: str) -> Path | None:
    """drift_beliefs.png: each drifting human's beliefs and assignments beside its constant humans before / after."""
    import matplotlib.pyplot as plt

    drift = [c for c in col.cells if c.drift and c.planner == ADAPTIVE and c.trajectories is not None]
    if not drift:
        return None
    fig, axes = plt.subplots(len(drift), 3, figsize=(13, 3.0 * len(drift)), sharex=True, squeeze=False)
    const = {(c.p_follow, c.p_error): c for c in col.cells
             if not c.drift and c.planner == ADAPTIVE and c.trajectories is not None}
    for i, c in enumerate(drift):
        d = (c.manifest.get("config") or {}).get("human", {}).get("drift", {})
        after = (d.get("p_follow") if d.get("p_follow") is not None else c.p_follow,
                 d.get("p_error") if d.get("p_error") is not None else c.p_error)
        refs = [("before", const.get((c.p_follow, c.p_error))),
                ("after", const.get((level(after[0]), level(after[1]))))]
        for k, (col_name, lab) in enumerate((("p_f", "p_f = E[α_f]"), ("p_e", "p_e = E[α_e]"),
                                             ("cum_assigned_to_human", "assigned to the human"))):
            ax = axes[i, k]
            clip = (0, 1) if k < 2 else None
            _band(ax, GRID, _grid_for(c, (col_name,))[col_name], "#d62728", c.human, clip=clip)
            for (which, r), color in zip(refs, ("#7f7f7f", "#1f77b4")):
                if r is not None and r is not c:
                    _band(ax, GRID, _grid_for(r, (col_name,))[col_name], color,
                          f"constant {r.human} ({which})", ls="--", clip=clip)
            ax.set_ylabel(lab)
            ax.grid(alpha=0.3)
            if k < 2:
                ax.set_ylim(-0.02, 1.02)
            if i == len(drift) - 1:
                ax.set_xlabel("normalised time t / t_end")
        axes[i, 0].set_title(c.human, fontsize=9, loc="left")
        axes[i, 2].legend(fontsize=7, loc="upper left")
    fig.suptitle(f"Adaptive planner and drifting humans (drift at a fraction of correct placements; {n_note})",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


FIGURES = ("beliefs_by_pfollow.png", "cumulative_assigned_by_perror.png", "color_split.png", "table_means.png",
           "drift_beliefs.png")


def write_figures(col: Collection, tcells: dict, out: Path, n_note: str) -> dict:
    """The figures of one group's collection ``col`` (and its table cells) into ``out``; {figures/name: path}
    of those its cells allow."""
    out.mkdir(exist_ok=True)
    makers = (lambda p: fig_beliefs(col, p, n_note), lambda p: fig_cumulative(col, p, n_note),
              lambda p: fig_colors(col, p, n_note), lambda p: fig_means(tcells, p, n_note),
              lambda p: fig_drift(col, p, n_note))
    written = {}
    for fname, make in zip(FIGURES, makers):
        p = make(out / fname)
        if p is not None:
            written[f"figures/{fname}"] = p
    return written
