"""The vocabulary every part of the report shares: the paper's levels and planners, their labels,
the error type, and how numbers, intervals and verdicts are written.

May import: ``hrcsim.errors`` and the standard library (the report's other modules import it, never the reverse).
"""

from __future__ import annotations

import math

from hrcsim.errors import UserError

ALPHA = 0.05  # the paper's significance level
PF_LEVELS = (0.3, 0.6, 0.9)
PE_LEVELS = (0.1, 0.4, 0.8)
ADAPTIVE = "adaptive"
ORACLE = "oracle"  # the bound the other planners' regret is measured against (regret.md)
NONADAPTIVE = ("nonadaptive_e0", "nonadaptive_e035")
PLANNERS = (*NONADAPTIVE, ADAPTIVE)
PLANNER_LABEL = {
    "nonadaptive_e0": "non-adaptive, α_e=0",
    "nonadaptive_e035": "non-adaptive, α_e=0.35",
    "adaptive": "adaptive",
}
METRIC_SHORT = {"n_human_errors": "errors", "n_assigned_to_human": "assigned"}
GROUP_DIR = "groups"  # each group's report goes under it when a folder holds several
LEVEL_DIGITS = 6  # a P_follow or P_error as a key: rounded, so that 0.3 from a config and a parquet agree
P_FLOOR = 0.001  # p-values below it are written "<0.001"
DIGITS, P_DIGITS = 2, 3  # decimals of means and of p-values


class ReportError(UserError):
    """A sweep folder the report cannot use (no finished cell, or cells of several groups in one table)."""


def level(x) -> float:
    """A P_follow or P_error as a dict key."""
    return round(float(x), LEVEL_DIGITS)


def levels(keys, i, default):
    """The values at position ``i`` of the keys: those of ``default`` in its order, then any others sorted."""
    vals = sorted({k[i] for k in keys})
    extra = [v for v in vals if v not in default]
    return [v for v in default if v in vals] + extra


def fmt(x, d=DIGITS) -> str:
    """A number with ``d`` decimals; "—" for none or NaN, "∞" / "-∞" for the infinities."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—" if x is None or math.isnan(x) else ("∞" if x > 0 else "-∞")
    return f"{x:.{d}f}"


def fmt_p(p) -> str:
    """A p-value with P_DIGITS decimals, "<0.001" below P_FLOOR, "—" when undefined."""
    if p is None or not math.isfinite(p):
        return "—"
    return f"<{P_FLOOR:g}" if p < P_FLOOR else f"{p:.{P_DIGITS}f}"


def fmt_interval(lo, hi, d=DIGITS) -> str:
    """``[lo, hi]``, or "—" when a bound is undefined."""
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return "—"
    return f"[{lo:.{d}f}, {hi:.{d}f}]"


def verdict(ok) -> str:
    """A finding's verdict in bold: reproduced (True), not (False), not testable (None)."""
    return {True: "**Reproduced**", False: "**Not reproduced**", None: "**Not testable**"}[ok]


# Below this many episodes per cell the t intervals of counts lean on a normality they do not have, and a
# finding's verdict can flip with a handful of episodes: every report header and verdict says so.
SMALL_N = 30


def small_n_note(cells) -> str:
    """The caveat of a report whose smallest cell has fewer than ``SMALL_N`` episodes, else ''."""
    n = min((len(c.episodes) for c in cells), default=0)
    if n >= SMALL_N:
        return ""
    return (f"Small sample: {n} episodes in the smallest cell (fewer than {SMALL_N}), so the intervals are rough "
            "and a verdict may not repeat; run more humans (n_humans) before reading them.")


def n_note(cells) -> str:
    """The episodes per cell, as "N = 20 per cell" or "N = 10..20 per cell"."""
    ns = sorted({len(c.episodes) for c in cells})
    return f"N = {ns[0]} per cell" if len(ns) == 1 else f"N = {ns[0]}..{ns[-1]} per cell"
