"""Scenario arrays built from the config (SPEC §2)."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import compose_cfg
from hrcsim import scenario, task


@pytest.mark.parametrize("pattern", ["B", "C", "D"])
def test_patterns_have_five_of_each_color(pattern):
    cols = scenario.load_patterns()[pattern]
    assert len(cols) == task.N_SPOTS
    assert all(cols.count(c) == 5 for c in task.COLORS)


def test_times_and_tables():
    cfg = compose_cfg()
    s = scenario.build(cfg.scenario, cfg.robot)
    # human: green/orange close (7 m), pink/blue far (17 m); robot: green/pink near, orange/blue far
    assert list(s.human_trip_m) == [7.0, 7.0, 17.0, 17.0]
    assert list(s.robot_trip_m) == [4.0, 12.0, 4.0, 12.0]
    assert list(s.robot_plan_s) == [55.0, 75.0, 55.0, 75.0]
    np.testing.assert_allclose(s.human_time(1.2), (np.array([7, 7, 17, 17]) + 6.0) / 1.2)
    assert list(s.human_far) == [False, False, True, True]


def test_measured_robot_durations():
    cfg = compose_cfg("robot.durations=measured")
    s = scenario.build(cfg.scenario, cfg.robot)
    assert list(s.robot_exec_s) == [140.0, 158.0, 140.0, 158.0]
    assert (s.robot_return_exec_s == 170.0).all()
    assert list(s.robot_plan_s) == [55.0, 75.0, 55.0, 75.0]  # the planner keeps its nominal model


def test_unknown_table_is_refused():
    cfg = compose_cfg("scenario.human_table.green=HT9")
    with pytest.raises(ValueError, match="HT9"):
        scenario.build(cfg.scenario, cfg.robot)
