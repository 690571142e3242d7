"""The jitted engine against its executable twin (``reference_episode.py``), action log row for row.

The twin is a plain-Python, one-episode implementation of the episode rules
written from the paper's §III-IV and the 2022 code (and docs/model.md where they are silent).
Both are fed the same random draws (the twin walks the engine's PRNG stream)
and the same plans: at each robot decision the twin builds the planner's
``Decision`` from its own state and beliefs and asks the same host planner.
Every episode of a batch must then give the same action log (agent, act,
spot, color and wrong exactly; times to ``TIME_TOL``), the same status,
makespan, number of robot decisions and final beliefs.

The engine runs each world's episodes in batched ``simulate`` calls; the
decisions it plans are recorded on the way (``DecisionPool.decision``). A
twin decision is checked against the engine's decision of the same index:
states, busy spots and block availability exactly, the human's remaining time
to ``TIME_TOL``, updated belief means to ``BELIEF_TOL`` (fixed ones exactly).
Within those tolerances the two are the same decision, and the engine's copy
is what the planner is asked for: a plan depends on integer costs
rint(scale x cost), which float64 (twin) and float32 (engine) beliefs could
round apart. (Measured: with the twin planning its own float64 decisions the
648 grid episodes agree too; this guard costs nothing.) The plans then come
from the process's shared plan cache, so the twin solves nothing.

Cases: each world on the paper grid (P_follow x P_error x the three planners)
with two seeds, and one batch per world of the options the grid leaves off
(rejections H6, self-corrections H3, drift, another speed, scarce blocks, a
short time cap and event cap, a short log, a fixed p_assign). Duration noise
is left out: with it the engine computes the end of a placement's red light
and the end of the placement (both t + d by the rule) with float32 results
one ulp apart, so the tie rule of room kinematics is lost in some episodes
(see ``EngineQuirks`` in the twin and the twin's report).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import reference_episode as ref
from conftest import compose_cfg
from hrcsim.model import task
from hrcsim.planning import pool as pool_mod
from hrcsim.run import population, simulate

P_FOLLOW = (0.3, 0.6, 0.9)
P_ERROR = (0.1, 0.4, 0.8)
PLANNERS = ("adaptive", "nonadaptive_e0", "nonadaptive_e035")
TIME_TOL = 1e-3  # s, plus REL_TOL x t: the engine's clock is float32
REL_TOL = 1e-6
BELIEF_TOL = 1e-6  # belief means: float32 engine vs float64 twin
FINAL_BELIEF_TOL = 1e-5  # the episode table's final means (float32)
SHOW = 3  # mismatching episodes described in full in a failure message

COLUMNS = ("t_start", "t_end", "agent", "act", "spot", "color", "wrong", "sa_start", "sa_end", "pass_start",
           "pass_end")
TIME_COLS = [0, 1, 7, 8, 9, 10]
EXACT_COLS = [2, 3, 4, 5, 6]

KITTING_OPTIONS = (
    "human.p_reject=0.3", "human.p_self_correct=0.3", "human.speed=0.9",
    "human.drift.at_fraction=0.4", "human.drift.p_error=0.8",
    "scenario.human_stock=5", "scenario.robot_stock=1",
    "episode.timeout_s=460", "episode.max_events=38", "episode.log_actions=40",
    "estimator.pending_check=robot",  # sim2022's rule in the room; sim2022-options takes kitting's
)
SIM2022_OPTIONS = (
    "human.speed=1.0", "human.drift.at_fraction=0.3", "human.drift.p_follow=0.9",
    "scenario.human_stock=5", "episode.timeout_s=150", "episode.log_actions=40",
    "estimator.pending_check=action",
)

# What each case must exercise: (agent, act) pairs in the logs, and episode statuses.
H, R = 0, 1
GRID_ACTS = {(H, task.H_DO), (H, task.H_ASSIGN), (H, task.H_DO_ASSIGNED), (R, task.R_DO), (R, task.R_RETURN),
             (R, task.R_DO_ASSIGNED), (R, 2), (R, 6)}
# (id, world overrides, seeds, humans per cell and seed, cell changes, acts seen, statuses seen)
CASES = [
    ("kitting", ("scenario=kitting",), (0, 1), 6, {}, GRID_ACTS, {"done"}),
    ("sim2022", ("scenario=sim2022",), (0, 1), 6, {}, GRID_ACTS, {"done"}),
    ("kitting-options", ("scenario=kitting", *KITTING_OPTIONS), (3,), 2, {},
     GRID_ACTS | {(H, task.H_RETURN), (H, task.H_REJECT)}, {"done", "stuck", "timeout"}),
    ("sim2022-options", ("scenario=sim2022", *SIM2022_OPTIONS), (4,), 2, {"p_assign": 0.5}, GRID_ACTS,
     {"done", "timeout"}),
]


def _cells(overrides, change) -> list[population.Cell]:
    """The paper grid: every (P_follow, P_error) cell with each planner."""
    cells = []
    by_planner = {p: compose_cfg(*overrides, f"planner={p}") for p in PLANNERS}
    for pf in P_FOLLOW:
        for pe in P_ERROR:
            for p, c in by_planner.items():
                cell = population.cell_from_config(c.human, c.planner)
                cells.append(dataclasses.replace(cell, p_follow=pf, p_error=pe, **change))
    return cells


def _engine(cfg, cells, n):
    """One batched engine run, with the decisions it planned, per episode row in order."""
    recorded: dict[int, list] = {}
    original = pool_mod.DecisionPool.decision

    def decision(self, view, i, p_f, p_e):
        d = original(self, view, i, p_f, p_e)
        recorded.setdefault(int(i), []).append(d)
        return d

    pool_mod.DecisionPool.decision = decision
    try:
        r = simulate.simulate(cfg, cells, n)
    finally:
        pool_mod.DecisionPool.decision = original
    assert r.sharding["batches"] == 1, "rows of one batch: the recorded batch index is the episode row"
    return r, recorded


# ---------------------------------------------------------------------------
# Comparing


def _decision_diff(twin, eng, belief_tol) -> str | None:
    """How the twin's decision differs from the engine's, beyond float noise (None: the same)."""
    if eng is None:
        return "the engine took no decision here"
    out = []
    for f in ("state", "busy", "robot_can", "human_can"):
        a, b = np.asarray(getattr(twin, f)), np.asarray(getattr(eng, f))
        if not np.array_equal(a, b):
            spots = np.flatnonzero(a != b)
            out.append(f"{f} at spots {spots.tolist()}: twin {a[spots].tolist()}, engine {b[spots].tolist()}")
    if abs(twin.human_remaining - eng.human_remaining) > TIME_TOL:
        out.append(f"human_remaining: twin {twin.human_remaining:.4f}, engine {eng.human_remaining:.4f}")
    for f in ("p_f", "p_e"):
        if abs(getattr(twin, f) - getattr(eng, f)) > belief_tol:
            out.append(f"{f}: twin {getattr(twin, f):.8f}, engine {getattr(eng, f):.8f}")
    for f in ("t_h", "t_r"):
        if not np.allclose(getattr(twin, f), getattr(eng, f), rtol=0, atol=1e-9):
            out.append(f"{f} (planner durations) differ")
    for f in ("c_f", "c_v", "c_e"):
        if abs(getattr(twin, f) - getattr(eng, f)) > 1e-9:
            out.append(f"{f}: twin {getattr(twin, f)}, engine {getattr(eng, f)}")
    if twin.rules != eng.rules:
        out.append(f"rules: twin {twin.rules}, engine {eng.rules}")
    return "; ".join(out) or None


class SamePlanner:
    """The twin's plan function: checks each twin decision against the engine's, then plans it."""

    def __init__(self, pool, engine_decisions, adaptive):
        self.pool = pool
        self.engine = engine_decisions
        # Fixed beliefs must be exactly the configured values; updated ones are float64 in the twin
        # and float32 in the engine.
        self.belief_tol = BELIEF_TOL if adaptive else 0.0
        self.first_diff = None  # (decision index, what differs)

    def __call__(self, d, k):
        eng = self.engine[k] if k < len(self.engine) else None
        diff = _decision_diff(d, eng, self.belief_tol)
        if diff is None:
            d = eng  # the same decision: plan the engine's bits (see the module docstring)
        elif self.first_diff is None:
            self.first_diff = (k, diff)
        return self.pool.plan([d])[0][0]


def _fmt_row(r) -> str:
    if r is None:
        return "(no row)"
    agent = ("human", "robot")[int(r[2])]
    act = ("H" if int(r[2]) == 0 else "R") + str(int(r[3]))
    color = task.COLORS[int(r[5])] if 0 <= int(r[5]) < task.N_COLORS else int(r[5])
    s = f"{agent} {act} spot {int(r[4])} {color}{' WRONG' if r[6] else ''} t={r[0]:.4f}..{r[1]:.4f}"
    if not math.isnan(r[7]):
        s += f" light [{r[7]:.4f}, {r[8]:.4f})"
    if not math.isnan(r[9]):
        s += f" pass [{r[9]:.4f}, {r[10]:.4f})"
    return s


def _rows_equal(a, b) -> bool:
    if not np.array_equal(a[EXACT_COLS], b[EXACT_COLS]):
        return False
    ta, tb = a[TIME_COLS], b[TIME_COLS]
    if not np.array_equal(np.isnan(ta), np.isnan(tb)):
        return False
    ok = ~np.isnan(ta)
    return bool(np.all(np.abs(ta[ok] - tb[ok]) <= TIME_TOL + REL_TOL * np.abs(ta[ok])))


def _close(a, b, tol) -> bool:
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return abs(a - b) <= tol + REL_TOL * abs(a)


def _compare(row, eng_rows, ep, twin, planner, n_decisions) -> str | None:
    """Everything that differs in one episode, as text (None: the twin agrees)."""
    twin_rows = np.array([[float(x) for x in r] for r in twin.log], float).reshape(-1, len(COLUMNS))
    first = None
    for j in range(max(len(eng_rows), len(twin_rows))):
        if j >= len(eng_rows) or j >= len(twin_rows) or not _rows_equal(eng_rows[j], twin_rows[j]):
            first = j
            break
    problems = []
    if first is not None:
        ctx = [f"    {j:3d} both:   {_fmt_row(eng_rows[j])}" for j in range(max(0, first - 3), first)]
        e = eng_rows[first] if first < len(eng_rows) else None
        t = twin_rows[first] if first < len(twin_rows) else None
        problems.append("first differing log row %d:\n%s\n    %3d engine: %s\n    %3d twin:   %s" % (
            first, "\n".join(ctx), first, _fmt_row(e), first, _fmt_row(t)))
    if ep.status != twin.status:
        problems.append(f"status: engine {ep.status}, twin {twin.status}")
    if not _close(float(ep.makespan), twin.makespan, TIME_TOL):
        problems.append(f"makespan: engine {ep.makespan}, twin {twin.makespan}")
    if not _close(float(ep.t_end), twin.t_end, TIME_TOL):
        problems.append(f"t_end: engine {ep.t_end}, twin {twin.t_end}")
    if int(ep.n_actions_logged) != twin.n_logged:
        problems.append(f"actions finished: engine {int(ep.n_actions_logged)}, twin {twin.n_logged}")
    for f in ("n_assigned_to_human", "n_human_errors"):
        if int(getattr(ep, f)) != getattr(twin, f):
            problems.append(f"{f}: engine {int(getattr(ep, f))}, twin {getattr(twin, f)}")
    if n_decisions != len(twin.decisions):
        problems.append(f"robot decisions: engine {n_decisions}, twin {len(twin.decisions)}")
    for f, v in (("final_p_f", twin.p_f), ("final_p_e", twin.p_e)):
        if abs(float(getattr(ep, f)) - v) > FINAL_BELIEF_TOL:
            problems.append(f"{f}: engine {float(getattr(ep, f)):.7f}, twin {v:.7f}")
    if planner.first_diff is not None:
        k, what = planner.first_diff
        problems.append(f"first differing robot decision #{k}: {what}")
    return "\n  ".join(problems) or None


# ---------------------------------------------------------------------------


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
@pytest.mark.slow
def test_engine_matches_its_twin(case):
    name, overrides, seeds, n, change, want_acts, want_statuses = case
    base = ("dynamics=event", "solver.processes=1", *overrides)
    cells = _cells(base, change)
    failures, n_episodes, n_rows, statuses, acts = [], 0, 0, {}, set()
    for seed in seeds:
        cfg = compose_cfg(*base, f"seed={seed}")
        r, recorded = _engine(cfg, cells, n)
        world = ref.build_world(cfg)
        sc = simulate.build(cfg)[0]
        pool = pool_mod.DecisionPool(cfg.solver, cfg.planner, sc)  # the engine's shared plan cache
        table = population.episodes(cells, n)
        logs = {row: g[list(COLUMNS)].to_numpy(float) for row, g in r.actions.groupby("row")}
        acts |= set(zip(r.actions.agent.astype(int), r.actions.act.astype(int)))
        for row in range(len(table)):
            cell = table.cells[table.cell[row]]
            index = int(table.index[row])
            planner = SamePlanner(pool, recorded.get(row, []), cell.adaptive)
            twin = ref.run_episode(world, ref.Human.from_cell(cell), index, planner)
            ep = r.episodes.iloc[row]
            eng_rows = logs.get(row, np.zeros((0, len(COLUMNS))))
            diff = _compare(row, eng_rows, ep, twin, planner, len(recorded.get(row, [])))
            n_episodes += 1
            n_rows += len(eng_rows)
            statuses[ep.status] = statuses.get(ep.status, 0) + 1
            if diff is not None:
                failures.append(
                    f"episode row {row} (seed {seed}, PRNG stream {index}; P_follow {cell.p_follow}, "
                    f"P_error {cell.p_error}, planner {cell.planner}):\n  {diff}")
    assert not failures, (
        f"{name}: the engine and its twin disagree in {len(failures)} of {n_episodes} episodes; the first "
        f"{min(SHOW, len(failures))}:\n" + "\n".join(failures[:SHOW]))
    assert n_rows > 20 * n_episodes, "the logs compared are mostly empty"
    assert want_acts <= acts, f"{name}: actions never exercised: {sorted(want_acts - acts)}"
    assert want_statuses <= set(statuses), f"{name}: statuses never reached: {want_statuses - set(statuses)}"
    print(f"{name}: {n_episodes} episodes, {n_rows} log rows agree; statuses {statuses}")
