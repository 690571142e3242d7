"""``code2022.md`` / ``code2022.csv``: a sim2022 group's cells against the 2022 code's own runs
(``hrcsim.paper.code2022``), per run and metric, and the band of the counts over the runs.

May import: ``hrcsim.paper.code2022``, ``hrcsim.paper.cells`` (the paper's means), ``hrcsim.tables``, ``report.common``.
"""
from __future__ import annotations

import pandas as pd

from hrcsim import tables
from hrcsim.paper import cells as paper_cells
from hrcsim.paper import code2022
from hrcsim.paper.report.common import PLANNER_LABEL, fmt

METRIC_WORD = {"n_human_errors": "errors", "n_assigned_to_human": "assigned"}
CLOCK_TEXT = {"wall": "its own clock (each wall second of solving is 15 simulated seconds)",
              "frozen": "a clock stopped while it solves (planning takes no simulated time, as in hrcsim)"}


def agreement_all(cells: dict, fixed_allocation: str, runs=None) -> tuple[pd.DataFrame, list]:
    """(every run's agreement rows, the runs)."""
    runs = code2022.runs() if runs is None else runs
    frames = [code2022.agreement(cells, r, fixed_allocation) for r in runs]
    frames = [f for f in frames if len(f)]
    return (pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()), runs


def _count_text(c: dict, name: str) -> str:
    k, n = c.get(name, (0, 0))
    return f"{k} of {n}" if n else "—"


def band_sentence(agree: pd.DataFrame) -> str | None:
    """"Agreement with the 2022 code: adaptive a-b of 18 ..., non-adaptive ..." over the runs; None if none."""
    if not len(agree):
        return None
    parts = []
    for name in ("adaptive", "non-adaptive"):
        per = [code2022.counts(agree[agree.run == r]).get(name) for r in agree.run.unique()]
        per = [p for p in per if p]
        if not per:
            continue
        ks, n = sorted(p[0] for p in per), per[0][1]
        rng = f"{ks[0]}" if ks[0] == ks[-1] else f"{ks[0]}-{ks[-1]}"
        parts.append(f"{name} {rng} of {n} cell means ({len(per)} run{'s' if len(per) > 1 else ''})")
    return ("Agreement with the 2022 code's own runs (difference within the combined 95% interval): "
            + "; ".join(parts) + " (code2022.md).")


def agreement_markdown(agree: pd.DataFrame, runs, fixed_allocation: str, head: str, world: list[str]) -> str:
    lines = ["# Our cells against the 2022 code's own runs", "", *world, head, "",
             "The 2022 simulator (`aslali/lead-follow-cobot-simulation`) run headless by "
             "`python -m benchmarks ref2022`, its MILPs solved by HiGHS (the authors used Gurobi); its "
             "finished episodes are the sample, those that crashed on its thread races are counted apart. "
             "A cell mean agrees when |ours - 2022| <= 1.96 sqrt(se^2 + se_2022^2). "
             f"This report's non-adaptive planners ran with `planner.fixed_allocation={fixed_allocation}`, so "
             + {"reference_pe": "they are compared with the 2022 non-adaptive block at p_e = 0 and 0.35 "
                                "(the two planners as the paper describes them).",
                "reference": "both are compared with the 2022 non-adaptive block as written (its error "
                             "term times 0, the same model as the block at p_e = 0).",
                }.get(fixed_allocation, "they have no 2022 counterpart; only the adaptive cells are compared."),
             ""]
    s = band_sentence(agree)
    lines += [f"**{s}**" if s else "**No 2022 run holds a cell of this report.**", "", "## Runs", ""]
    rows = []
    for r in runs:
        sub = agree[agree.run == r.label] if len(agree) else agree
        c = code2022.counts(sub) if len(sub) else {}
        e = r.episodes
        rows.append([r.label, r.meta.get("commit", "?")[:12], r.machine(), CLOCK_TEXT.get(r.solve_clock, r.solve_clock),
                     ", ".join(sorted(e.planner.unique())), f"{int((e.status == 'done').sum())} / {len(e)}",
                     _count_text(c, "adaptive"), _count_text(c, "non-adaptive")])
    lines.append(tables.markdown(pd.DataFrame(rows, columns=[
        "run", "2022 commit", "machine", "clock", "variants", "finished / run", "adaptive agree",
        "non-adaptive agree"])))
    if len(agree):
        lines += ["", "## Cell means that do not agree", ""]
        bad = agree[~agree.agree]
        lines.append(tables.markdown(_table(bad)) if len(bad) else "None.")
        lines += ["", "## Every cell", "", tables.markdown(_table(agree))]
    paper = {"n_human_errors": paper_cells.PAPER_ERRORS, "n_assigned_to_human": paper_cells.PAPER_ASSIGNED}
    res = [x for x in (code2022.resemblance(r, paper, paper_cells.PAPER_PLANNER_ORDER) for r in runs) if len(x)]
    if res:
        res = pd.concat(res, ignore_index=True)
        lines += ["", "## Which 2022 non-adaptive variant the paper's columns resemble", "",
                  "Summed z^2 of the paper's means against each 2022 variant's (z = (paper - 2022) / se_2022, "
                  "over the cells and both metrics; smaller is closer; about n expected if the paper's column "
                  "were drawn from that variant, ignoring the paper's own noise of 15 runs a cell).", ""]
        rows = [[r.run, PLANNER_LABEL.get(r.paper_column, r.paper_column), r.variant_2022, f"{r.z2:.0f}", str(r.n)]
                for _, r in res.iterrows()]
        lines.append(tables.markdown(pd.DataFrame(rows, columns=["run", "paper column", "2022 variant",
                                                                 "summed z^2", "n"])))
    return "\n".join(lines) + "\n"


def _table(df: pd.DataFrame) -> pd.DataFrame:
    rows = [[r.run, PLANNER_LABEL.get(r.planner, r.planner), f"{r.p_follow:g}", f"{r.p_error:g}",
             METRIC_WORD.get(r.metric, r.metric), f"{fmt(r['mean'])} ± {fmt(r.se)} ({r.n})",
             f"{fmt(r.mean_2022)} ± {fmt(r.se_2022)} ({r.n_2022}; {r.not_finished_2022} not finished)",
             f"{r['diff']:+.2f}", fmt(r.half_width), "✓" if r.agree else "✗"] for _, r in df.iterrows()]
    return pd.DataFrame(rows, columns=["run", "planner", "P_follow", "P_error", "metric", "ours: mean ± se (N)",
                                       "2022: mean ± se (N)", "difference", "95% half-width", "agree"])
