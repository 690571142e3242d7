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
    assert ok[2:] == [None, None, None]
    assert ok[0] is True and ok[1] is None  # one P_follow: a trend in P_error only
    text = findings(cells, comparisons(cells, "n_human_errors"),
                             comparisons(cells, "n_assigned_to_human"))[3][1]
    assert text.endswith("cells missing.")
