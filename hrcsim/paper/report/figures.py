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
# Type sizes (points) of every figure: one hierarchy, readable at the saved size.
TITLE_PT, PANEL_PT, LABEL_PT, TICK_PT, LEGEND_PT = 11, 10, 9.5, 8.5, 8.5
TITLE_CHARS_PER_INCH = 12  # a suptitle wraps at about this many characters per inch of figure width
PLANNER_SHORT = {"nonadaptive_e0": "N0", "nonadaptive_e035": "N.35", "adaptive": "A"}


def _figure(rows: int, cols: int, size: tuple[float, float], **kw):
    """A figure with constrained layout (titles, labels and outside legends never overlap or clip)."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(rows, cols, figsize=size, squeeze=False, layout="constrained", **kw)
    for ax in axes.flat:
        ax.tick_params(labelsize=TICK_PT)
    return fig, axes


def _title(fig, text: str) -> None:
    """The figure's title, wrapped to the figure's width."""
    import textwrap

    width = int(fig.get_figwidth() * TITLE_CHARS_PER_INCH)
    fig.suptitle("\n".join(textwrap.wrap(text, width)), fontsize=TITLE_PT)


LAYOUT_TOL_PX = 1.0  # text boxes may touch by this much


def layout_problems(fig) -> list[str]:
    """Text that would not pass in a paper: a title, axis label, tick label or legend cut by the
    figure's edge, or the figure's title or a legend overlapping another title, legend or label."""
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    page = fig.bbox
    named = []
    if fig._suptitle is not None and fig._suptitle.get_text():
        named.append(("figure title", fig._suptitle.get_window_extent(r)))
    named += [(f"figure legend {k}", lg.get_window_extent(r)) for k, lg in enumerate(fig.legends)]
    for k, ax in enumerate(fig.axes):
        for what, t in (("title", ax.title), ("x label", ax.xaxis.label), ("y label", ax.yaxis.label)):
            if t.get_visible() and t.get_text():
                named.append((f"axes {k} {what}", t.get_window_extent(r)))
        if ax.get_legend() is not None:
            named.append((f"axes {k} legend", ax.get_legend().get_window_extent(r)))
    problems = []
    ticks = []
    for ax in fig.axes:  # the tick labels drawn: those inside the axes' view
        for labels, lim, k in ((ax.get_xticklabels(which="both"), ax.get_xlim(), 0),
                               (ax.get_yticklabels(which="both"), ax.get_ylim(), 1)):
            lo, hi = sorted(lim)
            ticks += [t for t in labels if t.get_visible() and t.get_text() and lo <= t.get_position()[k] <= hi]
    for name, box in named + [(f"tick label {t.get_text()!r}", t.get_window_extent(r)) for t in ticks]:
        if (box.x0 < page.x0 - LAYOUT_TOL_PX or box.y0 < page.y0 - LAYOUT_TOL_PX
                or box.x1 > page.x1 + LAYOUT_TOL_PX or box.y1 > page.y1 + LAYOUT_TOL_PX):
            problems.append(f"{name} is cut by the figure's edge")
    top = [(n, b) for n, b in named if n.startswith(("figure", "axes")) and ("legend" in n or "title" in n)]
    for i, (a, ba) in enumerate(top):
        for b, bb in top[i + 1:]:
            if not (a.startswith("axes") and b.startswith("axes")) and _overlap(ba, bb) > LAYOUT_TOL_PX:
                problems.append(f"{a} overlaps {b}")
    return problems


def _overlap(a, b) -> float:
    """The smaller side of the intersection of two boxes, in pixels (0 when apart)."""
    w = min(a.x1, b.x1) - max(a.x0, b.x0)
    h = min(a.y1, b.y1) - max(a.y0, b.y0)
    return max(0.0, min(w, h))


def _save(fig, path: Path) -> Path:
    """Write the figure; a layout problem (``layout_problems``) is logged as a warning naming the file."""
    import logging

    import matplotlib.pyplot as plt

    for problem in layout_problems(fig):
        logging.getLogger(__name__).warning("%s: %s", path.name, problem)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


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
    cells = [c for c in _const(col) if c.planner == ADAPTIVE and c.trajectories is not None]
    if not cells:
        return None
    pes = levels([(None, c.p_follow, c.p_error) for c in cells], 2, PE_LEVELS)
    fig, axes = _figure(2, len(pes), (4.2 * len(pes), 6.4), sharex=True, sharey="row")
    for j, pe in enumerate(pes):
        for c in sorted((c for c in cells if c.p_error == pe), key=lambda c: c.p_follow):
            g = _grid_for(c, ("p_f", "p_e"))
            color = PF_COLORS.get(c.p_follow)
            _band(axes[0, j], GRID, g["p_f"], color, f"P_follow {c.p_follow:g}", clip=(0, 1))
            _band(axes[1, j], GRID, g["p_e"], color, f"P_follow {c.p_follow:g}", clip=(0, 1))
        axes[1, j].axhline(pe, color="k", ls=":", lw=1)
        axes[0, j].set_title(f"P_error = {pe:g}", fontsize=PANEL_PT)
        axes[1, j].set_xlabel("normalised time t / t_end", fontsize=LABEL_PT)
    for j in range(len(pes)):
        for pf in sorted({c.p_follow for c in cells}):
            axes[0, j].axhline(pf, color=PF_COLORS.get(pf), ls=":", lw=1)
    axes[0, 0].set_ylabel("p_f = E[α_f]  (dotted: P_follow)", fontsize=LABEL_PT)
    axes[1, 0].set_ylabel("p_e = E[α_e]  (dotted: P_error)", fontsize=LABEL_PT)
    for ax in axes.flat:
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(loc="lower left", fontsize=LEGEND_PT)
    _title(fig, f"Adaptive planner: mean beliefs over the task by P_follow (bands: 95% CI of the mean; {n_note})")
    return _save(fig, path)


def fig_cumulative(col: Collection, path: Path, n_note: str) -> Path | None:
    """cumulative_assigned_by_perror.png: subtasks assigned to the human over the task, per planner and P_follow."""
    cells = [c for c in _const(col) if c.trajectories is not None]
    if not cells:
        return None
    planners = [p for p in PLANNERS if any(c.planner == p for c in cells)]
    if not planners:  # e.g. a group of oracle cells only
        return None
    pfs = levels([(None, c.p_follow, c.p_error) for c in cells], 1, PF_LEVELS)
    fig, axes = _figure(len(planners), len(pfs), (4.2 * len(pfs), 3.1 * len(planners)), sharex=True, sharey=True)
    for i, p in enumerate(planners):
        for j, pf in enumerate(pfs):
            ax = axes[i, j]
            for c in sorted((c for c in cells if c.planner == p and c.p_follow == pf), key=lambda c: c.p_error):
                g = _grid_for(c, ("cum_assigned_to_human",))
                _band(ax, GRID, g["cum_assigned_to_human"], PE_COLORS.get(c.p_error), f"P_error {c.p_error:g}")
            ax.set_title(f"{PLANNER_LABEL[p]}, P_follow = {pf:g}", fontsize=PANEL_PT)
            ax.grid(alpha=0.3)
            if i == len(planners) - 1:
                ax.set_xlabel("normalised time t / t_end", fontsize=LABEL_PT)
            if j == 0:
                ax.set_ylabel("subtasks assigned\nto the human (count)", fontsize=LABEL_PT)
    axes[0, 0].legend(loc="upper left", fontsize=LEGEND_PT)
    _title(fig, f"Subtasks the robot assigned to the human so far, by P_error (mean; bands: 95% CI of the mean; "
                f"{n_note})")
    return _save(fig, path)


def fig_colors(col: Collection, path: Path, n_note: str) -> Path | None:
    """color_split.png: per block color, the mean correct placements of robot and human, per cell."""
    from matplotlib.patches import Patch

    from hrcsim.model import task

    cells = _const(col)
    if not cells or not all(f"n_robot_{c}" in cells[0].episodes for c in task.COLORS):
        return None
    planners = [p for p in PLANNERS if any(c.planner == p for c in cells)]
    keys = [(None, c.p_follow, c.p_error) for c in cells]
    pfs, pes = levels(keys, 1, PF_LEVELS), levels(keys, 2, PE_LEVELS)
    by = {(c.planner, c.p_follow, c.p_error): c.episodes for c in cells}
    fig, axes = _figure(len(pfs), len(pes), (4.4 * len(pes), 3.1 * len(pfs) + 0.6), sharey=True)
    w = 0.8 / max(1, len(planners))
    n_colors = len(task.COLORS)
    for i, pf in enumerate(pfs):
        for j, pe in enumerate(pes):
            ax = axes[i, j]
            ticks, labels = [], []
            for k, p in enumerate(planners):
                ep = by.get((p, pf, pe))
                if ep is None:
                    continue
                x = np.arange(n_colors) - 0.4 + w * (k + 0.5)
                robot = [ep[f"n_robot_{c}"].mean() for c in task.COLORS]
                human = [ep[f"n_human_{c}"].mean() for c in task.COLORS]
                cols = [BLOCK_COLORS[c] for c in task.COLORS]
                ax.bar(x, robot, w * 0.92, color=cols, edgecolor="k", lw=0.5)
                ax.bar(x, human, w * 0.92, bottom=robot, color=cols, alpha=0.35, edgecolor="k", lw=0.5, hatch="//")
                ticks += list(x)
                labels += [PLANNER_SHORT.get(p, p)] * n_colors
            # minor ticks name the planner of each bar, major ticks (further down) the block color
            ax.xaxis.remove_overlapping_locs = False  # the middle bar sits on its color's tick
            ax.set_xticks(ticks, labels, minor=True, fontsize=TICK_PT - 1)
            ax.set_xticks(np.arange(n_colors), task.COLORS, fontsize=TICK_PT)
            ax.tick_params(axis="x", which="major", length=0, pad=13)
            ax.tick_params(axis="x", which="minor", length=2, pad=2)
            ax.set_ylim(0, 5.4)
            ax.set_title(f"P_follow {pf:g}, P_error {pe:g}", fontsize=PANEL_PT)
            ax.grid(axis="y", alpha=0.3)
            if j == 0:
                ax.set_ylabel("correct placements\n(mean per episode)", fontsize=LABEL_PT)
    handles = [Patch(facecolor="0.5", edgecolor="k", label="robot (solid)"),
               Patch(facecolor="0.5", alpha=0.35, hatch="//", edgecolor="k", label="human (hatched)")]
    handles += [Patch(visible=False, label=f"{PLANNER_SHORT[p]} = {PLANNER_LABEL[p]}") for p in planners]
    fig.legend(handles=handles, loc="outside lower center", ncols=len(handles), fontsize=LEGEND_PT, frameon=False)
    _title(fig, f"Per-color split of the correct placements between robot and human, by planner ({n_note})")
    return _save(fig, path)


def fig_means(cells: dict, path: Path, n_note: str) -> Path | None:
    """table_means.png: the means of Tables III and IV with their 95% CI beside the paper's."""

    if not cells:
        return None
    keys = list(cells)
    pfs, pes = levels(keys, 1, PF_LEVELS), levels(keys, 2, PE_LEVELS)
    planners = [p for p in PLANNERS if any(k[0] == p for k in keys)]
    metrics = (("n_human_errors", "human errors per episode\n(mean; Table III)"),
               ("n_assigned_to_human", "subtasks assigned to the human\n(mean; Table IV)"))
    fig, axes = _figure(2, len(pfs), (4.2 * len(pfs), 6.6), sharex=True, sharey="row")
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
            ax.set_title(f"P_follow = {pf:g}", fontsize=PANEL_PT)
            ax.set_xticks(pes)
            ax.grid(alpha=0.3)
            if i == 1:
                ax.set_xlabel("P_error", fontsize=LABEL_PT)
            if j == 0:
                ax.set_ylabel(ylabel, fontsize=LABEL_PT)
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color=PLANNER_COLORS.get(p), lw=2, label=PLANNER_LABEL[p]) for p in planners]
    handles += [Line2D([], [], color="k", marker="o", ms=4, label="ours: mean, 95% CI"),
                Line2D([], [], color="k", marker="x", ls=":", lw=1, ms=6, label="the paper's (15 runs per cell)")]
    fig.legend(handles=handles, loc="outside lower center", ncols=len(handles), fontsize=LEGEND_PT, frameon=False)
    _title(fig, f"Tables III and IV: our means beside the paper's ({n_note})")
    return _save(fig, path)


def fig_drift(col: Collection, path: Path, n_note: str) -> Path | None:
    """drift_beliefs.png: each drifting human's beliefs and assignments beside its constant humans before / after."""

    drift = [c for c in col.cells if c.drift and c.planner == ADAPTIVE and c.trajectories is not None]
    if not drift:
        return None
    fig, axes = _figure(len(drift), 3, (13, 3.0 * len(drift) + 0.5), sharex=True)
    const = {(c.p_follow, c.p_error): c for c in col.cells
             if not c.drift and c.planner == ADAPTIVE and c.trajectories is not None}
    for i, c in enumerate(drift):
        d = (c.manifest.get("config") or {}).get("human", {}).get("drift", {})
        after = (d.get("p_follow") if d.get("p_follow") is not None else c.p_follow,
                 d.get("p_error") if d.get("p_error") is not None else c.p_error)
        refs = [("before", const.get((c.p_follow, c.p_error))),
                ("after", const.get((level(after[0]), level(after[1]))))]
        for k, (col_name, lab) in enumerate((("p_f", "p_f = E[α_f]"), ("p_e", "p_e = E[α_e]"),
                                             ("cum_assigned_to_human", "assigned to the human (count)"))):
            ax = axes[i, k]
            clip = (0, 1) if k < 2 else None
            _band(ax, GRID, _grid_for(c, (col_name,))[col_name], "#d62728", c.human, clip=clip)
            for (which, r), color in zip(refs, ("#7f7f7f", "#1f77b4")):
                if r is not None and r is not c:
                    _band(ax, GRID, _grid_for(r, (col_name,))[col_name], color,
                          f"constant {r.human} ({which})", ls="--", clip=clip)
            ax.set_ylabel(lab, fontsize=LABEL_PT)
            ax.grid(alpha=0.3)
            if k < 2:
                ax.set_ylim(-0.02, 1.02)
            if i == len(drift) - 1:
                ax.set_xlabel("normalised time t / t_end", fontsize=LABEL_PT)
        axes[i, 0].set_title(c.human, fontsize=PANEL_PT, loc="left")
        axes[i, 2].legend(fontsize=LEGEND_PT - 1, loc="upper left")
    _title(fig, f"Adaptive planner and drifting humans (drift at a fraction of correct placements; {n_note})")
    return _save(fig, path)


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
