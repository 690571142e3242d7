"""Host-side robot planner: CP-SAT allocation, then CP-SAT scheduling (the paper's planner, §IV-B).

Each time the robot is idle the episode engine hands the planner a
``Decision`` (plain numpy arrays: spot states, who is busy where, the
planner's action times, which colors each agent still holds, the belief
means and the cost constants). The planner answers with a ``Plan``: which
human assignments to reject, which spots to assign to the human now, and
which physical action the robot starts now.

Two small CP-SAT models are solved per decision:

* allocation: a boolean per remaining subtask (1 = human) minimising the
  larger of the two agents' cost loads, ties broken toward less human time;
* scheduling: interval variables on the two agents for the allocation just
  found, with chain precedence, allocation subtasks (instantaneous tablet
  actions) and correction subtasks (returning a wrong block), minimising the
  makespan, ties broken toward the shortest first robot action. Allocation
  subtasks are placed at their earliest time after the solve (they use no
  agent's time, so nothing else depends on them): the robot tells the human
  every spot of theirs that is feasible now.

If no schedule exists for an allocation, that allocation is excluded by a
no-good clause and the allocation is solved again, a bounded number of
times, before a greedy fallback. Everything is integer-scaled
(``cost_scale`` units per second) and solved with a fixed seed, so the same
decision gives the same plan. Action times are rounded to solver units
before anything else, so a plan depends only on its canonical cache key;
plans are cached because many decisions repeat across simulated humans. This module must not import
JAX: it runs in plain host processes.

The deterministic-time limit (``solver.deterministic_limit``) is what makes a
limited solve repeat; the wall-clock limit (``solver.time_limit_s``) is only a
backstop. A solve that the wall clock stopped depends on the machine's load:
its plan says so (``Plan.wall_limited``) and is kept out of every cache and of
the schedule memo, so a loaded machine cannot hand it to later decisions or cells.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, replace
from typing import Iterable, Optional, Sequence

import numpy as np
from ortools.sat.python import cp_model

from hrcsim.config import (ALLOCATIONS, ASSIGN_WHEN, BUILDS, FIRST_ACTION, FIXED_ALLOCATION,  # noqa: F401
                           KEEP_ONE_ASSIGNED, KEEP_STARTABLE, ROBOT_SWITCH, SCHEDULE_LAGS,
                           STARTABLE_TIES)
from hrcsim.model import task

STATUS_OPTIMAL = "optimal"
STATUS_FEASIBLE = "feasible"
STATUS_FALLBACK = "fallback"
STATUS_IDLE = "idle"

NOT_IN_I = -1  # allocation code of a spot that is not a remaining subtask
Q_HUMAN = 1
Q_ROBOT = 0

CANON_DECIMALS = 9  # rounding of probabilities and cost constants in the cache key
# CP-SAT's LP relaxation is weak for the disjunctive scheduling model and
# costs more than it prunes there (measured: p99 of a schedule solve 47 ms
# with it, 8 ms without; same optima); the allocation keeps the default.
SCHEDULE_LINEARIZATION_LEVEL = 0
# planner.schedule_lags=code2022, the 2022 scheduler's timing (lead-follow-cobot-simulation at 74a1c57):
LAG2022_HUMAN_START_S = 3.0  # a human subtask's start is at least 3 (planner.py:261, lowBound=3)
LAG2022_ASSIGN_S = 2.0  # the assignment subtask: it lasts 2 s (tasks.py:193) and starts 2 s after the spot's
#                         chain predecessor starts (tasks.py:191; planner.py:306-307), the spot after it (:298)
# Not taken: its integer starts (planner.py:259-263, LpInteger). As a CP-SAT domain of whole seconds they
# made a decision about 20 times slower (3.3 -> 67 ms on benchmarks/data/sample_decisions.npz); they move a
# start by under a second.
# Set on both models: symmetry detection and probing find nothing to use in
# models this small and cost about a tenth of a solve (benchmarks/README.md).
SEARCH_PARAMS = {"symmetry_level": 0, "cp_model_probing_level": 0}

SCHEDULE_MEMO_MAX = 100_000  # schedules kept per planner (about 1 kB each); when full, the oldest half goes

_PRED = task.predecessor()


class _Model(cp_model.CpModel):
    """A CpModel without OR-Tools' pre-PEP8 aliases.

    ``CpModel.__init__`` (OR-Tools 9.15) walks ``dir(self)`` and binds about
    60 deprecated camelCase wrappers to every new model: 0.4 ms a model, two
    models a decision, about a fifth of a decision's time (benchmarks/README.md).
    The planner uses only the snake_case API, so it skips that step.
    tests/planning/test_planner.py pins the private method this overrides.
    """

    def _add_pre_pep8_methods(self) -> None:
        pass
_REDO_STATES = (task.INITIAL, task.ASSIGNED_HUMAN, task.ASSIGNED_ROBOT_CORRECT)
_REDO = np.isin(np.arange(len(task.STATE_NAMES)), _REDO_STATES)  # by state code: np.isin is slow on 20 spots


@dataclass(frozen=True)
class Decision:
    """One robot decision, as plain numpy arrays (built by the episode engine)."""

    state: np.ndarray  # (20,) int spot states (task.py codes)
    busy: np.ndarray  # (20,) int: BUSY_HUMAN where the human works physically now, else BUSY_NONE
    human_remaining: float  # seconds left of the human's current physical action (0 if none)
    t_h: np.ndarray  # (20,) planner's human time per spot, seconds
    t_r: np.ndarray  # (20,) planner's robot time per spot (also its return time)
    robot_can: np.ndarray  # (20,) bool: the robot holds a block of that spot's color
    human_can: np.ndarray  # (20,) bool
    p_f: float
    p_e: float
    c_f: float
    c_v: float
    c_e: float
    rules: "Rules" = None  # planner rules of the world (None: the defaults)


@dataclass(frozen=True)
class Rules:
    """The planner's rules that differ between worlds or are kept as options (config ``planner``).

    ``keep_startable``: when "the robot keeps one startable subtask" applies
    (no_correction: only while no wrong block awaits its correction; always).
    ``preassign``: a spot whose chain predecessor the human has in hand may
    be assigned now. ``robot_switch``: the robot-side penalty of a spot
    assigned to the human (cv: c_v; tr_pf: t_r * p_f). ``correction_load``:
    pending corrections add to the robot's load in the allocation.
    ``reference_fixed``: a non-adaptive decision's allocation is the 2022 code's
    non-adaptive block (human t_h, robot t_r (1 + x_human)), its error term multiplied by the
    literal 0 of that block, or with ``reference_error`` by the planner's fixed p_e.
    ``first_action``: the tie-break among makespan-optimal schedules for the
    robot's first action (``first_action_ties``). ``startable_ties``: the
    tie-break among allocations of equal z and human time for the spots in U
    (``allocation_tiebreak``). ``keep_one_assigned``: whether the spots assigned to the human are in
    the set the robot keeps one of (include), or only when it holds no other spot (fallback: the
    2022 code, planner.py:141-147, 207-213).
    """

    keep_startable: str = "no_correction"
    preassign: bool = True
    robot_switch: str = "cv"
    correction_load: bool = True
    assign_when: str = "feasible"
    assign_lag_s: float = 0.0
    release_on_selection: bool = False
    reference_fixed: bool = False
    reference_error: bool = False
    first_action: str = "shortest"
    startable_ties: str = "solver"
    keep_one_assigned: str = "include"
    schedule_lags: str = "none"

    def key(self) -> bytes:
        return (f"{KEEP_STARTABLE.index(self.keep_startable)}{int(self.preassign)}"
                f"{ROBOT_SWITCH.index(self.robot_switch)}{int(self.correction_load)}"
                f"{ASSIGN_WHEN.index(self.assign_when)}{self.assign_lag_s!r}{int(self.release_on_selection)}"
                f"{int(self.reference_fixed)}{int(self.reference_error)}{FIRST_ACTION.index(self.first_action)}"
                f"{STARTABLE_TIES.index(self.startable_ties)}{KEEP_ONE_ASSIGNED.index(self.keep_one_assigned)}"
                f"{SCHEDULE_LAGS.index(self.schedule_lags)}").encode()


DEFAULT_RULES = Rules()


def rules_from_config(planner_cfg, release_on_selection: bool = False) -> Rules:
    """``Rules`` from a planner config section and the world's precedence rule
    (``scenario.release_on_selection``)."""
    r = Rules(
        keep_startable=str(planner_cfg.keep_startable),
        preassign=bool(planner_cfg.preassign),
        robot_switch=str(planner_cfg.robot_switch),
        correction_load=bool(planner_cfg.correction_load),
        assign_when=str(planner_cfg.assign_when),
        assign_lag_s=float(planner_cfg.assign_lag_s),
        release_on_selection=bool(release_on_selection),
        first_action=str(planner_cfg.first_action),
        startable_ties=str(planner_cfg.startable_ties),
        keep_one_assigned=str(planner_cfg.keep_one_assigned),
        schedule_lags=str(planner_cfg.schedule_lags),
    )
    if r.assign_when not in ASSIGN_WHEN:
        raise ValueError(f"planner.assign_when={r.assign_when!r}: allowed: {list(ASSIGN_WHEN)}")
    if r.keep_startable not in KEEP_STARTABLE:
        raise ValueError(f"planner.keep_startable={r.keep_startable!r}: allowed: {list(KEEP_STARTABLE)}")
    if r.robot_switch not in ROBOT_SWITCH:
        raise ValueError(f"planner.robot_switch={r.robot_switch!r}: allowed: {list(ROBOT_SWITCH)}")
    if r.first_action not in FIRST_ACTION:
        raise ValueError(f"planner.first_action={r.first_action!r}: allowed: {list(FIRST_ACTION)}")
    if r.startable_ties not in STARTABLE_TIES:
        raise ValueError(f"planner.startable_ties={r.startable_ties!r}: allowed: {list(STARTABLE_TIES)}")
    if r.keep_one_assigned not in KEEP_ONE_ASSIGNED:
        raise ValueError(f"planner.keep_one_assigned={r.keep_one_assigned!r}: allowed: {list(KEEP_ONE_ASSIGNED)}")
    if r.schedule_lags not in SCHEDULE_LAGS:
        raise ValueError(f"planner.schedule_lags={r.schedule_lags!r}: allowed: {list(SCHEDULE_LAGS)}")
    return r


def allocation_tiebreak(rules: Rules, n_items: int) -> tuple[int, int]:
    """(w, s): the allocation objective becomes w * (weight * z + human time) + s * (the human's spots in U).

    With ``startable_ties=solver`` (w, s) = (1, 0), the objective as it was. Otherwise s = +1 (robot) or
    -1 (human) and w = n_items + 1 > |s * count|, so z and human time stay first."""
    if rules.startable_ties == "solver":
        return 1, 0
    return n_items + 1, (1 if rules.startable_ties == "robot" else -1)


@dataclass(frozen=True)
class Plan:
    """What the robot does now."""

    reject: np.ndarray  # (20,) bool: R6 on every ASSIGNED_ROBOT_WRONG spot
    assign: np.ndarray  # (20,) bool: R2 issued now
    action: int  # R_NONE / R_DO / R_RETURN / R_DO_ASSIGNED
    spot: int  # spot of that action, -1 for R_NONE
    status: str  # optimal | feasible | fallback | idle
    retries: int  # no-good re-allocations made
    makespan: float  # scheduled makespan, seconds (nan for fallback / idle)
    solve_s: float  # wall time of this decision's solves (0 on a cache hit)
    excluded: tuple = ()  # spots left out of I: no agent holds their block (or a blocked predecessor's)
    # A solve of this decision was stopped by the wall-clock backstop (solver.time_limit_s), not by the
    # deterministic limit: the plan may differ on a less loaded machine, so it is never cached or shared.
    wall_limited: bool = False


@dataclass(frozen=True)
class SolveParams:
    """Limits and seed applied to every CP-SAT solve."""

    time_limit_s: float = 2.0
    seed: int = 0
    num_workers: int = 1
    presolve: bool = False  # off: about a third faster on these small models, same optima
    deterministic_limit: float = 0.0  # CP-SAT deterministic time units; 0 = none (reproducible limit)
    allocation: str = "items"  # solver.allocation (ALLOCATIONS)


@dataclass(frozen=True)
class Instance:
    """A decision reduced to the sets and integer durations the models use."""

    state: np.ndarray  # (20,) states after rejects (rejected spots are INITIAL)
    reject: np.ndarray  # (20,) bool
    in_i: np.ndarray  # (20,) bool: remaining subtasks I
    corr: np.ndarray  # (20,) bool: misplaced spots with a correction subtask
    startable: np.ndarray  # (20,) bool: U, spots the robot could start now by placing a block
    keep_one: np.ndarray  # (20,) bool: the part of U of "the robot keeps one startable subtask" (keep_one_assigned)
    pred_ready: np.ndarray  # (20,) bool: first in chain, or predecessor placed correctly and not in hand
    pred_taken: np.ndarray  # (20,) bool: predecessor in the human's hand, and pre-assignment is on
    excluded: np.ndarray  # (20,) bool
    human_busy: np.ndarray  # (20,) bool
    dh: np.ndarray  # (20,) int human durations, scaled
    dr: np.ndarray  # (20,) int robot durations (and return durations), scaled
    busy_end: int  # end of the human's current physical action, scaled (0 if none)
    human_start_min: int  # earliest start of a human placement, scaled (planner.schedule_lags)
    assign_lead: int  # a newly assigned spot starts this long after its remaining predecessor starts, scaled
    robot_can: np.ndarray
    human_can: np.ndarray
    p_f: float
    p_e: float
    c_f: float
    c_v: float
    c_e: float
    rules: Rules = DEFAULT_RULES


@dataclass(frozen=True)
class Schedule:
    """Start times of one solved schedule, in scaled time units (-1 = no such subtask)."""

    status: str  # optimal | feasible
    makespan: int
    q: np.ndarray  # (20,) allocation scheduled
    start: np.ndarray  # (20,) start of each spot's placement
    end: np.ndarray
    alloc_start: np.ndarray  # (20,) time of the allocation subtask tau^a
    corr_start: np.ndarray  # (20,) start of the correction subtask tau^e
    corr_end: np.ndarray
    busy_end: int
    first_robot: tuple  # ("place" | "correct", spot) started at 0, or () when none


def costs(planner_cfg, t_h_max: float, t_r_max: float) -> tuple[float, float, float]:
    """Cost constants (c_f, c_v, c_e) from the planner config and the largest action times."""
    c_f = planner_cfg.cf_factor * (float(t_r_max) + float(t_h_max))
    return c_f, c_f, planner_cfg.ce_factor * c_f


def _scaled(seconds: np.ndarray, scale: int) -> np.ndarray:
    """Durations as integer time units, at least one unit each."""
    return np.maximum(1, np.rint(np.asarray(seconds, dtype=float) * scale)).astype(np.int64)


def _canon(x: float) -> float:
    return round(float(x), CANON_DECIMALS)


def prepare(d: Decision, scale: int) -> Instance:
    """Apply the rejects and derive I, the corrections, U and scaled durations."""
    state = np.asarray(d.state, dtype=np.int64)
    reject = state == task.ASSIGNED_ROBOT_WRONG
    st = np.where(reject, task.INITIAL, state)
    human_busy = np.asarray(d.busy) == task.BUSY_HUMAN
    robot_can = np.asarray(d.robot_can, dtype=bool)
    human_can = np.asarray(d.human_can, dtype=bool)
    cand = (st != task.PLACED_CORRECT) & ~human_busy
    nobody = cand & ~robot_can & ~human_can
    excluded = np.zeros(task.N_SPOTS, dtype=bool)
    for i in range(task.N_SPOTS):  # chain order: a predecessor is always seen first
        p = _PRED[i]
        excluded[i] = cand[i] and (nobody[i] or (p >= 0 and excluded[p]))
    in_i = cand & ~excluded
    corr = (st == task.MISPLACED) & ~human_busy
    pred_ready = np.array(
        [p < 0 or (st[p] == task.PLACED_CORRECT and not human_busy[p]) for p in _PRED]
    )
    rules = d.rules or DEFAULT_RULES
    # In the human's hand: it is placing a block there (not removing a wrong one).
    in_hand = np.array([p >= 0 and bool(human_busy[p]) and st[p] != task.MISPLACED for p in _PRED])
    # The 2022 world's precedence: a taken predecessor already releases the spot, for the robot too.
    startable = in_i & robot_can & _REDO[st] & (pred_ready | (in_hand & rules.release_on_selection))
    pred_taken = in_hand & (rules.preassign or rules.release_on_selection)
    keep_one = startable
    if rules.keep_one_assigned == "fallback":  # The 2022 code: U without the spots assigned to the human, if any
        unassigned = startable & (st != task.ASSIGNED_HUMAN)
        keep_one = unassigned if unassigned.any() else startable
    busy_end = int(np.rint(max(0.0, float(d.human_remaining)) * scale))
    lags = rules.schedule_lags == "code2022"
    if human_busy.any():
        busy_end = max(1, busy_end)  # the action is not over at the decision time
    return Instance(
        state=st,
        reject=reject,
        in_i=in_i,
        corr=corr,
        startable=startable,
        keep_one=keep_one,
        pred_ready=pred_ready,
        pred_taken=pred_taken,
        excluded=excluded,
        human_busy=human_busy,
        dh=_scaled(d.t_h, scale),
        dr=_scaled(d.t_r, scale),
        busy_end=busy_end,
        human_start_min=int(round(LAG2022_HUMAN_START_S * scale)) if lags else 0,
        assign_lead=int(round(2 * LAG2022_ASSIGN_S * scale)) if lags else 0,
        robot_can=robot_can,
        human_can=human_can,
        p_f=_canon(d.p_f),
        p_e=_canon(d.p_e),
        c_f=_canon(d.c_f),
        c_v=_canon(d.c_v),
        c_e=_canon(d.c_e),
        rules=rules,
    )


def _solver(params: SolveParams, linearization_level: Optional[int] = None) -> cp_model.CpSolver:
    """A CP-SAT solver with the time limit, seed and threads of every planner solve."""
    s = cp_model.CpSolver()
    s.parameters.max_time_in_seconds = float(params.time_limit_s)
    s.parameters.random_seed = int(params.seed)
    s.parameters.num_workers = int(params.num_workers)
    if params.deterministic_limit > 0:
        s.parameters.max_deterministic_time = float(params.deterministic_limit)
    s.parameters.cp_model_presolve = bool(params.presolve)
    # CP-SAT would otherwise install its own C-level SIGINT handler (and leave it installed):
    # Ctrl-C would stop one search early instead of interrupting the run (issue 7).
    s.parameters.catch_sigint_signal = False
    for k, v in SEARCH_PARAMS.items():
        setattr(s.parameters, k, v)
    if linearization_level is not None:
        s.parameters.linearization_level = int(linearization_level)
    return s


class _WallStops(threading.local):
    """Solves of this thread that the wall clock stopped (read by Planner around each decision; per
    thread, so that planning threads (solver.threads) do not flag each other's plans)."""

    n = 0


_WALL_STOPS = _WallStops()


def count_wall_stop() -> None:
    _WALL_STOPS.n += 1



def wall_stops() -> int:
    """How many CP-SAT solves of this thread the wall-clock backstop has stopped so far."""
    return _WALL_STOPS.n


def stopped_by_wall(solver: cp_model.CpSolver, res: int, params: SolveParams) -> bool:
    """Whether a solve ended by a limit (no proof of optimality or infeasibility) that was the wall
    clock's: the deterministic limit is off, or the search had not used it up."""
    if res not in (cp_model.FEASIBLE, cp_model.UNKNOWN):
        return False
    return not (params.deterministic_limit > 0 and solver.deterministic_time >= params.deterministic_limit)


def _run(solver: cp_model.CpSolver, m: cp_model.CpModel, params: SolveParams) -> int:
    """``solver.solve(m)``, counting a stop by the wall clock (``wall_stops``)."""
    res = solver.solve(m)
    if stopped_by_wall(solver, res, params):
        count_wall_stop()
    return res


def allocation_costs(inst: Instance, scale: int) -> tuple[np.ndarray, np.ndarray, int]:
    """Per-spot integer costs (human side, robot side) and the robot's correction load.

    round(scale * cost in seconds), with the action times already in solver units.
    """
    x_robot = (inst.state == task.ASSIGNED_ROBOT_CORRECT).astype(float)
    x_human = (inst.state == task.ASSIGNED_HUMAN).astype(float)
    if inst.rules.reference_fixed:  # The 2022 code's non-adaptive block: t_h; t_r (1 + x_human) (+ p_e c_e)
        ch = inst.dh.astype(float)
        cr = inst.dr * (1.0 + x_human)
        if inst.rules.reference_error:  # the error term with the planner's belief, not the block's literal 0
            cr = np.rint(cr + scale * inst.p_e * inst.c_e)
        load = int(inst.dr[inst.corr].sum()) if inst.rules.correction_load else 0
        return ch.astype(np.int64), cr.astype(np.int64), load
    ch = np.rint(inst.dh * inst.p_f + scale * (inst.c_f * (1.0 - inst.p_f) + inst.c_v * x_robot))
    if inst.rules.robot_switch == "tr_pf":  # The 2022 reference: t_r (1 + p_f x_human)
        cr = np.rint(inst.dr * (1.0 + inst.p_f * x_human) + scale * inst.p_e * inst.c_e)
    else:
        cr = np.rint(inst.dr + scale * (inst.p_e * inst.c_e + inst.c_v * x_human))
    load = int(inst.dr[inst.corr].sum()) if inst.rules.correction_load else 0
    return ch.astype(np.int64), cr.astype(np.int64), load


def _allocate(
    inst: Instance, scale: int, forbidden: Sequence[np.ndarray], params: SolveParams
) -> tuple[Optional[np.ndarray], str]:
    """Solve the allocation model; (q, status) or (None, reason)."""
    idx = [int(i) for i in np.flatnonzero(inst.in_i)]
    q_out = np.full(task.N_SPOTS, NOT_IN_I, dtype=np.int64)
    clauses = []
    for f in forbidden:
        f = np.asarray(f)
        if np.array_equal(f < 0, ~inst.in_i):  # only vectors over this I can match
            clauses.append(f)
    if not idx:
        if any(np.array_equal(f, q_out) for f in clauses):
            return None, "infeasible"
        return q_out, STATUS_OPTIMAL
    ch, cr, load = allocation_costs(inst, scale)
    if params.allocation == "classes" and not clauses:
        return _allocate_classes(inst, idx, ch, cr, load, params)
    m = _Model()
    q = {i: m.new_bool_var(f"q{i}") for i in idx}
    for i in idx:
        if not inst.robot_can[i]:
            m.add(q[i] == Q_HUMAN)
        if not inst.human_can[i]:
            m.add(q[i] == Q_ROBOT)
    ub = int(max(ch[idx].sum(), cr[idx].sum() + load))
    z = m.new_int_var(0, ub, "z")
    m.add(z >= sum(int(ch[i]) * q[i] for i in idx))
    m.add(z >= sum(int(cr[i]) * (1 - q[i]) for i in idx) + load)
    u = [i for i in idx if inst.startable[i]]
    keep = [i for i in idx if inst.keep_one[i]]
    if keep and keeps_startable(inst):
        m.add(sum(q[i] for i in keep) <= len(keep) - 1)
    for f in clauses:
        m.add_bool_or([q[i] if f[i] == Q_ROBOT else q[i].Not() for i in idx])
    human_time = sum(int(inst.dh[i]) * q[i] for i in idx)
    solver, res = _minimise_allocation(m, inst, idx, z, human_time, [q[i] for i in u], params)
    if res not in (cp_model.OPTIMAL, cp_model.FEASIBLE):
        return None, solver.status_name(res).lower()
    for i in idx:
        q_out[i] = int(solver.boolean_value(q[i]))
    return q_out, STATUS_OPTIMAL if res == cp_model.OPTIMAL else STATUS_FEASIBLE


def keeps_startable(inst: Instance) -> bool:
    """Whether "the robot keeps one startable subtask" applies: unless (default) a wrong block awaits
    its correction."""
    return inst.rules.keep_startable == "always" or not inst.corr.any()


def _minimise_allocation(m, inst: Instance, idx, z, human_time, startable, params: SolveParams):
    """Set the allocation objective (z first, then human time, then ``startable_ties`` on the human's
    spots in U) and solve: (solver, status)."""
    weight = int(inst.dh[idx].sum()) + 1  # keeps z primary over the human-time tie-break
    w, sgn = allocation_tiebreak(inst.rules, len(idx))
    if sgn:
        m.minimize(w * (weight * z + human_time) + sgn * sum(startable))
    else:
        m.minimize(weight * z + human_time)
    solver = _solver(params)
    return solver, _run(solver, m, params)


def allocation_classes(inst: Instance, idx: Sequence[int], ch: np.ndarray, cr: np.ndarray) -> list[list[int]]:
    """The remaining subtasks grouped by all that the allocation model reads of one: its two costs,
    its human time, who may do it, whether it is startable and in the keep-one set. Classes in the order of their first
    spot, spots in index order (a chain's spots in chain order)."""
    groups: dict[tuple, list[int]] = {}
    for i in idx:
        k = (int(ch[i]), int(cr[i]), int(inst.dh[i]), bool(inst.robot_can[i]), bool(inst.human_can[i]),
             bool(inst.startable[i]), bool(inst.keep_one[i]))
        groups.setdefault(k, []).append(int(i))
    return list(groups.values())


def class_bounds(inst: Instance, group: Sequence[int]) -> tuple[int, int]:
    """How many spots of a class may go to the human: all if the robot may do none, none if the human may do none."""
    i = group[0]
    return (0 if inst.robot_can[i] else len(group)), (len(group) if inst.human_can[i] else 0)


def q_from_counts(groups: Sequence[Sequence[int]], counts: Sequence[int], n_spots: int = task.N_SPOTS) -> np.ndarray:
    """The allocation of a class solution: the first ``count`` spots of each class (lowest index,
    so earliest in its chain) to the human, the rest to the robot."""
    q = np.full(n_spots, NOT_IN_I, dtype=np.int64)
    for g, n in zip(groups, counts):
        q[list(g)] = Q_ROBOT
        q[list(g[: int(n)])] = Q_HUMAN
    return q


def _allocate_classes(inst: Instance, idx, ch, cr, load: int, params: SolveParams):
    """The allocation model over classes of interchangeable subtasks (solver.allocation=classes).

    Subtasks alike in everything the model reads are interchangeable in it, so one count per class
    replaces their booleans: the same optimal z and human time, without the search through their
    permutations. Used only without no-good clauses (a clause names single subtasks)."""
    groups = allocation_classes(inst, idx, ch, cr)
    m = _Model()
    n = [m.new_int_var(*class_bounds(inst, g), f"n{g[0]}") for g in groups]
    ub = int(max(ch[idx].sum(), cr[idx].sum() + load))
    z = m.new_int_var(0, ub, "z")
    m.add(z >= sum(int(ch[g[0]]) * x for g, x in zip(groups, n)))
    m.add(z >= sum(int(cr[g[0]]) * (len(g) - x) for g, x in zip(groups, n)) + load)
    u = [(g, x) for g, x in zip(groups, n) if inst.startable[g[0]]]
    keep = [(g, x) for g, x in zip(groups, n) if inst.keep_one[g[0]]]
    if keep and keeps_startable(inst):
        m.add(sum(x for _, x in keep) <= sum(len(g) for g, _ in keep) - 1)
    human_time = sum(int(inst.dh[g[0]]) * x for g, x in zip(groups, n))
    solver, res = _minimise_allocation(m, inst, idx, z, human_time, [x for _, x in u], params)
    if res not in (cp_model.OPTIMAL, cp_model.FEASIBLE):
        return None, solver.status_name(res).lower()
    q = q_from_counts(groups, [solver.value(x) for x in n])
    return q, STATUS_OPTIMAL if res == cp_model.OPTIMAL else STATUS_FEASIBLE


def allocate(
    d: Decision,
    scale: int,
    forbidden: Iterable[np.ndarray] = (),
    *,
    time_limit_s: float = 2.0,
    seed: int = 0,
    num_workers: int = 1,
) -> Optional[np.ndarray]:
    """q (20,) int: 1 human, 0 robot, -1 not in I; None when no allocation is left."""
    inst = prepare(d, scale)
    q, _ = _allocate(inst, scale, list(forbidden), SolveParams(time_limit_s, seed, num_workers))
    return q


def first_action_ties(inst: Instance, v: list) -> dict:
    """Tie-break weights of the robot's candidate first actions V (lower wins among makespan-optimal
    schedules), by ``Rules.first_action``.

    shortest: the shortest action (the robot decides again soonest), then the lowest rank in V;
    human_assigned: a subtask the human assigned to the robot before any other, then as shortest;
    shortest_then_assigned: the shortest, among equally short ones a human-assigned one, then rank.
    """
    n = len(v)
    own = {k: int(not (k[0] == "place" and inst.state[k[1]] == task.ASSIGNED_ROBOT_CORRECT)) for k in v}
    if inst.rules.first_action == "human_assigned":
        return {k: (own[k] * (int(inst.dr.max()) + 1) + int(inst.dr[k[1]])) * n + r for r, k in enumerate(v)}
    if inst.rules.first_action == "shortest_then_assigned":
        return {k: (int(inst.dr[k[1]]) * 2 + own[k]) * n + r for r, k in enumerate(v)}
    return {k: int(inst.dr[k[1]]) * n + r for r, k in enumerate(v)}


def schedule_horizon(inst: Instance, work: int) -> int:
    """An upper bound on every time of the scheduling model: the human's busy end and earliest start,
    then all the work."""
    return inst.busy_end + inst.human_start_min + work


def assign_leads(inst: Instance, alloc: Sequence[int]) -> list[tuple[int, int]]:
    """(spot, predecessor) pairs of the 2022 assignment lag: each newly assigned spot whose chain
    predecessor is still a remaining subtask (``assign_lead`` 0: none)."""
    if inst.assign_lead == 0:
        return []
    return [(i, int(_PRED[i])) for i in alloc if _PRED[i] >= 0 and inst.in_i[_PRED[i]]]


def _schedule(inst: Instance, q: np.ndarray, params: SolveParams) -> Optional[Schedule]:
    """Solve the scheduling model for allocation q; None when no schedule was found."""
    q = np.asarray(q)
    idx = [int(i) for i in np.flatnonzero(inst.in_i)]
    corr = [int(i) for i in np.flatnonzero(inst.corr)]
    human = [i for i in idx if q[i] == Q_HUMAN]
    robot = [i for i in idx if q[i] == Q_ROBOT]
    alloc = [i for i in human if inst.state[i] != task.ASSIGNED_HUMAN]
    dur = {i: int(inst.dh[i] if q[i] == Q_HUMAN else inst.dr[i]) for i in idx}
    horizon = schedule_horizon(inst, sum(dur.values()) + int(inst.dr[corr].sum()))

    m = _Model()

    s, e, iv = {}, {}, {}
    for i in idx:
        s[i] = m.new_int_var(inst.human_start_min if q[i] == Q_HUMAN else 0, horizon, f"s{i}")
        e[i] = m.new_int_var(0, horizon, f"e{i}")
        iv[i] = m.new_interval_var(s[i], dur[i], e[i], f"t{i}")
    se, ee, ive = {}, {}, {}
    for i in corr:
        se[i] = m.new_int_var(0, horizon, f"se{i}")
        ee[i] = m.new_int_var(0, horizon, f"ee{i}")
        ive[i] = m.new_interval_var(se[i], int(inst.dr[i]), ee[i], f"te{i}")

    def ready(i):
        """Lower bounds of spot i's placement: chain predecessor, then its correction."""
        p = int(_PRED[i])
        bounds = []
        if p >= 0 and inst.in_i[p]:
            bounds.append(e[p])
        elif p >= 0 and inst.human_busy[p] and not (inst.rules.release_on_selection and inst.pred_taken[i]):
            bounds.append(inst.busy_end)
        if i in ee:
            bounds.append(ee[i])
        return bounds

    for i in idx:
        for b in ready(i):
            m.add(s[i] >= b)
    for i, p in assign_leads(inst, alloc):
        m.add(s[i] - s[p] >= inst.assign_lead)

    human_iv = [iv[i] for i in human]
    if inst.busy_end > 0:
        human_iv.append(m.new_fixed_size_interval_var(0, inst.busy_end, "busy"))
    m.add_no_overlap(human_iv)
    m.add_no_overlap([iv[i] for i in robot] + [ive[i] for i in corr])

    v = [("place", i) for i in robot if inst.startable[i]] + [("correct", i) for i in corr]
    first = {}
    if v:
        for kind, i in v:
            b = m.new_bool_var(f"b_{kind}{i}")
            m.add((s[i] if kind == "place" else se[i]) == 0).only_enforce_if(b)
            first[(kind, i)] = b
        m.add_exactly_one(first.values())

    makespan = m.new_int_var(inst.busy_end, horizon, "makespan")
    m.add_max_equality(makespan, [inst.busy_end] + list(e.values()) + list(ee.values()))
    tie = first_action_ties(inst, v)
    m.minimize((max(tie.values(), default=0) + 1) * makespan + sum(tie[k] * b for k, b in first.items()))

    solver = _solver(params, SCHEDULE_LINEARIZATION_LEVEL)
    res = _run(solver, m, params)
    if res not in (cp_model.OPTIMAL, cp_model.FEASIBLE):
        return None

    def values(vars_: dict) -> np.ndarray:
        out = np.full(task.N_SPOTS, -1, dtype=np.int64)
        for i, x in vars_.items():
            out[i] = solver.value(x)
        return out

    # Allocation subtasks take no time and share no resource, so each goes at
    # the earliest time its bounds allow (never after its spot's start). With
    # pre-assignment the bound of a predecessor in the human's hand is its start, now.
    sa = np.full(task.N_SPOTS, -1, dtype=np.int64)
    for i in alloc:
        taken = inst.pred_taken[i] and not inst.in_i[_PRED[i]]  # its bound is then the human's busy end
        bounds = ready(i)[1:] if taken else ready(i)
        sa[i] = max([0] + [b if isinstance(b, int) else solver.value(b) for b in bounds])
    chosen = [k for k, b in first.items() if solver.boolean_value(b)]
    return Schedule(
        status=STATUS_OPTIMAL if res == cp_model.OPTIMAL else STATUS_FEASIBLE,
        makespan=int(solver.value(makespan)),
        q=q.copy(),
        start=values(s),
        end=values(e),
        alloc_start=sa,
        corr_start=values(se),
        corr_end=values(ee),
        busy_end=inst.busy_end,
        first_robot=chosen[0] if chosen else (),
    )


# The build paths of the two models (solver.build): name -> () -> (allocate, schedule), resolved at
# each call. "reference" is this module's; hrcsim.planning.proto adds "proto" when it is imported,
# which the package's __init__ does (so proto may import this module without a cycle).
MODEL_BUILDS = {"reference": lambda: (_allocate, _schedule)}


def schedule(
    d: Decision,
    q: np.ndarray,
    scale: int,
    *,
    time_limit_s: float = 2.0,
    seed: int = 0,
    num_workers: int = 1,
) -> Optional[Schedule]:
    """Schedule allocation q for decision d; None when infeasible or not solved in time."""
    return _schedule(prepare(d, scale), q, SolveParams(time_limit_s, seed, num_workers))


def feasible_now(inst: Instance) -> np.ndarray:
    """(20,) bool: spots that may be assigned now: chain predecessor in place (or, with
    pre-assignment, in the human's hand), no wrong block."""
    return inst.in_i & _REDO[inst.state] & (inst.pred_ready | inst.pred_taken)


def _place_action(inst: Instance, i: int) -> int:
    return task.R_DO_ASSIGNED if inst.state[i] == task.ASSIGNED_ROBOT_CORRECT else task.R_DO


def _excluded(inst: Instance) -> tuple:
    return tuple(int(i) for i in np.flatnonzero(inst.excluded))


def _fallback_plan(inst: Instance, retries: int) -> Plan:
    """Greedy plan: the shortest correction, else the shortest startable placement."""
    action, spot = task.R_NONE, -1
    for mask, kind in ((inst.corr, task.R_RETURN), (inst.startable, None)):
        cands = np.flatnonzero(mask)
        if cands.size:
            spot = int(cands[np.argmin(inst.dr[cands])])
            action = kind if kind is not None else _place_action(inst, spot)
            break
    return Plan(
        reject=inst.reject.copy(),
        assign=np.zeros(task.N_SPOTS, dtype=bool),
        action=action,
        spot=spot,
        status=STATUS_FALLBACK,
        retries=retries,
        makespan=float("nan"),
        solve_s=0.0,
        excluded=_excluded(inst),
    )


def plan_from_schedule(inst: Instance, sch: Schedule, alloc_status: str, retries: int, scale: int) -> Plan:
    """The acting rule: R2 for allocation subtasks at 0, then the robot's task at 0."""
    assign = (sch.alloc_start == 0) & feasible_now(inst)
    if sch.first_robot:
        kind, spot = sch.first_robot
        action = task.R_RETURN if kind == "correct" else _place_action(inst, spot)
    else:
        action, spot = task.R_NONE, -1
    if inst.rules.assign_when == "needed" and sch.first_robot:
        # Tell the human now only what it must start before the robot can tell it again,
        # i.e. before the robot's first action ends (the rest waits for the next decision).
        first_end = sch.end[spot] if kind == "place" else sch.corr_end[spot]
        assign &= sch.start < first_end + int(round(inst.rules.assign_lag_s * scale))
    if action == task.R_NONE:
        status, makespan = STATUS_IDLE, float("nan")
    else:
        both_optimal = alloc_status == STATUS_OPTIMAL and sch.status == STATUS_OPTIMAL
        status = STATUS_OPTIMAL if both_optimal else STATUS_FEASIBLE
        makespan = sch.makespan / scale
    return Plan(
        reject=inst.reject.copy(),
        assign=assign,
        action=int(action),
        spot=int(spot),
        status=status,
        retries=retries,
        makespan=makespan,
        solve_s=0.0,
        excluded=_excluded(inst),
    )


def schedule_key(inst: Instance, q: np.ndarray) -> bytes:
    """Canonical bytes of everything ``_schedule`` reads: no beliefs or cost constants.

    Decisions of humans whose beliefs differ but whose allocation comes out
    the same share their schedule (about half of the schedule solves of an
    adaptive cell at P_error 0.8; benchmarks/README.md).
    """
    used = inst.in_i | inst.corr
    parts = (np.asarray(q, np.int8), inst.in_i, inst.corr, inst.human_busy, inst.startable, inst.pred_taken,
             np.asarray(inst.state, np.int8), np.where(used, inst.dh, 0), np.where(used, inst.dr, 0),
             np.asarray([inst.busy_end, FIRST_ACTION.index(inst.rules.first_action), inst.human_start_min,
                         inst.assign_lead], np.int64))
    return b"".join(np.ascontiguousarray(x).tobytes() for x in parts)


def cache_key(d: Decision, scale: int) -> bytes:
    """Canonical bytes of everything a plan depends on."""
    ints = [
        np.asarray(d.state, dtype=np.int8),
        np.asarray(d.busy, dtype=np.int8),
        np.asarray(d.robot_can, dtype=np.int8),
        np.asarray(d.human_can, dtype=np.int8),
        _scaled(d.t_h, scale),
        _scaled(d.t_r, scale),
        np.asarray([np.rint(max(0.0, float(d.human_remaining)) * scale)], dtype=np.int64),
    ]
    floats = np.asarray([_canon(x) for x in (d.p_f, d.p_e, d.c_f, d.c_v, d.c_e)], dtype=np.float64)
    return b"".join(a.tobytes() for a in ints) + floats.tobytes() + (d.rules or DEFAULT_RULES).key()


class Planner:
    """Plans robot decisions with CP-SAT, with a plan cache and solve counters."""

    def __init__(self, solver_cfg):
        self.scale = int(solver_cfg.cost_scale)
        self.params = SolveParams(
            time_limit_s=float(solver_cfg.time_limit_s),
            seed=int(solver_cfg.seed),
            num_workers=int(solver_cfg.num_search_workers),
            presolve=bool(solver_cfg.presolve),
            deterministic_limit=float(solver_cfg.deterministic_limit),
            allocation=str(solver_cfg.allocation),
        )
        if self.params.allocation not in ALLOCATIONS:
            raise ValueError(f"solver.allocation={self.params.allocation!r}: allowed: {list(ALLOCATIONS)}")
        self.max_retries = int(solver_cfg.max_retries)
        self.use_cache = bool(solver_cfg.cache)
        self.cache: dict[bytes, Plan] = {}
        self.cache_hits = 0
        self.solves = 0
        # Schedules by ``schedule_key``: a schedule does not depend on the beliefs that chose
        # its allocation (``solver.schedule_memo``; a schedule is a function of its key, so no plan changes).
        self.schedules: dict[bytes, Optional[Schedule]] = {}
        self.schedule_memo = bool(solver_cfg.schedule_memo)
        self.schedule_hits = 0
        # How the two models are built (solver.build): "proto" writes the CpModelProto directly
        # (hrcsim.planning.proto, the same models), "reference" goes through cp_model's modelling layer.
        self.build = str(solver_cfg.build)
        if self.build not in BUILDS:
            raise ValueError(f"solver.build={self.build!r}: allowed: {list(BUILDS)}")

    def _models(self):
        """(allocate, schedule) of this planner's build path, looked up at each call."""
        return MODEL_BUILDS[self.build]()

    def plan(self, d: Decision) -> Plan:
        """The plan for one decision (from the cache when the same instance was seen)."""
        key = cache_key(d, self.scale) if self.use_cache else b""
        if self.use_cache and key in self.cache:
            self.cache_hits += 1
            return replace(self.cache[key], solve_s=0.0)
        t0 = time.perf_counter()
        stops = wall_stops()
        p = self._solve(prepare(d, self.scale))
        p = replace(p, solve_s=time.perf_counter() - t0, wall_limited=p.wall_limited or wall_stops() != stops)
        if self.use_cache and not p.wall_limited:  # a wall-clock-limited plan is not a function of its key
            self.cache[key] = p
        return p

    def plan_many(self, ds: list[Decision]) -> list[Plan]:
        """Plans for a batch of decisions, in order."""
        return [self.plan(d) for d in ds]

    def _solve(self, inst: Instance) -> Plan:
        """Allocate, schedule, retry with no-good cuts, fall back."""
        if not inst.in_i.any() and not inst.corr.any():
            return replace(_fallback_plan(inst, 0), status=STATUS_IDLE)
        forbidden: list[np.ndarray] = []
        retries = 0
        while True:
            q, alloc_status = self._models()[0](inst, self.scale, forbidden, self.params)
            self.solves += 1
            if q is None:
                return _fallback_plan(inst, retries)
            sch = self._schedule(inst, q)
            if sch is not None:
                return plan_from_schedule(inst, sch, alloc_status, retries, self.scale)
            if retries >= self.max_retries:
                return _fallback_plan(inst, retries)
            forbidden.append(q)
            retries += 1

    def _schedule(self, inst: Instance, q: np.ndarray) -> Optional[Schedule]:
        key = schedule_key(inst, q) if self.schedule_memo else None
        if key in self.schedules:
            self.schedule_hits += 1
            return self.schedules[key]
        stops = wall_stops()
        sch = self._models()[1](inst, q, self.params)
        self.solves += 1
        if key is None or wall_stops() != stops:  # a schedule the wall clock cut short is not memoised
            return sch
        if len(self.schedules) >= SCHEDULE_MEMO_MAX:
            for k in list(self.schedules)[: SCHEDULE_MEMO_MAX // 2]:  # the oldest half
                del self.schedules[k]
        self.schedules[key] = sch
        return sch
