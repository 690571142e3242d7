"""``build``: the whole report of a sweep folder, one group's files (``report_group``) into the folder
itself or, for several groups, into ``groups/<group>/`` with an index of them at the top, the
time-ratio view, and always ``cells.md`` / ``cells.csv``.

May import: every other module of the report, ``hrcsim.tables``; never the app or CLI (they call
``build`` and catch ``ReportError``).
"""
from __future__ import annotations

import shutil
from pathlib import Path

import pandas as pd

from hrcsim import tables
from hrcsim.paper.report import figures as figs
from hrcsim.paper.report.agreement import agreement_all, agreement_markdown, band_sentence
from hrcsim.paper.report.collect import (RATIO_KEY, Collection, Group, collect, effective_values, sub_collection,
                                         table_cells, world_block, world_options, world_sentence)
from hrcsim.paper.report.common import GROUP_DIR, METRIC_SHORT, ORACLE, ReportError, n_note, small_n_note, verdict
from hrcsim.paper.report.findings import FINDING_SHORT, findings, findings_markdown
from hrcsim.paper.report.match import PAPER_N, MATCH_NOTE, match_counts, paper_match, paper_match_markdown
from hrcsim.paper.report.ratio import ratio_view
from hrcsim.paper.report import regret
from hrcsim.paper.report.tables import TABLES, cells_markdown, cells_table, table_latex, table_markdown

# What a one-group report writes at the top that a report of several groups writes per group only.
PER_GROUP_ONLY = (*(f"{name}.tex" for name in TABLES), *(f"{name}_tests.csv" for name in TABLES),
                  *(f"figures/{f}" for f in figs.FIGURES))
REPORT_SUFFIXES = (".md", ".csv", ".tex", ".png")  # what a report writes: a folder of nothing else may go
N_REASONS = 5  # folders left out named in the error of a folder with no finished cell


def _head(col: Collection, g: Group | None = None) -> str:
    """The line under each title: episodes per cell, cells, folder, group and sweep wall time."""
    wall = (col.sweep or {}).get("wall_s")
    small = small_n_note(col.cells)
    return (f"{n_note(col.cells)} (paper: {PAPER_N}). {len(col.cells)} cells from `{col.root}`"
            + (f", group `{g.label}`" if g is not None and g.label else "")
            + (f"; sweep wall time {wall} s" if wall is not None else "") + "." + (f" **{small}**" if small else ""))


def report_group(col: Collection, g: Group, out: Path, figures: bool = True) -> dict:
    """Tables, the paper match, findings and figures of one group's cells, written into ``out``."""
    sub = sub_collection(col, g)
    out.mkdir(parents=True, exist_ok=True)
    written = {}
    tcells, pooled = table_cells(sub)
    head = _head(sub, g)
    opts = world_options(g.cells)
    world = world_block(opts)
    if g.label:
        world = [f"**Group `{g.label}`**: one of several groups in this folder; its cells are never pooled with "
                 "another group's.", ""] + world
    cmps = {}
    for name, (metric, title) in TABLES.items():
        md, cmp = table_markdown(tcells, pooled, metric, title, head, world)
        cmps[metric] = cmp
        (out / f"{name}.md").write_text(md)
        (out / f"{name}.tex").write_text(table_latex(tcells, cmp, metric, title, name))
        written[f"{name}.md"] = out / f"{name}.md"
        written[f"{name}.tex"] = out / f"{name}.tex"
        if len(cmp):
            cmp.to_csv(out / f"{name}_tests.csv", index=False)
    match = paper_match(tcells)
    match.to_csv(out / "paper_match.csv", index=False)
    (out / "paper_match.md").write_text(paper_match_markdown(match, head, world))
    written["paper_match.md"], written["paper_match.csv"] = out / "paper_match.md", out / "paper_match.csv"
    band = None
    fixed = effective_values(g.cells, "planner.fixed_allocation")
    own_times = opts.get(RATIO_KEY, [None]) == [None]  # rescaled robot times are no longer the 2022 world's
    if opts.get("scenario.name") == ["sim2022"] and own_times and len(fixed) == 1:
        agree, runs = agreement_all(tcells, str(fixed[0]))
        if runs:
            agree.to_csv(out / "code2022.csv", index=False)
            (out / "code2022.md").write_text(agreement_markdown(agree, runs, str(fixed[0]), head, world))
            written["code2022.md"], written["code2022.csv"] = out / "code2022.md", out / "code2022.csv"
            band = band_sentence(agree)
    fl = findings(tcells, cmps["n_human_errors"], cmps["n_assigned_to_human"])
    (out / "findings.md").write_text(findings_markdown(fl, world, head, world_sentence(opts), match,
                                                       len(col.skipped), band))
    written["findings.md"] = out / "findings.md"
    if figures:
        written.update(figs.write_figures(sub, tcells, out / "figures", n_note(sub.cells)))
    return {"written": written, "findings": fl, "match": match, "cells": tcells, "options": opts, "code2022": band}


def _groups_index(col: Collection, results: dict, out: Path) -> dict:
    """The top-level files of a folder of several groups: where each group's report is, and a summary."""
    written = {}
    varying = sorted({part.split("=")[0] for g in col.groups for part in g.label.split(", ") if g.label})
    intro = [f"This folder holds {len(col.groups)} groups of cells whose configs differ in more than the seed "
             f"({', '.join(f'`{k}`' for k in varying)}). Each group is reported on its own under "
             f"`{GROUP_DIR}/<group>/`; no table cell pools cells of two groups.", ""]
    for name, (metric, title) in TABLES.items():
        rows = []
        for g in col.groups:
            c = match_counts(results[g.key]["match"])[METRIC_SHORT[metric]]
            rows.append([g.label, g.world, f"{c[0]} of {c[1]}", f"{GROUP_DIR}/{g.slug}/{name}.md"])
        table = tables.markdown(pd.DataFrame(rows, columns=[
            "group", "world", "paper means inside our 15-run interval", "table"]))
        (out / f"{name}.md").write_text("\n".join([f"# {title}, per group", "", *intro, table]) + "\n")
        written[f"{name}.md"] = out / f"{name}.md"
    rows = []
    for g in col.groups:
        r = results[g.key]
        c = match_counts(r["match"])["total"]
        rows.append([g.label, g.world, *(verdict(ok) for ok, _ in r["findings"]), f"{c[0]} of {c[1]}",
                     f"{GROUP_DIR}/{g.slug}/findings.md"])
    lines = ["# The paper's qualitative findings, per group", "", *intro, tables.markdown(pd.DataFrame(
        rows, columns=["group", "world", *FINDING_SHORT, "paper means inside", "findings"]))]
    for g in col.groups:
        r = results[g.key]
        lines += ["", f"## Group `{g.label}`", "", *world_block(r["options"]), world_sentence(r["options"]), ""]
        lines += [f"{i}. {verdict(ok)}: {FINDING_SHORT[i - 1].split('. ', 1)[1]}"
                  for i, (ok, _) in enumerate(r["findings"], 1)]
    if col.skipped:
        lines += ["", f"Left out: {len(col.skipped)} folder(s) without a verified manifest (see cells.md)."]
    (out / "findings.md").write_text("\n".join(lines) + "\n")
    written["findings.md"] = out / "findings.md"
    frames = []
    for g in col.groups:
        m = results[g.key]["match"].copy()
        m.insert(0, "group", g.label)
        frames.append(m)
    pd.concat(frames, ignore_index=True).to_csv(out / "paper_match.csv", index=False)
    rows = []
    for g in col.groups:
        c = match_counts(results[g.key]["match"])
        rows.append([g.label, g.world, *(f"{c[k][0]} of {c[k][1]}" for k in (*METRIC_SHORT.values(), "total")),
                     f"{GROUP_DIR}/{g.slug}/paper_match.md"])
    table = tables.markdown(pd.DataFrame(rows, columns=[
        "group", "world", "inside / compared: errors", "assigned", "total", "details"]))
    (out / "paper_match.md").write_text("\n".join([
        "# Our cells against the paper's means, per group", "", *intro, MATCH_NOTE, "", table]) + "\n")
    written["paper_match.md"], written["paper_match.csv"] = out / "paper_match.md", out / "paper_match.csv"
    for rel in PER_GROUP_ONLY:  # a one-group report's files of an earlier run would now mislead
        (out / rel).unlink(missing_ok=True)
    return written


def _only_report_files(d: Path) -> bool:
    """Whether a folder holds nothing but what a report writes (so it may be removed)."""
    return all(f.is_dir() or f.suffix in REPORT_SUFFIXES for f in d.rglob("*"))


def build(root, out=None, figures: bool = True) -> dict:
    """Write the report of the sweep folder ``root``; returns {"written": {what: path}, "findings":
    [(reproduced?, text)], "collection": Collection, "groups": {group label: its results}}.

    One group (every cell's config equal but for the human, the planner and the seed): the tables,
    paper match, findings and figures go into ``out`` (default ``root``). Several groups: each group's
    go into ``out/groups/<group>/``, and ``out`` gets an index of them (and, when the groups differ in
    ``scenario.robot_time_ratio``, the findings against the ratio). Raises ReportError when ``root``
    is not a folder or holds no finished cell."""
    import matplotlib

    matplotlib.use("Agg")
    col = collect(root)
    if not col.cells:
        why = "; ".join(f"{f}: {r}" for f, r in col.skipped[:N_REASONS])
        raise ReportError(f"{root}: no finished cell (no verified manifest.json)" + (f" — {why}" if why else ""))
    out = Path(out) if out else Path(root)
    out.mkdir(parents=True, exist_ok=True)
    written = {}
    results = {}
    if len(col.groups) == 1:
        g = col.groups[0]
        results[g.key] = report_group(col, g, out, figures)
        written.update(results[g.key]["written"])
    else:
        gd = out / GROUP_DIR
        if gd.is_dir():  # groups of an earlier report that this folder no longer has
            keep = {g.slug for g in col.groups}
            for d in gd.iterdir():
                if d.is_dir() and d.name not in keep and _only_report_files(d):
                    shutil.rmtree(d)
        for g in col.groups:
            results[g.key] = report_group(col, g, gd / g.slug, figures)
            written.update({f"{GROUP_DIR}/{g.slug}/{k}": v for k, v in results[g.key]["written"].items()})
        written.update(_groups_index(col, results, out))
        written.update(ratio_view(col, results, out, figures))
    if any(c.planner == ORACLE for c in col.cells):
        rt = regret.regret_table(col)
        rt.to_csv(out / "regret.csv", index=False)
        (out / "regret.md").write_text(regret.regret_markdown(col, rt))
        written["regret.md"] = out / "regret.md"
    cells_table(col).to_csv(out / "cells.csv", index=False)
    (out / "cells.md").write_text(cells_markdown(col))
    written["cells.md"] = out / "cells.md"
    fl = results[col.groups[0].key]["findings"] if len(col.groups) == 1 else [
        (ok, f"[{g.label}] {text}") for g in col.groups for ok, text in results[g.key]["findings"]]
    return {"written": written, "findings": fl, "collection": col,
            "groups": {g.label: results[g.key] for g in col.groups}}
