"""Offline allocation and the calibration of the human's handling distance (the kitting room, paper §IV-A).

Ignoring following preference and errors, the best split of the 20 spots
between a human walking at a given speed and the robot is a small
two-machine scheduling problem with chain precedence. The study's offline
result (the robot takes four pink blocks at 1.2 m/s, five pink and one green
at 0.7 m/s, for every pattern) pins down ``d_handle``, the distance that
stands in for the human's picking, scanning and placing time; the
calibration below searches candidate values for it. The joint model is
solved exactly (makespan first, then least total human time), so the
result does not depend on the solver's search.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from ortools.sat.python import cp_model

from hrcsim.model import scenario as scenario_mod
from hrcsim.model import task
from hrcsim.config import RobotConfig, ScenarioConfig

# The study's offline result (the kitting room, paper §IV-A): robot share by color at each human speed (m/s).
CALIBRATION_TARGETS = {1.2: {"pink": 4}, 0.7: {"pink": 5, "green": 1}}

OFFLINE_WORKERS = 8  # CP-SAT threads of the offline solve (several times faster than one here)
OFFLINE_TIME_LIMIT_S = 120.0  # one-off solve that must be proven optimal
MAKESPAN_DECIMALS = 2


def _counts(colors: np.ndarray, mask: np.ndarray) -> dict:
    return {c: int(np.sum(mask & (colors == k))) for k, c in enumerate(task.COLORS)}


def offline_allocation(
    scenario,
    speed: float,
    solver_cfg,
    time_limit_s: float = OFFLINE_TIME_LIMIT_S,
    num_workers: int = OFFLINE_WORKERS,
) -> dict:
    """Makespan-optimal split of all 20 spots, as a JSON-ready dict.

    The solve must prove optimality within ``time_limit_s`` (it is one-off,
    so the limit is generous and separate from the per-decision limit).
    """
    scale = int(solver_cfg.cost_scale)
    colors = np.asarray(scenario.colors)
    th = np.rint(scenario.human_time(speed)[colors] * scale).astype(int)
    tr = np.rint(scenario.robot_spot_plan() * scale).astype(int)
    horizon = int(np.maximum(th, tr).sum())

    m = cp_model.CpModel()
    start = [m.new_int_var(0, horizon, f"s{i}") for i in range(task.N_SPOTS)]
    end = [m.new_int_var(0, horizon, f"e{i}") for i in range(task.N_SPOTS)]
    human = [m.new_bool_var(f"h{i}") for i in range(task.N_SPOTS)]
    h_iv, r_iv = [], []
    for i in range(task.N_SPOTS):
        h_iv.append(m.new_optional_interval_var(start[i], int(th[i]), end[i], human[i], f"h{i}"))
        r_iv.append(m.new_optional_interval_var(start[i], int(tr[i]), end[i], human[i].Not(), f"r{i}"))
    for i, p in enumerate(task.predecessor()):
        if p >= 0:
            m.add(start[i] >= end[p])
    m.add_no_overlap(h_iv)
    m.add_no_overlap(r_iv)
    makespan = m.new_int_var(0, horizon, "makespan")
    m.add_max_equality(makespan, end)
    human_time = sum(int(th[i]) * human[i] for i in range(task.N_SPOTS))
    robot_time = sum(int(tr[i]) * human[i].Not() for i in range(task.N_SPOTS))
    # Lexicographic: makespan, then total human time (the kitting room, paper §IV-A), then total
    # robot time, which separates colors of equal human time (pink / blue,
    # green / orange) so that the color counts do not depend on the search.
    w_human = int(tr.sum()) + 1
    w_makespan = (int(th.sum()) + 1) * w_human
    m.minimize(w_makespan * makespan + w_human * human_time + robot_time)

    solver = cp_model.CpSolver()
    solver.parameters.max_time_in_seconds = float(time_limit_s)
    solver.parameters.random_seed = int(solver_cfg.seed)
    solver.parameters.num_workers = int(num_workers)
    res = solver.solve(m)
    if res != cp_model.OPTIMAL:
        raise RuntimeError(
            f"offline allocation for pattern {scenario.pattern} at {speed} m/s not solved to optimality "
            f"({solver.status_name(res)}); raise time_limit_s (now {time_limit_s})"
        )
    is_human = np.array([solver.boolean_value(h) for h in human])
    return {
        "pattern": scenario.pattern,
        "speed": float(speed),
        "makespan": round(solver.value(makespan) / scale, MAKESPAN_DECIMALS),
        "robot": _counts(colors, ~is_human),
        "human": _counts(colors, is_human),
    }


def _meets(robot_counts: dict, target: dict) -> bool:
    return all(robot_counts[c] == target.get(c, 0) for c in task.COLORS)


def calibrate_handling(
    candidates,
    solver_cfg,
    patterns=scenario_mod.PATTERNS_IN_STUDY,
    targets: dict = CALIBRATION_TARGETS,
    scenario_cfg: ScenarioConfig | None = None,
    robot_cfg: RobotConfig | None = None,
    time_limit_s: float = OFFLINE_TIME_LIMIT_S,
    num_workers: int = OFFLINE_WORKERS,
) -> list[float]:
    """The candidate d_handle values (m) for which every pattern meets every target split."""
    base = scenario_cfg if scenario_cfg is not None else ScenarioConfig()
    robot_cfg = robot_cfg if robot_cfg is not None else RobotConfig()
    passing = []
    for d_handle in candidates:
        ok = True
        for pattern in patterns:
            cfg = dataclasses.replace(base, pattern=pattern, d_handle_m=float(d_handle))
            sc = scenario_mod.build(cfg, robot_cfg)
            for speed, target in targets.items():
                out = offline_allocation(sc, speed, solver_cfg, time_limit_s, num_workers)
                if not _meets(out["robot"], target):
                    ok = False
                    break
            if not ok:
                break
        if ok:
            passing.append(float(d_handle))
    return passing
