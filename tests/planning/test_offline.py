"""Tests of the offline allocation and of the d_handle calibration (the kitting room, paper §IV-A)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hrcsim.planning import offline
from hrcsim.model import scenario as scenario_mod
from hrcsim.model import task
from hrcsim.config import RobotConfig, ScenarioConfig, SolverConfig

MODEL_D_HANDLE = 6.0  # the value the kitting room (paper §IV-A) states meets the calibration target
FAILING_D_HANDLE = (0.0, 4.0, 8.0)  # values the kitting room (paper §IV-A) states do not


def _scen(pattern, d_handle=MODEL_D_HANDLE):
    return scenario_mod.build(ScenarioConfig(pattern=pattern, d_handle_m=d_handle), RobotConfig())


def test_calibration_statement():
    got = offline.calibrate_handling((*FAILING_D_HANDLE, MODEL_D_HANDLE), SolverConfig())
    assert got == [MODEL_D_HANDLE]


@pytest.mark.parametrize("pattern", scenario_mod.PATTERNS_IN_STUDY)
def test_targets_per_pattern(pattern):
    sc = _scen(pattern)
    for speed, target in offline.CALIBRATION_TARGETS.items():
        robot = offline.offline_allocation(sc, speed, SolverConfig())["robot"]
        assert robot == {c: target.get(c, 0) for c in task.COLORS}


def test_offline_json_shape():
    sc = _scen("B")
    out = offline.offline_allocation(sc, 1.2, SolverConfig())
    assert set(out) == {"pattern", "speed", "makespan", "robot", "human"}
    assert out["pattern"] == "B" and out["speed"] == 1.2
    assert json.loads(json.dumps(out)) == out
    for side in ("robot", "human"):
        assert list(out[side]) == list(task.COLORS)
        assert all(isinstance(v, int) and v >= 0 for v in out[side].values())
    per_color = np.bincount(sc.colors, minlength=task.N_COLORS)
    assert [out["robot"][c] + out["human"][c] for c in task.COLORS] == list(per_color)
    assert out["makespan"] == round(out["makespan"], offline.MAKESPAN_DECIMALS)
    # each agent's load bounds the makespan from below
    t_h = sc.human_time(1.2)
    t_r = sc.robot_plan_s
    human_load = sum(out["human"][c] * t_h[k] for k, c in enumerate(task.COLORS))
    robot_load = sum(out["robot"][c] * t_r[k] for k, c in enumerate(task.COLORS))
    rounding = task.N_SPOTS * 0.5 / SolverConfig().cost_scale  # durations are rounded to solver units
    assert out["makespan"] >= max(human_load, robot_load) - rounding
    slow = offline.offline_allocation(sc, 0.7, SolverConfig())
    assert slow["makespan"] > out["makespan"]


def test_offline_does_not_depend_on_threads():
    sc = _scen("C")
    one = offline.offline_allocation(sc, 1.2, SolverConfig(), num_workers=1)
    many = offline.offline_allocation(sc, 1.2, SolverConfig(), num_workers=offline.OFFLINE_WORKERS)
    assert one == many


def test_unproven_offline_solve_raises():
    with pytest.raises(RuntimeError, match="time_limit_s"):
        offline.offline_allocation(_scen("D"), 0.7, SolverConfig(), time_limit_s=1e-9)
