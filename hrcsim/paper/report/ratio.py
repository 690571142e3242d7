"""The time-ratio view of a folder whose groups differ in ``scenario.robot_time_ratio``: each of the
paper's findings and the paper-match counts at each ratio (``findings_by_time_ratio.md``), and its
figure (``figures/findings_by_time_ratio.png``).

May import: ``hrcsim.tables``, ``hrcsim.paper.sweep`` (file names), the report's ``common``,
``collect``, ``match``, ``findings`` and ``figures`` (colors).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from hrcsim import tables
from hrcsim.paper import sweep
from hrcsim.paper.report.collect import (RATIO_KEY, Collection, Group, canon, sort_value, value_text, world_block,
                                         world_options)
from hrcsim.paper.report.common import (GROUP_DIR, METRIC_SHORT, PE_LEVELS, PLANNER_LABEL, PLANNERS, fmt, n_note,
                                        verdict)
from hrcsim.paper.report.figures import DPI, PLANNER_COLORS
from hrcsim.paper.report.findings import FINDING_SHORT, FOLLOWER, LEADER, cell_mean
from hrcsim.paper.report.match import match_counts, paper_value

HIGH_ERROR = PE_LEVELS[-1]  # the P_error of the means shown against the ratio
RATIO_PANEL = [(p, pf, HIGH_ERROR) for p in PLANNERS for pf in (LEADER, FOLLOWER)]
VERDICT_COLORS = {True: "#4daf4a", False: "#e41a1c", None: "#bdbdbd"}
VERDICT_SHORT = {True: "reproduced", False: "not reproduced", None: "not testable"}
STEM_CHARS = 60  # the longest file-name suffix of a series


def ratio_series(groups: list[Group]) -> list[tuple[str, list[Group]]]:
    """Groups that differ only in scenario.robot_time_ratio, as series (label of what else they share,
    groups in the order of the ratio); none when the ratio does not vary."""
    if len({canon(g.ratio) for g in groups}) < 2:
        return []
    by: dict = {}
    for g in groups:
        rest = tuple((k, v) for k, v in g.key if k != RATIO_KEY)
        by.setdefault(rest, []).append(g)
    out = []
    for gs in by.values():
        if len({canon(g.ratio) for g in gs}) < 2:
            continue
        gs = sorted(gs, key=lambda g: sort_value(g.ratio))
        label = ", ".join(f"{name}={v}" for k, name, v in gs[0].parts if k != RATIO_KEY)
        out.append((label, gs))
    return out


def _ratio_text(r) -> str:
    """A ratio as a column head: "own" for the world's own times."""
    return "own" if r is None else value_text(r)


def ratio_markdown(label: str, gs: list[Group], results: dict) -> str:
    """findings_by_time_ratio.md of one series: each finding and count per ratio, then the means at HIGH_ERROR."""
    opts = world_options([c for g in gs for c in g.cells])
    opts.pop(RATIO_KEY, None)
    world = world_block(opts)
    world = [ln for ln in world if "robot_time_ratio" not in ln]
    cols = [f"ratio {_ratio_text(g.ratio)}" for g in gs]
    lines = ["# The paper's findings against the robot/human time ratio", "",
             (f"Groups sharing `{label}`, one per value of " if label else "One group per value of ")
             + "`scenario.robot_time_ratio` (robot times scaled so that total robot time / total human time "
             "equals it; `own`: the world's own times). Each column is a group's report under "
             f"`{GROUP_DIR}/<group>/`.", "", *world]
    rows = [[name, *(verdict(results[g.key]["findings"][i][0]).strip("*") for g in gs)]
            for i, name in enumerate(FINDING_SHORT)]
    rows += [[f"paper means inside our 15-run interval ({short})",
              *("{} of {}".format(*match_counts(results[g.key]["match"])[short]) for g in gs)]
             for short in (*METRIC_SHORT.values(), "total")]
    lines.append(tables.markdown(pd.DataFrame(rows, columns=["finding", *cols])))
    lines += ["", f"## Means at P_error {HIGH_ERROR:g}", "",
              "Ours per ratio; the paper's mean (its own world and timing) in the last column.", ""]
    rows = []
    for metric, short in METRIC_SHORT.items():
        for p, pf, pe in RATIO_PANEL:
            vals = [cell_mean(results[g.key]["cells"], (p, pf, pe), metric) for g in gs]
            if all(v is None for v in vals):
                continue
            pv = paper_value(metric, p, pf, pe)
            rows.append([short, PLANNER_LABEL[p], f"{pf:g}", *(fmt(v) for v in vals),
                         "—" if pv is None else f"{pv:g}"])
    lines.append(tables.markdown(pd.DataFrame(rows, columns=["metric", "planner", "P_follow", *cols, "paper"])))
    return "\n".join(lines) + "\n"


def fig_findings_by_ratio(label: str, gs: list[Group], results: dict, path: Path) -> Path:
    """Left: each finding's verdict per ratio; right: the means of RATIO_PANEL per ratio beside the paper's."""
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch, Rectangle

    cols = [_ratio_text(g.ratio) for g in gs]
    nf = len(FINDING_SHORT)
    fig = plt.figure(figsize=(13.5, 5.6))
    gsp = fig.add_gridspec(2, 2, width_ratios=(1.45, 1.0), hspace=0.42, wspace=0.28,
                           left=0.25, right=0.985, top=0.86, bottom=0.2)
    ax = fig.add_subplot(gsp[:, 0])
    for j, g in enumerate(gs):
        for i, (ok, _) in enumerate(results[g.key]["findings"]):
            ax.add_patch(Rectangle((j, i), 1, 1, facecolor=VERDICT_COLORS[ok], edgecolor="white", lw=2))
            ax.text(j + 0.5, i + 0.5, {True: "yes", False: "no", None: "n/t"}[ok], ha="center", va="center",
                    fontsize=8, color="white" if ok is not None else "black")
    ax.set_xlim(0, len(gs))
    ax.set_ylim(nf, 0)
    ax.set_xticks(np.arange(len(gs)) + 0.5)
    ax.set_xticklabels(cols, fontsize=9)
    ax.set_yticks(np.arange(nf) + 0.5)
    ax.set_yticklabels(FINDING_SHORT, fontsize=8)
    ax.set_xlabel("robot_time_ratio (total robot time / total human time)", fontsize=9)
    ax.tick_params(length=0)
    for sp in ax.spines.values():
        sp.set_visible(False)
    inside = ["{}/{}".format(*match_counts(results[g.key]["match"])["total"]) for g in gs]
    for j, t in enumerate(inside):
        ax.text(j + 0.5, -0.12, t, ha="center", va="bottom", fontsize=7)
    ax.text(-0.02, -0.12, "paper means in 15-run interval:", ha="right", va="bottom", fontsize=7,
            transform=ax.get_yaxis_transform())
    ax.legend(handles=[Patch(facecolor=VERDICT_COLORS[k], label=v) for k, v in VERDICT_SHORT.items()],
              loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=3, fontsize=8, frameon=False)
    x = np.arange(len(gs))
    styles = {LEADER: "-", FOLLOWER: "--"}
    short = {"nonadaptive_e0": "N0", "nonadaptive_e035": "N.35", "adaptive": "A"}
    for r, (metric, ylabel) in enumerate((("n_human_errors", "mean errors"), ("n_assigned_to_human",
                                                                              "mean assigned to human"))):
        a2 = fig.add_subplot(gsp[r, 1])
        for p, pf, pe in RATIO_PANEL:
            vals = [cell_mean(results[g.key]["cells"], (p, pf, pe), metric) for g in gs]
            y = np.array([np.nan if v is None else v for v in vals])
            if np.isfinite(y).any():
                a2.plot(x, y, color=PLANNER_COLORS.get(p), ls=styles[pf], marker="o", ms=3.5, lw=1.4,
                        label=f"{short[p]}, P_follow {pf:g}")
            pv = paper_value(metric, p, pf, pe)
            if pv is not None:
                a2.plot([len(gs) + 0.4], [pv], color=PLANNER_COLORS.get(p), marker="x" if pf == LEADER else "+",
                        ms=6, ls="none")
        a2.set_xticks([*x, len(gs) + 0.4])
        a2.set_xticklabels([*cols, "paper"], fontsize=8)
        a2.set_ylabel(ylabel, fontsize=8)
        a2.tick_params(labelsize=8)
        a2.grid(alpha=0.3)
        a2.set_title(f"{ylabel}, P_error {HIGH_ERROR:g}", fontsize=9)
        if r == 1:
            a2.set_xlabel("robot_time_ratio", fontsize=8)
            a2.legend(fontsize=7, ncol=3, loc="upper center", bbox_to_anchor=(0.5, -0.3), frameon=False,
                      handlelength=2.6, columnspacing=1.0)
    note = n_note([c for g in gs for c in g.cells])
    fig.suptitle("The paper's five findings against the robot/human time ratio"
                 + (f" ({label})" if label else "") + f"; {note}\nright: A = adaptive, N0 / N.35 = non-adaptive "
                 "α_e = 0 / 0.35; x / + at 'paper': the paper's means "
                 f"(P_follow {LEADER:g} / {FOLLOWER:g})", fontsize=9.5)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def ratio_view(col: Collection, results: dict, out: Path, figures: bool = True) -> dict:
    """findings_by_time_ratio.md (and figures/findings_by_time_ratio.png): each finding at each ratio."""
    written = {}
    series = ratio_series(col.groups)
    for label, gs in series:
        stem = "findings_by_time_ratio" + ("" if len(series) == 1 else "_" + sweep._sanitize(label)[:STEM_CHARS])
        (out / f"{stem}.md").write_text(ratio_markdown(label, gs, results))
        written[f"{stem}.md"] = out / f"{stem}.md"
        if figures:
            (out / "figures").mkdir(exist_ok=True)
            written[f"figures/{stem}.png"] = fig_findings_by_ratio(label, gs, results, out / "figures" / f"{stem}.png")
    return written
