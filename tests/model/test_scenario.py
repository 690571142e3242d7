"""Scenario arrays built from the config (the kitting room, paper §IV-A)."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import compose_cfg
from hrcsim.model import scenario, task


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


# ---------------------------------------------------------------------------
# The paper's 2022 simulation world (the 2022 geometry, visualhci.py:247-319, main.py:44-45)


def _sim2022(**kw):
    from hrcsim.config import RobotConfig, ScenarioConfig

    cfg = ScenarioConfig(name="sim2022", human_stock=7, robot_stock=0, shared_stock=True)
    for k, v in kw.items():
        setattr(cfg.sim2022, k, v)
    return scenario.build(cfg, RobotConfig())


def test_sim2022_durations_follow_the_pixel_geometry():
    s = _sim2022()
    ws = np.arange(20) // 5
    # The 2022 geometry (visualhci.py:247-319, main.py:44-45): t_h = 2 d_h / 200, t_r = 2 d_r / 150 + 2 per workspace.
    np.testing.assert_allclose(s.human_spot_time(1.2), np.array([5.567, 13.515, 13.552, 7.547])[ws], atol=1e-3)
    np.testing.assert_allclose(s.robot_plan_spot, np.array([11.982, 20.087, 20.044, 9.479])[ws], atol=1e-3)
    assert (s.robot_exec_spot == s.robot_plan_spot).all()
    assert list(s.human_far_spot[::5]) == [False, True, True, False]
    assert s.shared_stock and s.world == "sim2022"
    # Colors never change a time there: every color of a spot costs the same.
    assert (s.human_trip_sc == s.human_trip_sc[:, :1]).all()


def test_sim2022_as_run_legs():
    s = _sim2022(timing="as_run")
    ws = np.arange(20) // 5
    np.testing.assert_allclose(s.robot_exec_spot, np.array([9.856, 18.048, 17.92, 7.424])[ws], atol=1e-6)
    human = s.human_spot_time(1.2) * s.human_exec_factor
    np.testing.assert_allclose(human, np.array([7.52, 17.76, 17.76, 10.08])[ws], atol=1e-6)
    np.testing.assert_allclose(s.robot_plan_spot, _sim2022().robot_plan_spot)  # the planner keeps its times


@pytest.mark.parametrize("ratio", [1.0, 3.0])
def test_robot_time_ratio_rescales_every_robot_time(ratio):
    from hrcsim.config import RobotConfig, ScenarioConfig

    base = _sim2022()
    cfg = ScenarioConfig(name="sim2022", human_stock=7, robot_stock=0, shared_stock=True, robot_time_ratio=ratio)
    s = scenario.build(cfg, RobotConfig())
    assert scenario.time_ratio(s) == pytest.approx(ratio)
    f = ratio / scenario.time_ratio(base)
    np.testing.assert_allclose(s.robot_exec_spot, base.robot_exec_spot * f)
    np.testing.assert_allclose(s.robot_zone_s, base.robot_zone_s * f)
    np.testing.assert_allclose(s.human_spot_time(1.2), base.human_spot_time(1.2))
    kit = scenario.build(ScenarioConfig(robot_time_ratio=ratio), RobotConfig())
    assert scenario.time_ratio(kit) == pytest.approx(ratio)
