"""hrcsim.paper.report.findings: the paper's five findings from hand-made table cells."""

from __future__ import annotations

import numpy as np
import pandas as pd

from hrcsim.paper.report import PE_LEVELS, PF_LEVELS, PLANNERS
from hrcsim.paper.report.findings import ACCURATE, LEADER, findings
from hrcsim.paper.report.tables import comparisons

N = 30


def _cells(errors, assigned):
    """{(planner, P_follow, P_error): episodes} with the given means (half the episodes above, half below)."""
    out = {}
    for p in PLANNERS:
        for pf in PF_LEVELS:
            for pe in PE_LEVELS:
                e, a = errors(p, pf, pe), assigned(p, pf, pe)
                out[(p, pf, pe)] = pd.DataFrame({"episode": np.arange(N), "seed": 0,
                                                 "n_human_errors": e + np.tile([-0.5, 0.5], N // 2),
                                                 "n_assigned_to_human": a + np.tile([-1.0, 1.0], N // 2)})
    return out


def _verdicts(cells):
    cmp_e = comparisons(cells, "n_human_errors")
    cmp_a = comparisons(cells, "n_assigned_to_human")
    return [ok for ok, _ in findings(cells, cmp_e, cmp_a)]


def _errors(p, pf, pe):  # rising with P_error, falling with P_follow, alike for every planner
    return 10 * pe * (1.5 - pf)


def test_the_paper_s_world_reproduces_all_five():
    def assigned(p, pf, pe):
        """Leader: the non-adaptive planners assign more when accurate, the adaptive one more and more as
        P_error grows; follower: all alike."""
        if pf != LEADER:
            return 10.0
        if pe == ACCURATE:
            return 8.0 if p == "adaptive" else 11.0
        return 8.0 + 4 * pe if p == "adaptive" else 8.0
    ok = _verdicts(_cells(_errors, assigned))
    assert ok == [True, True, True, True, True]


def test_each_finding_fails_on_its_own():
    flat = _verdicts(_cells(lambda p, pf, pe: 2.0, lambda p, pf, pe: 10.0 + 3 * (p == "adaptive")))
    assert flat[0] is False and flat[1] is False  # no trend in the errors
    assert flat[2] is False  # the adaptive planner assigns more, not less, at (0.3, 0.1)
    assert flat[4] is False  # following humans: the planners differ, by a large effect


def test_missing_cells_are_not_testable():
    cells = {k: v for k, v in _cells(_errors, lambda *_: 5.0).items() if k[0] == "adaptive" and k[1] == 0.9}
    ok = _verdicts(cells)
    assert ok == [None] * 5  # a trend seen in part of the grid is not the finding
    fl = findings(cells, comparisons(cells, "n_human_errors"), comparisons(cells, "n_assigned_to_human"))
    assert "; 24 of 27 cells missing: non-adaptive, α_e=0 (0.3, 0.1)," in fl[0][1]
    assert fl[3][1].endswith("adaptive (0.3, 0.4), adaptive (0.3, 0.8).")
    assert "6 of 9 cells missing" in fl[4][1] and "adaptive (0.9" not in fl[4][1].replace("non-adaptive", "")


def test_one_missing_cell_makes_a_trend_not_testable():
    """Dropping one cell of the 27 leaves findings 1 and 2 untested, whatever the other 26 say."""
    def assigned(p, pf, pe):
        return 10.0
    full = _cells(_errors, assigned)
    assert _verdicts(full)[:2] == [True, True]
    part = {k: v for k, v in full.items() if k != ("nonadaptive_e035", 0.6, 0.4)}
    ok = _verdicts(part)
    assert ok[:2] == [None, None] and ok[2] is not None and ok[3] is not None and ok[4] is not None
    text = findings(part, comparisons(part, "n_human_errors"), comparisons(part, "n_assigned_to_human"))[0][1]
    assert "1 of 27 cells missing: non-adaptive, α_e=0.35 (0.6, 0.4)." in text
