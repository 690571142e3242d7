"""The paper's Tables III and IV from our cells, in Markdown and LaTeX, with the tests of each
non-adaptive planner against the adaptive one; and the table of every cell (cells.md / cells.csv).

Per (P_follow, P_error) and planner: ``mean [95% CI] (N)`` beside the paper's value and the 15-run
interval (is the paper's mean inside?), then one-way ANOVA (the paper's test), Welch's t-test,
Hedges' g, a paired t-test over the common random numbers (secondary) and Holm's correction, all
from ``hrcsim.stats``. Markdown goes through ``hrcsim.tables``, the one table writer; LaTeX,
written only here, through ``_tex_row``.

May import: ``hrcsim.stats``, ``hrcsim.tables``, ``report.common``, ``report.collect``, ``report.match``.
"""
from __future__ import annotations

import pandas as pd

from hrcsim import stats, tables
from hrcsim.paper import cells as study
from hrcsim.paper.report.collect import RATIO_KEY, Collection, group_config
from hrcsim.paper.report.common import (ADAPTIVE, ALPHA, METRIC_SHORT, NONADAPTIVE, PE_LEVELS, PF_LEVELS,
                                        PLANNER_LABEL, PLANNERS, fmt, fmt_interval, fmt_p, levels)
from hrcsim.paper.report.match import (MATCH_NOTE, PAPER_SIGNIFICANT, inside_mark, paper_match,
                                       paper_value)

TABLES = {
    "table3": ("n_human_errors", "Table III: mean number of incorrect human actions"),
    "table4": ("n_assigned_to_human", "Table IV: mean number of subtasks the robot assigned to the human"),
}
PLANNER_TEX = {
    "nonadaptive_e0": r"non-adaptive $\alpha_e{=}0$",
    "nonadaptive_e035": r"non-adaptive $\alpha_e{=}0.35$",
    "adaptive": "adaptive",
}
CELL_METRICS = ("n_human_errors", "n_assigned_to_human", "n_assigned_to_robot", "makespan")  # in cells.csv
COMPARED_PER_HUMAN = ("n_human_errors", "n_assigned_to_human", "makespan")  # in cells.md
STATUSES = ("done", "timeout", "stuck")
MAKESPAN_DIGITS = 0


# --- the tests -------------------------------------------------------------------------------


def _paired(a: pd.DataFrame, b: pd.DataFrame, metric: str):
    """Matched episodes of two cells (same seed and episode index: common random numbers)."""
    keys = [k for k in ("seed", "episode") if k in a and k in b]
    if "episode" not in keys:
        return None
    try:
        m = a[keys + [metric]].merge(b[keys + [metric]], on=keys, suffixes=("_a", "_b"), validate="one_to_one")
    except pd.errors.MergeError:  # pooled cells that share seeds: no one-to-one pairing
        return None
    if len(m) < stats.MIN_PER_SAMPLE:
        return None
    return m[f"{metric}_a"].to_numpy(), m[f"{metric}_b"].to_numpy()


def comparisons(cells: dict, metric: str) -> pd.DataFrame:
    """One row per (non-adaptive planner, P_follow, P_error): the tests against the adaptive planner,
    the ANOVA p-values Holm-adjusted over the table."""
    rows = []
    keys = list(cells)
    for pf in levels(keys, 1, PF_LEVELS):
        for pe in levels(keys, 2, PE_LEVELS):
            b = cells.get((ADAPTIVE, pf, pe))
            for planner in NONADAPTIVE:
                a = cells.get((planner, pf, pe))
                if a is None or b is None:
                    continue
                r = stats.compare(a[metric], b[metric], _paired(a, b, metric))
                r.update(planner=planner, p_follow=pf, p_error=pe,
                         paper_sig=(planner, pf, pe) in PAPER_SIGNIFICANT.get(metric, set()))
                pa, pb = paper_value(metric, planner, pf, pe), paper_value(metric, ADAPTIVE, pf, pe)
                r["paper_diff"] = None if pa is None or pb is None else pa - pb
                rows.append(r)
    df = pd.DataFrame(rows)
    if len(df):
        df["p_holm"] = stats.holm(df.p_anova)
        df["sig"] = df.p_anova < ALPHA
        df["sig_holm"] = df.p_holm < ALPHA
    return df


def _mean_cell(x, d=2) -> str:
    """``mean [95% CI] (N)`` of the finite values of x."""
    m, lo, hi, n = stats.mean_ci(x)
    if n == 0:
        return "—"
    if n == 1:
        return f"{m:.{d}f} (1)"
    return f"{m:.{d}f} [{lo:.{d}f}, {hi:.{d}f}] ({n})"


def _mark(cmp: pd.DataFrame, planner, pf, pe) -> str:
    """``*`` when the cell differs from the adaptive planner's (ANOVA), ``†`` when it still does after Holm."""
    if not len(cmp):
        return ""
    r = cmp[(cmp.planner == planner) & (cmp.p_follow == pf) & (cmp.p_error == pe)]
    if not len(r):
        return ""
    r = r.iloc[0]
    return ("*" if r.sig else "") + ("†" if r.sig_holm else "")


def _planners(keys) -> list[str]:
    """The planners of the table cells: the paper's in its order, then any others sorted."""
    return [p for p in PLANNERS if any(k[0] == p for k in keys)] + sorted({k[0] for k in keys} - set(PLANNERS))


# --- Markdown --------------------------------------------------------------------------------


def table_markdown(cells: dict, pooled: dict, metric: str, title: str, n_note: str,
                   world: list[str] | None = None) -> tuple[str, pd.DataFrame]:
    """table3.md / table4.md: the table of ``metric``, then its tests; (text, the tests as a frame)."""
    cmp = comparisons(cells, metric)
    keys = list(cells)
    planners = _planners(keys)
    short = METRIC_SHORT.get(metric)
    match = paper_match(cells)
    body, n_in, n_cmp = [], 0, 0
    for pf in levels(keys, 1, PF_LEVELS):
        for pe in levels(keys, 2, PE_LEVELS):
            row = [f"{pf:g}", f"{pe:g}"]
            for p in planners:
                ep = cells.get((p, pf, pe))
                ours = "—" if ep is None else _mean_cell(ep[metric]) + _mark(cmp, p, pf, pe)
                pv = paper_value(metric, p, pf, pe)
                psig = "*" if (p, pf, pe) in PAPER_SIGNIFICANT.get(metric, set()) else ""
                iv = "—"
                if ep is not None and short is not None:
                    m = match[(match.planner == p) & (match.p_follow == pf) & (match.p_error == pe)].iloc[0]
                    inside = m[f"{short}_inside"]
                    iv = fmt_interval(m[f"{short}_lo15"], m[f"{short}_hi15"]) + inside_mark(inside)
                    if inside is not None and not pd.isna(inside):
                        n_cmp += 1
                        n_in += bool(inside)
                row += [ours, "—" if pv is None else f"{pv:g}{psig}", iv]
            body.append(row)
    lines = [f"# {title}", "", *(world or []), n_note, "",
             f"**{n_in} of {n_cmp} paper means inside our 15-run 95% interval.**", "",
             "Each planner: ours `mean [95% CI] (N)`, the paper's value (15 runs per cell), then the 15-run "
             "interval, ✓ when the paper's mean falls inside it and ✗ when not. "
             "A non-adaptive cell is marked `*` when it differs from the adaptive planner's "
             f"(one-way ANOVA, p < {ALPHA}, the paper's test) and `†` when it still does after "
             "Holm's correction over the table's comparisons; `*` in a paper column is the paper's mark.", "",
             MATCH_NOTE, ""]
    for (planner, pf, pe), alt in study.PAPER_OTHER_READING.get(metric, {}).items():
        pv = paper_value(metric, planner, pf, pe)
        lines += [f"The paper prints the {PLANNER_LABEL.get(planner, planner)} mean at P_follow {pf:g}, P_error "
                  f"{pe:g} twice, as {pv:g} and as {alt:g} (the two halves of its table, the same runs); this "
                  f"table shows {pv:g}, and paper_match.md gives the count with {alt:g} too.", ""]
    columns = ["P_follow", "P_error"] + [c for p in planners for c in (PLANNER_LABEL.get(p, p), "paper", "15 runs")]
    lines.append(tables.markdown(pd.DataFrame(body, columns=columns)))
    lines += ["", f"## Tests: each non-adaptive planner against the adaptive one ({metric})", ""]
    if not len(cmp):
        lines.append("No cell has both planners: nothing to test.")
    else:
        lines += [
            "diff = non-adaptive mean − adaptive mean (ours; the paper's in brackets). ANOVA: one-way, "
            "the paper's test. Welch: unequal-variance t-test. g: Hedges' g of the difference. "
            "Paired: t-test over episodes with the same index (common random numbers; secondary). "
            "Holm: the ANOVA p-values adjusted over this table.", "",
        ]
        rows = []
        for _, r in cmp.iterrows():
            pd_ = "" if r.paper_diff is None or pd.isna(r.paper_diff) else f" ({r.paper_diff:+.2f})"
            sig = "significant" + (" (Holm)" if r.sig_holm else "") if r.sig else "—"
            rows.append([f"{r.p_follow:g}", f"{r.p_error:g}", PLANNER_LABEL[r.planner], f"{r['diff']:+.2f}{pd_}",
                         fmt(r.F), fmt_p(r.p_anova), fmt(r.t), fmt_p(r.p_welch), fmt(r.g), fmt_p(r.p_paired),
                         fmt_p(r.p_holm), sig, "significant" if r.paper_sig else "—"])
        lines.append(tables.markdown(pd.DataFrame(rows, columns=[
            "P_follow", "P_error", "planner", "diff (paper)", "ANOVA F", "p", "Welch t", "p", "Hedges' g",
            "paired p", "Holm p", "ours", "paper"])))
    if pooled:
        lines += ["", "Pooled over seeds (folders whose configs differ in nothing but the seed; each part's seed "
                  "and N):", ""]
        lines += [f"- {PLANNER_LABEL.get(k[0], k[0])}, P_follow {k[1]:g}, P_error {k[2]:g}: N = "
                  f"{sum(p.n for p in v)} = " + " + ".join(f"{p.n} (seed {p.seed}, `{p.name}`)" for p in v)
                  for k, v in pooled.items()]
    return "\n".join(lines) + "\n", cmp


# --- LaTeX -----------------------------------------------------------------------------------


def _tex(s: str) -> str:
    return s.replace("_", r"\_").replace("%", r"\%").replace("&", r"\&")


def _tex_row(cells) -> str:
    return " & ".join(cells) + r" \\"


def table_latex(cells: dict, cmp: pd.DataFrame, metric: str, title: str, label: str) -> str:
    """table3.tex / table4.tex (booktabs): the table of ``metric`` and, when there are any, its tests."""
    keys = list(cells)
    planners = [p for p in PLANNERS if any(k[0] == p for k in keys)]
    cols = "ll" + "rl" * len(planners)
    first = 3  # the column of the first planner (after P_follow and P_error), counted from 1
    out = [
        f"% {title}. Generated by hrcsim report; needs \\usepackage{{booktabs}}.",
        r"\begin{table}[t]", r"\centering", r"\footnotesize",
        f"\\caption{{{_tex(title)}: ours, mean [95\\% CI] (N), and the paper's value. "
        f"$^*$: one-way ANOVA against the adaptive planner, $p<{ALPHA}$; $^\\dagger$: after Holm's correction.}}",
        f"\\label{{tab:{label}}}",
        f"\\begin{{tabular}}{{{cols}}}", r"\toprule",
        " & & " + " & ".join(f"\\multicolumn{{2}}{{c}}{{{PLANNER_TEX.get(p, _tex(p))}}}" for p in planners) + r" \\",
        "".join(f"\\cmidrule(lr){{{first + 2 * i}-{first + 1 + 2 * i}}}" for i in range(len(planners))),
        _tex_row([r"$P_\mathrm{follow}$", r"$P_\mathrm{error}$", *("ours & paper" for _ in planners)]),
        r"\midrule",
    ]
    for pf in levels(keys, 1, PF_LEVELS):
        for pe in levels(keys, 2, PE_LEVELS):
            row = [f"{pf:g}", f"{pe:g}"]
            for p in planners:
                ep = cells.get((p, pf, pe))
                if ep is None:
                    ours = "--"
                else:
                    m, lo, hi, n = stats.mean_ci(ep[metric])
                    mk = _mark(cmp, p, pf, pe).replace("†", r"\dagger")
                    ours = f"{m:.2f} [{lo:.2f}, {hi:.2f}] ({n})" + (f"$^{{{mk}}}$" if mk else "")
                pv = paper_value(metric, p, pf, pe)
                psig = "$^*$" if (p, pf, pe) in PAPER_SIGNIFICANT.get(metric, set()) else ""
                row += [ours, "--" if pv is None else f"{pv:g}{psig}"]
            out.append(_tex_row(row))
    out += [r"\bottomrule", r"\end{tabular}", r"\end{table}", ""]
    if len(cmp):
        out += [
            f"% Tests ({metric}): non-adaptive vs adaptive.",
            r"\begin{table}[t]", r"\centering", r"\footnotesize",
            f"\\caption{{{_tex(title)}: each non-adaptive planner against the adaptive one. "
            r"diff: non-adaptive $-$ adaptive (paper's in brackets); one-way ANOVA; Welch's $t$; Hedges' $g$; "
            r"Holm-adjusted ANOVA $p$.}",
            f"\\label{{tab:{label}-tests}}",
            r"\begin{tabular}{lllrrrrrrr}", r"\toprule",
            _tex_row([r"$P_\mathrm{follow}$", r"$P_\mathrm{error}$", "planner", "diff", "$F$", "$p$", "$t$", "$p$",
                      "$g$", r"$p_\mathrm{Holm}$"]),
            r"\midrule",
        ]
        for _, r in cmp.iterrows():
            pdf = "" if r.paper_diff is None or pd.isna(r.paper_diff) else f" ({r.paper_diff:+.2f})"
            row = [f"{r.p_follow:g}", f"{r.p_error:g}", PLANNER_TEX[r.planner], f"{r['diff']:+.2f}{pdf}", fmt(r.F),
                   fmt_p(r.p_anova), fmt(r.t), fmt_p(r.p_welch), fmt(r.g), fmt_p(r.p_holm)]
            out.append(_tex_row(row).replace("<", "$<$").replace("—", "--"))
        out += [r"\bottomrule", r"\end{tabular}", r"\end{table}", ""]
    return "\n".join(out)


# --- every cell ------------------------------------------------------------------------------


def cells_table(col: Collection) -> pd.DataFrame:
    """cells.csv: one row per cell (drifting humans too) with its group, config and mean [95% CI] per metric."""
    rows = []
    for c in col.cells:
        ep = c.episodes
        cfg = c.manifest.get("config") or {}
        d = (cfg.get("human") or {}).get("drift") or {}
        flat = group_config(cfg)
        r = {"cell": c.name, "group": c.group, "world": flat.get("scenario.name"),
             "robot_time_ratio": flat.get(RATIO_KEY),
             "human": c.human, "planner": c.planner, "p_follow": c.p_follow, "p_error": c.p_error,
             "drift_at": d.get("at_fraction"), "drift_p_follow": d.get("p_follow"), "drift_p_error": d.get("p_error"),
             "seed": c.manifest.get("seed"), "n": len(ep), "wall_s": c.manifest.get("wall_s"),
             "version": c.manifest.get("version")}
        for s in STATUSES:
            r[f"n_{s}"] = int((ep.status == s).sum())
        for metric in CELL_METRICS:
            m, lo, hi, n = stats.mean_ci(ep[metric])
            r[metric], r[f"{metric}_lo"], r[f"{metric}_hi"] = m, lo, hi
        rows.append(r)
    return pd.DataFrame(rows)


def cells_markdown(col: Collection) -> str:
    """cells.md: every cell with its means, the planners compared per human, and the folders left out."""
    lines = [f"# Cells of {col.root}", ""]
    if col.sweep:
        s = col.sweep
        lines += [f"Sweep `{s.get('sweep')}` ({s.get('description', '')}); status {s.get('status')}, "
                  f"wall time {s.get('wall_s', '?')} s.", ""]
    multi = len(col.groups) > 1
    if multi:
        lines += [f"{len(col.groups)} groups of cells that differ in more than the seed, reported apart "
                  "(groups/<group>/): " + "; ".join(f"`{g.label}` ({len(g.cells)} cells)" for g in col.groups), ""]
    rows = []
    for c in col.cells:
        ep = c.episodes
        st = " / ".join(str(int((ep.status == s).sum())) for s in STATUSES)
        rows.append([c.name, *([c.group] if multi else []), c.planner, c.human, str(len(ep)), st,
                     _mean_cell(ep.n_human_errors), _mean_cell(ep.n_assigned_to_human),
                     _mean_cell(ep.n_assigned_to_robot), _mean_cell(ep.makespan, MAKESPAN_DIGITS)])
    lines.append(tables.markdown(pd.DataFrame(rows, columns=[
        "cell", *(["group"] if multi else []), "planner", "human", "N", " / ".join(STATUSES), "errors",
        "assigned to human", "assigned to robot", "makespan, s"])))
    by_human: dict = {}
    for c in col.cells:  # a human is compared with itself only inside its group
        by_human.setdefault((c.group_key, c.human), {})[c.planner] = c
    rows = []
    for (gk, h), ps in by_human.items():
        if multi:
            h = f"{h} ({next(iter(ps.values())).group})"
        if ADAPTIVE not in ps:
            continue
        for p in NONADAPTIVE:
            if p not in ps:
                continue
            for metric in COMPARED_PER_HUMAN:
                a, b = ps[p].episodes, ps[ADAPTIVE].episodes
                r = stats.compare(a[metric], b[metric], _paired(a, b, metric))
                rows.append([h, PLANNER_LABEL[p], metric, f"{r['diff']:+.2f}", fmt_p(r.get("p_anova")),
                             fmt_p(r.get("p_welch")), fmt(r["g"]), fmt_p(r["p_paired"])])
    if rows:
        lines += ["", "## Planners compared, per human", "",
                  "diff = non-adaptive − adaptive; ANOVA and Welch p; Hedges' g; paired p over common random "
                  "numbers.",
                  "", tables.markdown(pd.DataFrame(rows, columns=[
                      "human", "planner", "metric", "diff", "ANOVA p", "Welch p", "g", "paired p"]))]
    if col.skipped or col.duplicates:
        lines += ["", "## Left out", ""]
        lines += [f"- {f}: {why}" for f, why in col.skipped]
        lines += [f"- {f}: same config as {kept}" for f, kept in col.duplicates]
    return "\n".join(lines) + "\n"
