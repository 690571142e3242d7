"""The paper's values and how our cells match them: its Tables III and IV and significance marks, the
15-run interval of each of our cells (where the mean of 15 of our episodes falls), ``paper_match``
(is the paper's mean inside?), its counts and ``paper_match.md``.

May import: ``hrcsim.stats``, ``hrcsim.tables``, ``hrcsim.paper.cells`` (the paper's tables),
``report.common``.
"""
from __future__ import annotations

import math
import zlib

import numpy as np
import pandas as pd

from hrcsim import stats, tables
from hrcsim.paper import cells as study
from hrcsim.paper.report.common import (METRIC_SHORT, PE_LEVELS, PF_LEVELS, PLANNER_LABEL, PLANNERS, fmt,
                                        fmt_interval, levels)

PAPER = {"n_human_errors": study.PAPER_ERRORS, "n_assigned_to_human": study.PAPER_ASSIGNED}
# Cells the paper marks significant (the paper's Tables III-IV, §VI), as (planner compared with adaptive, P_follow, P_error).
PAPER_SIGNIFICANT = {
    "n_human_errors": {("nonadaptive_e0", 0.3, 0.8)},
    "n_assigned_to_human": {("nonadaptive_e0", 0.3, 0.1), ("nonadaptive_e0", 0.3, 0.4),
                            ("nonadaptive_e035", 0.3, 0.1)},
}
PAPER_N = 15
# The 15-run interval: where the mean of PAPER_N of our episodes falls (resampled with replacement).
MATCH_RESAMPLES = 10_000
MATCH_SEED = 2022  # numpy Generator seed (with a hash of the cell and metric): the report is deterministic
PAPER_ROUNDING = 0.005  # The paper's means are given to two decimals


def paper_value(metric: str, planner: str, pf: float, pe: float):
    """The paper's mean of ``metric`` in its cell (planner, P_follow, P_error); None where it has none."""
    v = PAPER.get(metric, {}).get((pf, pe))
    if v is None or planner not in study.PAPER_PLANNER_ORDER:
        return None
    return v[study.PAPER_PLANNER_ORDER.index(planner)]


def run_interval(x, metric: str, planner: str, pf: float, pe: float) -> tuple[float, float]:
    """The 95% interval of the mean of PAPER_N episodes drawn with replacement from ``x``.

    The Generator's seed is MATCH_SEED with a hash of (metric, planner, P_follow, P_error), so each
    cell's interval is the same in every report, whatever other cells the folder holds."""
    tag = zlib.crc32(f"{metric}|{planner}|{pf:g}|{pe:g}".encode())
    rng = np.random.default_rng([MATCH_SEED, tag])
    return stats.resampled_mean_interval(x, PAPER_N, MATCH_RESAMPLES, rng)


def _inside(pv, lo, hi):
    """Whether the paper's mean ``pv`` is inside [lo, hi] widened by its rounding; None when undecidable."""
    if pv is None or not (math.isfinite(lo) and math.isfinite(hi)):
        return None
    return bool(lo - PAPER_ROUNDING <= pv <= hi + PAPER_ROUNDING)


def paper_match(cells: dict) -> pd.DataFrame:
    """One row per table cell: per metric our mean, the 15-run interval, the paper's mean and whether it
    falls inside; the median errors and the median makespan (the paper gives no makespans)."""
    rows = []
    keys = list(cells)
    planners = [p for p in PLANNERS if any(k[0] == p for k in keys)] + sorted({k[0] for k in keys} - set(PLANNERS))
    for pf in levels(keys, 1, PF_LEVELS):
        for pe in levels(keys, 2, PE_LEVELS):
            for p in planners:
                ep = cells.get((p, pf, pe))
                if ep is None:
                    continue
                r = {"planner": p, "p_follow": pf, "p_error": pe, "n": len(ep)}
                for metric, short in METRIC_SHORT.items():
                    x = ep[metric].to_numpy(float)
                    lo, hi = run_interval(x, metric, p, pf, pe)
                    pv = paper_value(metric, p, pf, pe)
                    r.update({f"{short}_mean": float(np.nanmean(x)) if np.isfinite(x).any() else np.nan,
                              f"{short}_lo15": lo, f"{short}_hi15": hi, f"{short}_paper": pv,
                              f"{short}_inside": _inside(pv, lo, hi)})
                r["errors_median"] = float(np.nanmedian(ep.n_human_errors)) if len(ep) else np.nan
                mk = ep.makespan.to_numpy(float) if "makespan" in ep else np.array([])
                r["makespan_median"] = float(np.median(mk[np.isfinite(mk)])) if np.isfinite(mk).any() else np.nan
                rows.append(r)
    return pd.DataFrame(rows)


def match_counts(match: pd.DataFrame) -> dict:
    """{short metric or "total": (paper means inside, paper means compared)}."""
    out, tin, tn = {}, 0, 0
    for short in METRIC_SHORT.values():
        v = [x for x in (match[f"{short}_inside"] if len(match) else []) if x is not None and not pd.isna(x)]
        out[short] = (int(sum(bool(x) for x in v)), len(v))
        tin, tn = tin + out[short][0], tn + out[short][1]
    out["total"] = (tin, tn)
    return out


def other_reading(match: pd.DataFrame) -> tuple[int, list[str]] | None:
    """The total count with the paper's other printed value where it prints one mean twice
    (``study.PAPER_OTHER_READING``), and those readings; None when no such cell is here."""
    if not len(match):
        return None
    total, readings = match_counts(match)["total"][0], []
    for metric, alts in study.PAPER_OTHER_READING.items():
        short = METRIC_SHORT[metric]
        for (planner, pf, pe), alt in alts.items():
            rows = match[(match.planner == planner) & np.isclose(match.p_follow, pf) & np.isclose(match.p_error, pe)]
            for _, r in rows.iterrows():
                now, then = r[f"{short}_inside"], _inside(alt, r[f"{short}_lo15"], r[f"{short}_hi15"])
                if now is None or pd.isna(now) or then is None:
                    continue
                total += int(then) - int(bool(now))
                readings.append(f"{PLANNER_LABEL.get(planner, planner)} {short} at ({pf:g}, {pe:g}): "
                                f"{r[f'{short}_paper']:g} here, {alt:g} in the paper's other half")
    return (total, readings) if readings else None


def match_summary(match: pd.DataFrame) -> str:
    """The sentence of the counts: how many of the paper's means are inside, of how many compared (and with
    the paper's other printed value of a mean it prints twice)."""
    c = match_counts(match)
    n_paper = len(PAPER) * len(PAPER["n_human_errors"]) * len(study.PAPER_PLANNER_ORDER)
    s = (f"{c['total'][0]} of {c['total'][1]} paper means inside our 15-run 95% interval "
         f"(errors {c['errors'][0]} of {c['errors'][1]}, assigned {c['assigned'][0]} of {c['assigned'][1]})")
    other = other_reading(match)
    if other is not None:
        s += f"; {other[0]} of {c['total'][1]} reading {'; '.join(other[1])}"
    if c["total"][1] < n_paper:
        s += f"; {n_paper - c['total'][1]} of the paper's {n_paper} means have no cell here"
    return s + "."


MATCH_NOTE = (f"15-run interval: the 2.5th to 97.5th percentile of the means of {PAPER_N} episodes (the paper's "
              f"runs per cell) drawn with replacement from the cell's episodes, {MATCH_RESAMPLES} draws, from a "
              f"numpy Generator with a fixed seed ({MATCH_SEED}, with a hash of the cell and metric), so the "
              "report is the same every time. It is where the mean of a 15-run study of our model would fall; "
              f"the paper's mean counts as inside when it is within the interval, widened by {PAPER_ROUNDING} "
              "for the paper's rounding to two decimals.")


def inside_mark(v) -> str:
    """The mark after an interval: " ✓" (the paper's mean inside it), " ✗" (outside), "" (not compared)."""
    if v is None or pd.isna(v):
        return ""
    return " ✓" if v else " ✗"


def paper_match_markdown(match: pd.DataFrame, head: str, world: list[str]) -> str:
    """paper_match.md: the count, the paper means outside our 15-run intervals, then every cell."""
    lines = ["# Our cells against the paper's means (Tables III and IV)", "", *world, head, "",
             f"**{match_summary(match)}**", "", MATCH_NOTE,
             "The paper reports no makespans: the median makespan has no paper value beside it.", "",
             "## Paper means outside our 15-run interval", ""]
    outside = []
    for _, r in match.iterrows():
        for short in METRIC_SHORT.values():
            v = r[f"{short}_inside"]
            if v is not None and not pd.isna(v) and not bool(v):
                outside.append([f"{r.p_follow:g}", f"{r.p_error:g}", PLANNER_LABEL.get(r.planner, r.planner), short,
                                fmt(r[f"{short}_mean"]), fmt_interval(r[f"{short}_lo15"], r[f"{short}_hi15"]),
                                f"{r[f'{short}_paper']:g}"])
    if outside:
        lines.append(tables.markdown(pd.DataFrame(outside, columns=[
            "P_follow", "P_error", "planner", "metric", "ours: mean", "15-run 95%", "paper"])))
    else:
        lines.append("None." if match_counts(match)["total"][1] else "No cell has a paper value.")
    lines += ["", "## Every cell", "",
              "✓ / ✗: the paper's mean inside / outside our 15-run interval.", ""]
    rows = []
    for _, r in match.iterrows():
        cols = [f"{r.p_follow:g}", f"{r.p_error:g}", PLANNER_LABEL.get(r.planner, r.planner), str(int(r.n))]
        for short in METRIC_SHORT.values():
            pv = r[f"{short}_paper"]
            iv = fmt_interval(r[f"{short}_lo15"], r[f"{short}_hi15"]) + inside_mark(r[f"{short}_inside"])
            cols += [fmt(r[f"{short}_mean"]), iv, "—" if pv is None or pd.isna(pv) else f"{pv:g}"]
        pe_ = r["errors_paper"]
        cols += [fmt(r.errors_median, 1), "—" if pe_ is None or pd.isna(pe_) else f"{pe_:g}",
                 fmt(r.makespan_median, 0)]
        rows.append(cols)
    lines.append(tables.markdown(pd.DataFrame(rows, columns=[
        "P_follow", "P_error", "planner", "N", "errors: mean", "15-run 95%", "paper", "assigned: mean", "15-run 95%",
        "paper", "median errors", "paper mean errors", "median makespan, s"])))
    return "\n".join(lines) + "\n"
