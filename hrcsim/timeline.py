"""One episode's timeline as a Gantt chart: who did which subtask when.

Bars are physical actions colored by the block carried; wrong blocks are
hatched; robot assignments (R2) and rejections (R6), the human's
assignments (H2) and the red-light intervals are marked.
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.patches import Patch  # noqa: E402

from hrcsim import task  # noqa: E402
from hrcsim.engine import AGENT_HUMAN, AGENT_ROBOT, R_ASSIGN, R_REJECT  # noqa: E402

BLOCK_RGB = {"green": "#3a9d4a", "orange": "#f08c1e", "pink": "#e75fa8", "blue": "#3b6fd6"}
ROW_Y = {AGENT_HUMAN: 1.0, AGENT_ROBOT: 0.0}
BAR_HEIGHT = 0.6
NAMES = {
    (AGENT_HUMAN, task.H_DO): "H1", (AGENT_HUMAN, task.H_ASSIGN): "H2", (AGENT_HUMAN, task.H_RETURN): "H3",
    (AGENT_HUMAN, task.H_DO_ASSIGNED): "H4", (AGENT_HUMAN, task.H_REJECT): "H6",
    (AGENT_ROBOT, task.R_DO): "R1", (AGENT_ROBOT, R_ASSIGN): "R2", (AGENT_ROBOT, task.R_RETURN): "R3",
    (AGENT_ROBOT, task.R_DO_ASSIGNED): "R4", (AGENT_ROBOT, R_REJECT): "R6",
}


def label(agent: int, act: int) -> str:
    return NAMES.get((int(agent), int(act)), "?")


def gantt(actions: pd.DataFrame, title: str, path) -> None:
    """Write the Gantt chart of one episode's actions to a PNG."""
    fig, ax = plt.subplots(figsize=(14, 3.4))
    physical = actions[actions.t_end > actions.t_start]
    for a in physical.itertuples():
        y = ROW_Y[a.agent]
        color = BLOCK_RGB[task.COLORS[a.color]] if a.color >= 0 else "#999999"
        if a.agent == AGENT_HUMAN and a.act in (task.H_ASSIGN, task.H_REJECT):
            color = "#dddddd"
        ax.broken_barh(
            [(a.t_start, a.t_end - a.t_start)], (y - BAR_HEIGHT / 2, BAR_HEIGHT),
            facecolors=color, edgecolors="black", linewidth=0.5, hatch="xxx" if a.wrong else None,
        )
        ax.text((a.t_start + a.t_end) / 2, y, f"{label(a.agent, a.act)}\n{a.spot}", ha="center", va="center",
                fontsize=6)
        if a.agent == AGENT_ROBOT and np.isfinite(a.sa_start):
            ax.broken_barh([(a.sa_start, a.sa_end - a.sa_start)], (0.5 - 0.05, 0.1), facecolors="red")
    instant = actions[(actions.agent == AGENT_ROBOT) & actions.act.isin([R_ASSIGN, R_REJECT])]
    for a in instant.itertuples():
        marker = "v" if a.act == R_ASSIGN else "x"
        ax.plot(a.t_start, 0.5 + 0.2, marker, color="purple" if a.act == R_ASSIGN else "black", ms=5)
        ax.text(a.t_start, 0.5 + 0.3, str(a.spot), fontsize=5, ha="center")
    ax.set_yticks([0, 1], ["robot", "human"])
    ax.set_ylim(-0.6, 1.6)
    ax.set_xlabel("time (s)")
    ax.set_title(title, fontsize=9)
    handles = [Patch(facecolor=c, label=n) for n, c in BLOCK_RGB.items()]
    handles += [
        Patch(facecolor="white", edgecolor="black", hatch="xxx", label="wrong block"),
        Patch(facecolor="red", label="red light (robot at shared area)"),
        plt.Line2D([], [], marker="v", color="purple", ls="", label="R2 assign to human"),
        plt.Line2D([], [], marker="x", color="black", ls="", label="R6 reject"),
    ]
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.3), ncol=8, fontsize=7, frameon=False)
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
    lines = ax.get_legend_handles_labels()
    lines2 = ax2.get_legend_handles_labels()
    ax.legend(lines[0] + lines2[0], lines[1] + lines2[1], fontsize=7, loc="upper left")
    ax.set_title(f"true p_follow {episode.p_follow}, p_error {episode.p_error}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
