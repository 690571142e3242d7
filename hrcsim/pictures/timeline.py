"""One episode's timeline as a Gantt chart: who did which subtask when.

Rows, top to bottom: the human's tablet decisions (H2 assignments to the
robot, a wrong colour named in red; H6 rejections), the human's actions, the
red light (the robot at the shared area or, with mjx dynamics, passing
through its zone there), the robot's actions, and the robot's decisions (R2
assignments to the human, R6 rejections). Physical actions are bars coloured
by the block carried; a wrong block placed (an error) is cross-hatched with a
red edge; a return of a wrong block (a correction, R3 or H3) is striped with
a dark edge.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from hrcsim.model import task  # noqa: E402
from hrcsim.model.state import AGENT_HUMAN, AGENT_ROBOT, R_ASSIGN, R_REJECT  # noqa: E402

BLOCK_RGB = {"green": "#3a9d4a", "orange": "#f08c1e", "pink": "#e75fa8", "blue": "#3b6fd6"}
ROW_Y = {AGENT_HUMAN: 1.0, AGENT_ROBOT: 0.0}
LANE_Y = {AGENT_HUMAN: 1.5, AGENT_ROBOT: -0.5}  # decisions (assignments, rejections)
LIGHT_Y = 0.5
BAR_HEIGHT = 0.6
ERROR_EDGE = "#d00000"
RETURN_EDGE = "#3a1d00"
MARK = {  # (agent, act) -> (marker, colour, legend label)
    (AGENT_ROBOT, R_ASSIGN): ("v", "purple", "R2 robot assigns a spot to the human"),
    (AGENT_ROBOT, R_REJECT): ("X", "black", "R6 robot rejects a wrong H2"),
    (AGENT_HUMAN, task.H_ASSIGN): ("^", "teal", "H2 human assigns a spot to the robot"),
    (AGENT_HUMAN, task.H_REJECT): ("X", "gray", "H6 human rejects an R2"),
}
WRONG_ASSIGN = ("^", ERROR_EDGE, "H2 naming a wrong colour (error)")
NAMES = {
    (AGENT_HUMAN, task.H_DO): "H1", (AGENT_HUMAN, task.H_ASSIGN): "H2", (AGENT_HUMAN, task.H_RETURN): "H3",
    (AGENT_HUMAN, task.H_DO_ASSIGNED): "H4", (AGENT_HUMAN, task.H_REJECT): "H6",
    (AGENT_ROBOT, task.R_DO): "R1", (AGENT_ROBOT, R_ASSIGN): "R2", (AGENT_ROBOT, task.R_RETURN): "R3",
    (AGENT_ROBOT, task.R_DO_ASSIGNED): "R4", (AGENT_ROBOT, R_REJECT): "R6",
}


def label(agent: int, act: int) -> str:
    return NAMES.get((int(agent), int(act)), "?")


def _is_return(a) -> bool:
    return (a.agent == AGENT_HUMAN and a.act == task.H_RETURN) or (a.agent == AGENT_ROBOT and a.act == task.R_RETURN)


def _is_tablet(a) -> bool:
    return a.agent == AGENT_HUMAN and a.act in (task.H_ASSIGN, task.H_REJECT)


def gantt(actions: pd.DataFrame, title: str, path) -> None:
    """Write the Gantt chart of one episode's actions to a PNG."""
    fig, ax = plt.subplots(figsize=(14, 3.9))
    t_max = float(actions.t_end.max()) if len(actions) else 1.0
    min_label_w = 0.018 * max(t_max, 1.0)  # narrower bars get no text
    physical = actions[(actions.t_end > actions.t_start)]
    for a in physical.itertuples():
        if _is_tablet(a):
            continue
        y = ROW_Y[a.agent]
        color = BLOCK_RGB[task.COLORS[a.color]] if a.color >= 0 else "#999999"
        wrong_place = bool(a.wrong) and not _is_return(a)
        hatch = "xxx" if wrong_place else ("///" if _is_return(a) else None)
        edge = ERROR_EDGE if wrong_place else (RETURN_EDGE if _is_return(a) else "black")
        lw = 1.6 if (wrong_place or _is_return(a)) else 0.5
        ax.broken_barh([(a.t_start, a.t_end - a.t_start)], (y - BAR_HEIGHT / 2, BAR_HEIGHT),
                       facecolors=color, edgecolors=edge, linewidth=lw, hatch=hatch)
        if a.t_end - a.t_start >= min_label_w:
            ax.text((a.t_start + a.t_end) / 2, y, f"{label(a.agent, a.act)}\n{a.spot}", ha="center",
                    va="center", fontsize=6, bbox=dict(boxstyle="square,pad=0.1", fc="white", ec="none", alpha=0.7))
        if a.agent == AGENT_ROBOT:
            # The shared-area stay and (mjx) the pass through the zone when driving off or arriving.
            for s0, s1 in ((a.sa_start, a.sa_end), (getattr(a, "pass_start", np.nan), getattr(a, "pass_end", np.nan))):
                if np.isfinite(s0) and np.isfinite(s1) and s1 > s0:
                    ax.broken_barh([(s0, s1 - s0)], (LIGHT_Y - 0.06, 0.12), facecolors="red")
    decisions = actions[[(int(ag), int(ac)) in MARK for ag, ac in zip(actions.agent, actions.act)]]
    stagger = {}
    for a in decisions.sort_values("t_start").itertuples():
        marker, color, _ = MARK[(int(a.agent), int(a.act))]
        if a.agent == AGENT_HUMAN and a.act == task.H_ASSIGN and a.wrong:
            marker, color, _ = WRONG_ASSIGN
        y = LANE_Y[a.agent]
        ax.plot(a.t_start, y, marker, color=color, ms=6, mec="black", mew=0.4)
        # Spot numbers of decisions at the same moment are stacked, not overprinted.
        key = (a.agent, round(float(a.t_start) / min_label_w))
        n = stagger.get(key, 0)
        stagger[key] = n + 1
        dy = (0.16 + 0.13 * n) * (1 if a.agent == AGENT_HUMAN else -1)
        ax.text(a.t_start, y + dy, str(a.spot), fontsize=5.5, ha="center", va="center", color=color)
    ax.set_yticks([LANE_Y[AGENT_ROBOT], 0, LIGHT_Y, 1, LANE_Y[AGENT_HUMAN]],
                  ["robot's R2 / R6", "robot", "red light", "human", "human's H2 / H6"], fontsize=8)
    ax.set_ylim(-1.15, 2.15)
    ax.set_xlim(-0.01 * t_max, 1.01 * t_max)
    ax.set_xlabel("time (s)")
    ax.set_title(title, fontsize=9)
    handles = [Patch(facecolor=c, edgecolor="black", label=n) for n, c in BLOCK_RGB.items()]
    handles += [
        Patch(facecolor="white", edgecolor=ERROR_EDGE, lw=1.6, hatch="xxx", label="wrong block placed (error)"),
        Patch(facecolor="white", edgecolor=RETURN_EDGE, lw=1.6, hatch="///", label="wrong block returned (correction)"),
        Patch(facecolor="red", label="red light (robot at shared area)"),
    ]
    handles += [Line2D([], [], marker=m, color=c, mec="black", mew=0.4, ls="", label=lab)
                for m, c, lab in MARK.values()]
    handles.append(Line2D([], [], marker=WRONG_ASSIGN[0], color=WRONG_ASSIGN[1], mec="black", mew=0.4, ls="",
                          label=WRONG_ASSIGN[2]))
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=6, fontsize=7, frameon=False)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def beliefs(trajectories: pd.DataFrame, episode, path) -> None:
    """p_f and p_e the planner used at each robot decision, and the cumulative R2 count."""
    fig, ax = plt.subplots(figsize=(7, 3.2))
    t = trajectories.t.to_numpy()
    ax.step(t, trajectories.p_f, where="post", label="p_f (following preference)")
    ax.step(t, trajectories.p_e, where="post", label="p_e (error-proneness)")
    ax.set_ylim(0, 1)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("belief mean")
    ax2 = ax.twinx()
    ax2.step(t, trajectories.cum_assigned_to_human, where="post", color="gray", ls=":", label="assigned to human")
    ax2.set_ylabel("subtasks assigned to the human")
    title = f"true p_follow {episode.p_follow}, p_error {episode.p_error}"
    t_drift = float(getattr(episode, "t_drift", np.nan))
    if np.isfinite(t_drift):  # human.drift: the true values change here
        after = ", ".join(f"{k} {v:g}" for k, v in (("p_follow", episode.p_follow_after),
                                                    ("p_error", episode.p_error_after)) if np.isfinite(v))
        ax.axvline(t_drift, color="crimson", lw=1, ls="--", label=f"drift at {t_drift:.0f} s: {after}")
        title += f"; from {t_drift:.0f} s {after}"
    lines = ax.get_legend_handles_labels()
    lines2 = ax2.get_legend_handles_labels()
    ax.legend(lines[0] + lines2[0], lines[1] + lines2[1], fontsize=7, loc="upper left")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
