"""The paper's five qualitative findings (the paper's Tables III-IV, §VI), each reproduced, not reproduced or not testable
from one group's table cells and tests, with the numbers; and ``findings.md``. A finding is not testable
unless every cell it speaks of is present; its text then names the missing cells.

May import: ``report.common``, ``report.match`` (the paper's values).
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from hrcsim.paper.report.common import (ADAPTIVE, ALPHA, NONADAPTIVE, PE_LEVELS, PF_LEVELS, PLANNER_LABEL,
                                        PLANNERS, fmt, fmt_p, verdict)
from hrcsim.paper.report.match import match_summary, paper_value

SMALL_EFFECT = 0.2  # |g| below this is a negligible difference (Cohen's convention)
LEADER, FOLLOWER = PF_LEVELS[0], PF_LEVELS[-1]  # the P_follow of a leading and of a following human
ACCURATE = PE_LEVELS[0]  # the P_error of an accurate human
MIN_TREND = 2  # cells a trend needs
E, A = "n_human_errors", "n_assigned_to_human"
FINDING_SHORT = (
    "1. errors rise with P_error",
    "2. errors fall with P_follow",
    f"3. leader, accurate ({LEADER:g}, {ACCURATE:g}): non-adaptive assigns more",
    f"4. leader ({LEADER:g}): adaptive assigns more as P_error grows",
    f"5. follower ({FOLLOWER:g}): planners alike",
)


def _cell_text(key) -> str:
    return f"{PLANNER_LABEL.get(key[0], key[0])} ({key[1]:g}, {key[2]:g})"


def missing_cells(cells: dict, needed) -> list:
    """The (planner, P_follow, P_error) of ``needed`` that ``cells`` lacks, in order."""
    return [k for k in needed if k not in cells]


def _not_testable(statement: str, missing: list, needed: list) -> tuple[None, str]:
    """A finding whose cells are not all present: not testable, with the missing cells named
    (planner (P_follow, P_error))."""
    return None, (f"{statement}; {len(missing)} of {len(needed)} cells missing: "
                  + ", ".join(_cell_text(k) for k in missing) + ".")


GRID = [(p, pf, pe) for p in PLANNERS for pf in PF_LEVELS for pe in PE_LEVELS]  # findings 1 and 2 need it all


def cell_mean(cells: dict, key, metric):
    """The mean of ``metric`` in the table cell ``key`` = (planner, P_follow, P_error); None when absent."""
    ep = cells.get(key)
    return None if ep is None else float(np.nanmean(ep[metric]))


def _seq(vals) -> str:
    return " → ".join("—" if v is None else f"{v:.2f}" for v in vals)


def _levels_text(vals) -> str:
    return " → ".join(f"{v:g}" for v in vals)


def _row(cmp: pd.DataFrame, planner, pf, pe):
    """The test of ``planner`` against the adaptive one in a cell; None when there is none."""
    if not len(cmp):
        return None
    r = cmp[(cmp.planner == planner) & (cmp.p_follow == pf) & (cmp.p_error == pe)]
    return None if not len(r) else r.iloc[0]


def _monotone(cells: dict, planners, rising: bool):
    """Errors rising with P_error (``rising``) or falling with P_follow: (ok, testable, text per planner)."""
    outer, inner = (PF_LEVELS, PE_LEVELS) if rising else (PE_LEVELS, PF_LEVELS)
    name = "P_follow" if rising else "P_error"
    rows, ok, testable = [], True, False
    for p in planners:
        parts = []
        for o in outer:
            keys = [(p, o, i) if rising else (p, i, o) for i in inner]
            v = [x for x in (cell_mean(cells, k, E) for k in keys) if x is not None]
            if len(v) < MIN_TREND:
                continue
            testable = True
            mono = all(x < y if rising else x > y for x, y in zip(v, v[1:]))
            ok &= mono
            parts.append(f"{name} {o:g}: {_seq(v)}" + ("" if mono else " (not monotone)"))
        if parts:
            rows.append(f"{PLANNER_LABEL[p]}: " + "; ".join(parts))
    paper = "; ".join(f"{name} {o:g}: " + _seq([paper_value(E, ADAPTIVE, *((o, i) if rising else (i, o)))
                                                for i in inner]) for o in outer)
    return (ok if testable else None), (" | ".join(rows) if rows else "cells missing"), paper


def _errors_trend(cells, planners, rising: bool):
    """1 (rising: errors rise with P_error) and 2 (errors fall with P_follow), every planner and other level."""
    if rising:
        statement = (f"Human errors rise with P_error (mean errors at P_error {_levels_text(PE_LEVELS)}, every "
                     "planner and P_follow)")
    else:
        statement = (f"Human errors fall with P_follow (mean errors at P_follow {_levels_text(PF_LEVELS)}, every "
                     "planner and P_error)")
    missing = missing_cells(cells, GRID)
    if missing:
        return _not_testable(statement, missing, GRID)
    ok, ours, paper = _monotone(cells, planners, rising=rising)
    return ok, f"{statement}. Ours: {ours}. Paper, adaptive: {paper}."


def _leader_accurate(cmp_asg, cells=None):
    """3. A leading, accurate human: the non-adaptive planners assign more."""
    needed = [(p, LEADER, ACCURATE) for p in PLANNERS]
    missing = missing_cells(cells, needed) if cells is not None else []
    if missing:
        return _not_testable(f"With a leading, accurate human (P_follow {LEADER:g}, P_error {ACCURATE:g}) the "
                             "non-adaptive planners assign more subtasks to the human than the adaptive one",
                             missing, needed)
    parts, ok, testable = [], True, False
    for p in NONADAPTIVE:
        r = _row(cmp_asg, p, LEADER, ACCURATE)
        if r is None:
            continue
        testable = True
        good = r["diff"] > 0 and r.p_anova < ALPHA
        ok &= bool(good)
        parts.append(
            f"{PLANNER_LABEL[p]} {r.mean_a:.2f} vs adaptive {r.mean_b:.2f} (diff {r['diff']:+.2f}, ANOVA p "
            f"{fmt_p(r.p_anova)}, g {fmt(r.g)}; paper {paper_value(A, p, LEADER, ACCURATE):g} vs "
            f"{paper_value(A, ADAPTIVE, LEADER, ACCURATE):g}, significant)"
        )
    return (ok if testable else None,
            f"With a leading, accurate human (P_follow {LEADER:g}, P_error {ACCURATE:g}) the non-adaptive planners "
            f"assign more subtasks to the human than the adaptive one (difference > 0 and ANOVA p < {ALPHA}). Ours: "
            + ("; ".join(parts) if parts else "cells missing") + ".")


def _leader_adaptive_rises(cells):
    """4. A leading human: the adaptive planner assigns more as P_error grows, and more than the others."""
    needed = [(p, LEADER, pe) for p in PLANNERS for pe in PE_LEVELS]
    missing = missing_cells(cells, needed)
    if missing:
        return _not_testable(f"With a leading human (P_follow {LEADER:g}) the adaptive planner assigns more as "
                             "P_error grows", missing, needed)
    va = [cell_mean(cells, (ADAPTIVE, LEADER, pe), A) for pe in PE_LEVELS]
    rising = all(x < y for x, y in zip(va, va[1:]))
    parts, gap_ok = [], True
    for p in NONADAPTIVE:
        vn = [cell_mean(cells, (p, LEADER, pe), A) for pe in PE_LEVELS]
        if None in vn:
            continue
        gaps = [a - n for a, n in zip(va, vn)]
        g_ok = all(x < y for x, y in zip(gaps, gaps[1:]))
        gap_ok &= g_ok
        pg = [paper_value(A, ADAPTIVE, LEADER, pe) - paper_value(A, p, LEADER, pe) for pe in PE_LEVELS]
        parts.append(f"adaptive − {PLANNER_LABEL[p]}: {' → '.join(f'{g:+.2f}' for g in gaps)} "
                     f"({'rising' if g_ok else 'not rising'}; paper {' → '.join(f'{g:+.2f}' for g in pg)})")
    pa = [paper_value(A, ADAPTIVE, LEADER, pe) for pe in PE_LEVELS]
    return (None if not parts else rising and gap_ok,
            f"With a leading human (P_follow {LEADER:g}) the adaptive planner assigns more as P_error grows: its "
            "mean assignments rise with P_error, and so does its difference to each non-adaptive planner. "
            f"Ours: adaptive {_seq(va)} ({'rising' if rising else 'not rising'}; paper {_seq(pa)}); "
            + "; ".join(parts) + ".")


def _follower_alike(cmp_err, cmp_asg, cells=None):
    """5. A following human: no comparison differs both significantly and by more than a small effect."""
    needed = [(p, FOLLOWER, pe) for p in PLANNERS for pe in PE_LEVELS]
    missing = missing_cells(cells, needed) if cells is not None else []
    if missing:
        return _not_testable(f"With a following human (P_follow {FOLLOWER:g}) the planners are alike", missing, needed)
    parts, ok, testable = [], True, False
    for metric, cmp in ((A, cmp_asg), (E, cmp_err)):
        for p in NONADAPTIVE:
            for pe in PE_LEVELS:
                r = _row(cmp, p, FOLLOWER, pe)
                if r is None:
                    continue
                testable = True
                differs = r.p_anova < ALPHA and abs(r.g) >= SMALL_EFFECT
                ok &= not differs
                if differs:
                    parts.append(f"{'assigned' if metric == A else 'errors'}, {PLANNER_LABEL[p]}, P_error {pe:g}: "
                                 f"diff {r['diff']:+.2f}, p {fmt_p(r.p_anova)}, g {fmt(r.g)}")
    if not testable:
        return None, "With a following human the planners are alike: cells missing."
    sub = cmp_asg[cmp_asg.p_follow == FOLLOWER] if len(cmp_asg) else cmp_asg
    gmax = float(np.nanmax(np.abs(sub.g))) if len(sub) else float("nan")
    return ok, (f"With a following human (P_follow {FOLLOWER:g}) the planners are alike: no comparison of assignments "
                f"or errors differs both significantly (ANOVA p < {ALPHA}) and by more than a small effect "
                f"(|g| ≥ {SMALL_EFFECT}). Ours: " + ("; ".join(parts) if parts else
                f"none does; largest |g| of the assignments {gmax:.2f}") + ". Paper: no significant cell.")


def findings(cells: dict, cmp_err: pd.DataFrame, cmp_asg: pd.DataFrame) -> list[tuple[bool | None, str]]:
    """The paper's qualitative findings (the paper's Tables III-IV, §VI), each (reproduced?, text with the numbers).

    A finding is tested only when every cell it speaks of is present (1, 2: the 27 cells; 3: the three
    planners at (0.3, 0.1); 4: the three planners at P_follow 0.3; 5: at P_follow 0.9); else it is not
    testable (None), and its text names the missing cells."""
    planners = [p for p in PLANNERS if any(k[0] == p for k in cells)]
    return [_errors_trend(cells, planners, True), _errors_trend(cells, planners, False),
            _leader_accurate(cmp_asg, cells),
            _leader_adaptive_rises(cells), _follower_alike(cmp_err, cmp_asg, cells)]


def findings_markdown(fl: list, world: list[str], head: str, sentence: str, match: pd.DataFrame,
                      n_skipped: int, code2022: str | None = None) -> str:
    """findings.md of one group: the world, each finding with its verdict, and the paper-match count."""
    lines = ["# The paper's qualitative findings", "", *world, head, sentence, ""]
    for i, (ok, text) in enumerate(fl, 1):
        lines.append(f"{i}. {verdict(ok)}: {text}")
    n_ok = sum(1 for ok, _ in fl if ok)
    lines += ["", f"{n_ok} of {len(fl)} findings reproduced. {match_summary(match)} (paper_match.md)"]
    if code2022:
        lines += ["", code2022]
    if n_skipped:
        lines += ["", f"Left out: {n_skipped} folder(s) without a verified manifest (see cells.md)."]
    return "\n".join(lines) + "\n"
