"""regret.md: cells paired with the oracle cell of the same humans; a cell's tracking error from its episodes'."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hrcsim.paper.report import regret
from hrcsim.paper.report.collect import Cell, Collection

N = 4


def _episodes(planner, errors, makespan, p_follow=0.3, drift=None):
    return pd.DataFrame({
        "episode": np.arange(N), "seed": 0, "planner": planner, "p_follow": p_follow, "p_error": 0.4, "speed": 1.2,
        "drift_at": np.nan if drift is None else 0.5, "p_follow_after": np.nan if drift is None else drift,
        "p_error_after": np.nan, "t_drift": np.inf if drift is None else 10.0,
        "n_human_errors": errors, "makespan": makespan, "human_idle_s": 0.0, "robot_idle_s": 0.0,
        "n_assigned_to_human": 5,
    })


def _cell(name, ep, tr=None):
    return Cell(name, Path(name), {}, ep, tr, human="h")


def test_regret_pairs_each_cell_with_the_oracle_of_its_humans():
    oracle = _cell("o", _episodes("oracle", [1, 1, 2, 2], [100.0, 110, 120, 130]))
    other_humans = _cell("o9", _episodes("oracle", [0, 0, 0, 0], [90.0] * N, p_follow=0.9))
    ep = _episodes("adaptive", [2, 1, 3, 2], [104.0, 110, 126, 130])
    ep["tracking_p_f"], ep["tracking_p_e"] = [0.3, 0.0, 0.0, 0.1], 0.0
    adaptive = _cell("a", ep)
    col = Collection(Path("x"), [oracle, adaptive, other_humans])
    df = regret.regret_table(col)
    assert list(df.cell) == ["a"] and list(df.oracle) == ["o"]
    r = df.iloc[0]
    assert r.regret_n_human_errors == pytest.approx(np.mean([1, 0, 1, 0]))
    assert r.regret_makespan == pytest.approx(np.mean([4, 0, 6, 0]))
    assert r.regret_n_human_errors_lo < r.regret_n_human_errors < r.regret_n_human_errors_hi
    assert r.tracking_p_f == pytest.approx(np.mean([0.3, 0.0, 0.0, 0.1]))
    assert r.tracking_p_e == pytest.approx(0.0)
    assert "| a | adaptive | 4 |" in regret.regret_markdown(col, df)


def test_a_table_without_tracking_columns_gives_no_tracking_error():
    tf, te = regret.tracking_error(_cell("d", _episodes("adaptive", [0] * N, [100.0] * N)))
    assert np.isnan(tf) and np.isnan(te)


def test_the_lag_median_is_kaplan_meier_over_censored_episodes():
    ep = pd.DataFrame({"lag_p_f_s": [10.0, 20.0, 30.0, 40.0, np.nan], "lag_p_f_censored": [False, True, False,
                                                                                          False, False]})
    median, share, n = regret.tracking_lag(ep, "p_f")
    # 4 changed episodes: events at 10, 30, 40, one censored at 20. KM: S(10) = 3/4, S(30) = 3/4 * 1/2 = 3/8.
    assert n == 4 and share == pytest.approx(0.25) and median == pytest.approx(30.0)
    ep["lag_p_f_censored"] = [False, True, True, True, False]
    median, share, _ = regret.tracking_lag(ep, "p_f")
    assert np.isnan(median) and share == pytest.approx(0.75)  # S(10) = 3/4 and no later event: no median
