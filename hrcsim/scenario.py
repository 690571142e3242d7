"""The kitting scenario as static host-side arrays (SPEC §2).

A ``Scenario`` is built once from the config and never changes during a run:
the pattern's color per spot, which table each agent takes each color from,
round-trip distances, action times and block stocks.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hrcsim import task

PATTERNS_IN_STUDY = ("B", "C", "D")


def load_patterns(path: str = "") -> dict[str, list[str]]:
    """Pattern name -> list of 20 color names (spot order of ``hrcsim.task``)."""
    if path:
        text = Path(path).read_text()
    else:
        text = (Path(__file__).parent / "data" / "patterns.json").read_text()
    raw = json.loads(text)["patterns"]
    return {name: [c for ws in p["colors"] for c in ws] for name, p in raw.items()}


@dataclass(frozen=True)
class Scenario:
    pattern: str
    colors: np.ndarray  # (20,) color index of each spot
    human_trip_m: np.ndarray  # (4,) round trip per block, by color
    robot_trip_m: np.ndarray  # (4,)
    human_far: np.ndarray  # (4,) bool: the color is on the human's far table
    robot_far: np.ndarray  # (4,) bool
    d_handle_m: float
    robot_plan_s: np.ndarray  # (4,) the planner's nominal robot time, by color
    robot_exec_s: np.ndarray  # (4,) the simulated robot's action time, by color
    robot_return_exec_s: np.ndarray  # (20,) simulated time of returning a wrong block, by spot
    human_stock: int
    robot_stock: int

    def human_time(self, speed: float) -> np.ndarray:
        """(4,) human action time by color of the block carried, at a speed in m/s."""
        return (self.human_trip_m + self.d_handle_m) / speed

    def human_spot_time(self, speed: float) -> np.ndarray:
        """(20,) human time of each spot with its correct color."""
        return self.human_time(speed)[self.colors]

    def robot_spot_plan(self) -> np.ndarray:
        """(20,) planner robot time of each spot; also the planner's return time."""
        return self.robot_plan_s[self.colors]


def _by_color(table: dict, values: dict, key: str) -> np.ndarray:
    out = []
    for c in task.COLORS:
        if c not in table:
            raise ValueError(f"{key}: no table given for color {c!r}; colors are {list(task.COLORS)}")
        t = table[c]
        if t not in values:
            raise ValueError(f"{key}.{c}={t!r}: unknown table; allowed: {sorted(values)}")
        out.append(float(values[t]))
    return np.asarray(out)


def build(scenario_cfg, robot_cfg) -> Scenario:
    """Scenario arrays from the ``scenario`` and ``robot`` config sections."""
    patterns = load_patterns(scenario_cfg.patterns_file)
    if scenario_cfg.pattern not in patterns:
        raise ValueError(
            f"scenario.pattern={scenario_cfg.pattern!r}: unknown pattern; allowed: {sorted(patterns)}"
        )
    names = patterns[scenario_cfg.pattern]
    colors = np.asarray([task.COLORS.index(c) for c in names], dtype=np.int32)
    ht, rt = dict(scenario_cfg.human_table), dict(scenario_cfg.robot_table)
    human_trip = _by_color(ht, dict(scenario_cfg.human_trip_m), "scenario.human_table")
    robot_trip = _by_color(rt, dict(scenario_cfg.robot_trip_m), "scenario.robot_table")
    human_far = human_trip > human_trip.min()
    robot_far = robot_trip > robot_trip.min()
    plan = _by_color(rt, dict(robot_cfg.nominal_s), "robot.nominal_s")
    if robot_cfg.durations == "nominal":
        exec_s = plan
        ret = plan[colors]
    elif robot_cfg.durations == "measured":
        measured = dict(robot_cfg.measured_s)
        exec_s = _by_color(rt, measured, "robot.measured_s")
        ret = np.full(task.N_SPOTS, float(measured["return"]))
    else:
        raise ValueError(
            f"robot.durations={robot_cfg.durations!r}: allowed values are 'nominal' and 'measured'"
        )
    return Scenario(
        pattern=scenario_cfg.pattern,
        colors=colors,
        human_trip_m=human_trip,
        robot_trip_m=robot_trip,
        human_far=human_far,
        robot_far=robot_far,
        d_handle_m=float(scenario_cfg.d_handle_m),
        robot_plan_s=plan,
        robot_exec_s=np.asarray(exec_s, dtype=float),
        robot_return_exec_s=np.asarray(ret, dtype=float),
        human_stock=int(scenario_cfg.human_stock),
        robot_stock=int(scenario_cfg.robot_stock),
    )
