"""The world as static host-side arrays: the kitting room (the kitting room, paper §IV-A) or the 2022 simulation (the 2022 simulator).

A ``Scenario`` is built once from the config and never changes during a run:
the pattern's color per spot, where each agent fetches what, round-trip
distances, action times and block stocks. The engine and the planner read
the per-spot arrays (``*_spot*``), which both worlds fill: in the kitting
room a time depends on the color carried (which table it comes from), in the
2022 world on the spot (which workspace it is at). The per-color arrays
describe the kitting room's tables (the MJX room and the pictures use them).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from hrcsim.model import task

PATTERNS_IN_STUDY = ("B", "C", "D")


def load_patterns(path: str = "") -> dict[str, list[str]]:
    """Pattern name -> list of 20 color names (spot order of ``hrcsim.model.task``)."""
    if path:
        text = Path(path).read_text()
    else:
        text = (Path(__file__).resolve().parent.parent / "data" / "patterns.json").read_text()
    raw = json.loads(text)["patterns"]
    return {name: [c for ws in p["colors"] for c in ws] for name, p in raw.items()}


WORLDS = ("kitting", "sim2022")


@dataclass(frozen=True)
class Scenario:
    world: str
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
    # Per spot (and color carried): what the engine and the planner use in both worlds.
    human_trip_sc: np.ndarray  # (20, 4) human round trip (m) for spot s carrying color c
    human_far_spot: np.ndarray  # (20,) bool: the human's far candidates (its draws weigh them)
    robot_plan_spot: np.ndarray  # (20,) the planner's robot time per spot (also its return time)
    robot_exec_spot: np.ndarray  # (20,) the simulated robot's time per spot
    robot_trip_spot_m: np.ndarray  # (20,) robot round trip (m) of placing at the spot
    robot_return_trip_m: np.ndarray  # (20,) robot round trip (m) of returning the spot's wrong block
    robot_zone_s: np.ndarray | None = None  # (20,) sim2022: s the busy robot is near its table per leg
    shared_stock: bool = False  # one table for both agents: human_stock counts it
    release_on_selection: bool = False  # a taken spot releases its chain successor (sim2022)
    release_correction_on_start: bool = False  # a spot being cleared (R3) is free from the return's start
    human_exec_factor: np.ndarray | None = None  # (20,) executed / planned human time per spot (sim2022 as_run)
    # sim2022, for its MJX scene (dynamics=mjx): the robot's speed and the radius of the table
    # exclusion around the robot's table, in metres (pixels x m_per_px); None in the kitting room.
    robot_speed_mps: float | None = None
    table_zone_m: float | None = None

    def human_time(self, speed: float) -> np.ndarray:
        """(4,) kitting: human action time by color of the block carried, at a speed in m/s."""
        return (self.human_trip_m + self.d_handle_m) / speed

    def human_spot_time(self, speed: float) -> np.ndarray:
        """(20,) human time of each spot with its correct color."""
        trip = self.human_trip_sc[np.arange(task.N_SPOTS), self.colors]
        return (trip + self.d_handle_m) / speed

    def robot_spot_plan(self) -> np.ndarray:
        """(20,) planner robot time of each spot; also the planner's return time."""
        return self.robot_plan_spot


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


def build(scenario_cfg, robot_cfg, human_speed: float = 1.2) -> Scenario:
    """Scenario arrays from the ``scenario`` and ``robot`` config sections.

    ``human_speed``: the planner's human speed (m/s), the reference of
    ``scenario.robot_time_ratio``.
    """
    world = str(scenario_cfg.name)
    if world not in WORLDS:
        raise ValueError(f"scenario.name={world!r}: unknown world; allowed: {list(WORLDS)}")
    scen = _sim2022(scenario_cfg) if world == "sim2022" else _kitting(scenario_cfg, robot_cfg)
    ratio = scenario_cfg.robot_time_ratio
    if ratio is not None:
        scen = with_time_ratio(scen, float(ratio), human_speed)
    return scen


def time_ratio(scen: Scenario, human_speed: float = 1.2) -> float:
    """Total planned robot time over total human time of the 20 subtasks, at the planner's speed."""
    return float(scen.robot_plan_spot.sum() / scen.human_spot_time(human_speed).sum())


def with_time_ratio(scen: Scenario, ratio: float, human_speed: float = 1.2) -> Scenario:
    """The scenario with every robot time (planned and executed) scaled to the given time ratio."""
    f = ratio / time_ratio(scen, human_speed)
    zone = None if scen.robot_zone_s is None else scen.robot_zone_s * f
    return replace(
        scen,
        robot_plan_s=scen.robot_plan_s * f,
        robot_exec_s=scen.robot_exec_s * f,
        robot_return_exec_s=scen.robot_return_exec_s * f,
        robot_plan_spot=scen.robot_plan_spot * f,
        robot_exec_spot=scen.robot_exec_spot * f,
        robot_zone_s=zone,
    )


def _sim2022(cfg) -> Scenario:
    """The paper's 2022 simulation world (the 2022 simulator): durations by workspace, one shared table."""
    g = cfg.sim2022
    colors = np.asarray([task.COLORS.index(c) for ws in g.colors for c in ws], dtype=np.int32)
    ws = np.arange(task.N_SPOTS) // task.SPOTS_PER_WORKSPACE
    d_h = np.linalg.norm(np.asarray(g.human_ws_px, float) - np.asarray(g.human_table_px, float), axis=1)
    d_r = np.linalg.norm(np.asarray(g.robot_ws_px, float) - np.asarray(g.robot_table_px, float), axis=1)
    m = float(g.m_per_px)
    human_trip = (2.0 * d_h * m)[ws]  # metres: at the nominal speed this is 2 d_h / human_px_per_s
    robot_t = (2.0 * d_r / float(g.robot_px_per_s) + float(g.robot_extra_s))[ws]
    robot_trip = (2.0 * d_r * m)[ws]
    far = np.isin(ws + 1, np.asarray(list(g.human_far_ws), int))
    robot_exec = robot_t.copy()
    human_factor = None
    timing = str(g.timing)
    if timing == "as_run":
        # Human legs last round(d / v) whole seconds, in 16 steps a second less one; the carry leg's
        # steps are slower. The robot moves in fixed steps until it is within robot_arrive_px.
        steps = 16 * np.rint(d_h / float(g.human_px_per_s)) - 1
        human_run = steps * (float(g.carry_step_s) + float(g.step_s))
        human_factor = (human_run / (2.0 * d_h / float(g.human_px_per_s)))[ws]
        legs = np.ceil((d_r - float(g.robot_arrive_px)) / float(g.robot_step_px))
        robot_exec = (2.0 * legs * float(g.step_s))[ws]
    elif timing != "nominal":
        raise ValueError(f"scenario.sim2022.timing={timing!r}: allowed: ['nominal', 'as_run']")
    zone = np.full(task.N_SPOTS, float(g.table_zone_px) / float(g.robot_px_per_s))
    by_color = np.full(task.N_COLORS, np.nan)
    return Scenario(
        world="sim2022",
        pattern="sim2022",
        colors=colors,
        human_trip_m=by_color,
        robot_trip_m=by_color,
        human_far=np.zeros(task.N_COLORS, bool),
        robot_far=np.zeros(task.N_COLORS, bool),
        d_handle_m=0.0,
        robot_plan_s=by_color,
        robot_exec_s=by_color,
        robot_return_exec_s=robot_exec.copy(),
        human_stock=int(cfg.human_stock),
        robot_stock=int(cfg.robot_stock),
        human_trip_sc=np.repeat(human_trip[:, None], task.N_COLORS, axis=1),
        human_far_spot=far,
        robot_plan_spot=robot_t,
        robot_exec_spot=robot_exec,
        robot_trip_spot_m=robot_trip,
        robot_return_trip_m=robot_trip.copy(),
        robot_zone_s=zone,
        shared_stock=bool(cfg.shared_stock),
        release_on_selection=bool(cfg.release_on_selection),
        release_correction_on_start=bool(cfg.release_correction_on_start),
        human_exec_factor=human_factor,
        robot_speed_mps=float(g.robot_px_per_s) * m,
        table_zone_m=float(g.table_zone_px) * m,
    )


def _kitting(scenario_cfg, robot_cfg) -> Scenario:
    """The user-study room (the kitting room, paper §IV-A): durations by the table each color comes from."""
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
    near_robot = robot_trip.min()
    return Scenario(
        world="kitting",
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
        human_trip_sc=np.repeat(human_trip[None, :], task.N_SPOTS, axis=0),
        human_far_spot=human_far[colors],
        robot_plan_spot=plan[colors],
        robot_exec_spot=np.asarray(exec_s, dtype=float)[colors],
        robot_trip_spot_m=robot_trip[colors],
        # A returned block goes to the conveyor, beside the robot's near table.
        robot_return_trip_m=np.full(task.N_SPOTS, near_robot),
        shared_stock=bool(scenario_cfg.shared_stock),
        release_on_selection=bool(scenario_cfg.release_on_selection),
        release_correction_on_start=bool(scenario_cfg.release_correction_on_start),
    )
