"""The paper's MILPs (eq. lin1, eq. lin2) with PuLP + CBC, against hrcsim's CP-SAT planner.

    python -m benchmarks milp_baseline [--decisions benchmarks/data/decisions.npz] [--limit 100]
        [--cbc-time-limit 10] [--set KEY=VALUE ...] [--out PATH.json]

On the same recorded decision instances (``python -m benchmarks record``),
one decision at a time, in one process:

* agreement, along the CP-SAT path (the same no-good cuts at each step):
  the allocation objective z of lin1 (CBC, costs in seconds as printed)
  against CP-SAT's integer z / cost_scale, equal within the rounding of the
  integer costs (0.5 / cost_scale per subtask); and for the allocation
  CP-SAT chose, the makespan of lin2 against CP-SAT's (the same integer
  durations, so equal exactly), feasibility included. The two paths may pick
  different allocations of equal z (CP-SAT breaks ties toward less human
  time, lin1 has no tie-break), so end-to-end makespans are counted apart.
  ``tests/test_benchmarks.py`` runs this check on 11 small instances (2 s).
* timing: hrcsim's full CP-SAT path (``Planner.plan``, cache off) and the
  same pipeline with the two MILPs on CBC (``PULP_CBC_CMD(msg=False,
  threads=1)``), side by side, the order alternating from one decision to
  the next; the ratio MILP time / CP-SAT time per decision and per model.

The formulations, as printed in the paper:

lin1  min z  s.t.  z >= sum_i q_i (t_i^h p_f + c_f (1 - p_f) + c_v x_i^robot)
                   z >= sum_i (1 - q_i) (t_i^r + p_e c_e + c_v x_i^human)
                   sum_{i in U} q_i <= |U| - 1
      (the paper writes c_h, c_r in lin1 and c_v in eq. cost; the paper's planner (§IV-B) says c_v)
lin2  min z  s.t.  f_i <= s_j for each precedence i -> j
                   s_i - f_j + M (1 - o_ij) >= 0,  s_j - f_i + M o_ij >= 0   for each pair on one agent
                   s_i - M b_i <= 0 (i in V),  sum_{i in V} b_i <= |V| - 1
                   z - f_i >= 0
      with M = the horizon (busy time + every duration): the smallest valid M.

What hrcsim's instance adds, in both solvers (the paper's planner, §IV-B): the problem-dependent
constraints of eq. opt2_cons5 (a subtask goes to the human when the robot
holds no block of its color and vice versa), the robot's correction load
(the tau^e returns are robot-only, so their time is a constant on the robot
side of lin1), the no-good cuts X not in F of a retry, the human's action in
progress (a fixed human task [0, busy_end]) and V including the corrections
(the robot may start with a return). The allocation subtasks tau^a take no
time; hrcsim puts them at their earliest time, outside the robot's sequence,
so they constrain nothing and are left out.

Closed (benchmarks/README.md, results/milp_baseline*.json): CP-SAT is 174x
faster per decision at equal optima; the formulation exactly as printed (no
correction load, tau^a inside lin2) models a stricter robot than the paper's planner (§IV-B), and
pruning chain-ordered disjunction pairs barely helps CBC. The code of those two
variants (``--strict-paper``, ``--variant pruned``) is in git history.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pulp

from benchmarks import common
from hrcsim.planning import planner as pm
from hrcsim.model import task

DEFAULT_DECISIONS = Path(__file__).resolve().parent / "data" / "decisions.npz"
CBC_TIME_LIMIT_S = 10.0  # per CBC solve; a solve stopped there counts as "feasible" (not proven)
_PRED = task.predecessor()


def cbc(time_limit_s: float | None = CBC_TIME_LIMIT_S):
    """PuLP's bundled CBC, one thread (PuLP 3.3 marks PULP_CBC_CMD deprecated for 4.0; it is what the extra installs)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        return pulp.PULP_CBC_CMD(msg=False, threads=1, timeLimit=time_limit_s)


def _status(m) -> str:
    """optimal | feasible (stopped at the time limit with a solution) | infeasible | not_solved."""
    if m.sol_status == pulp.LpSolutionOptimal:
        return "optimal"
    if m.sol_status == pulp.LpSolutionIntegerFeasible:
        return "feasible"
    if m.sol_status == pulp.LpSolutionInfeasible or m.status == pulp.LpStatusInfeasible:
        return "infeasible"
    return "not_solved"


# --------------------------------------------------------------------------- lin1: allocation


@dataclass
class AllocResult:
    q: np.ndarray | None  # (20,) 1 human / 0 robot / -1 not in I; None when no allocation
    z: float  # objective, seconds (nan when none)
    status: str
    solve_s: float = 0.0  # wall time of build + solve


def lin1(inst: pm.Instance, scale: int, forbidden=(), solver=None) -> AllocResult:
    """Allocation MILP (eq. lin1) in seconds, on hrcsim's prepared instance."""
    t0 = time.perf_counter()
    idx = [int(i) for i in np.flatnonzero(inst.in_i)]
    q_out = np.full(task.N_SPOTS, pm.NOT_IN_I, dtype=np.int64)
    clauses = [np.asarray(f) for f in forbidden if np.array_equal(np.asarray(f) < 0, ~inst.in_i)]
    if not idx:
        if any(np.array_equal(f, q_out) for f in clauses):
            return AllocResult(None, float("nan"), "infeasible", time.perf_counter() - t0)
        return AllocResult(q_out, 0.0, "optimal", time.perf_counter() - t0)
    t_h = inst.dh / scale  # the planner's action times (rounded to solver units by prepare), seconds
    t_r = inst.dr / scale
    x_robot = inst.state == task.ASSIGNED_ROBOT_CORRECT
    x_human = inst.state == task.ASSIGNED_HUMAN
    a = t_h * inst.p_f + inst.c_f * (1 - inst.p_f) + inst.c_v * x_robot
    b = t_r + inst.p_e * inst.c_e + inst.c_v * x_human
    load = float(t_r[inst.corr].sum())

    m = pulp.LpProblem("lin1", pulp.LpMinimize)
    q = {i: m.add_variable(f"q{i}", cat=pulp.LpBinary) for i in idx}
    z = m.add_variable("z", lowBound=0)
    m += z
    m += z - pulp.lpSum(float(a[i]) * q[i] for i in idx) >= 0
    m += z - pulp.lpSum(float(b[i]) * (1 - q[i]) for i in idx) >= load
    u = [i for i in idx if inst.startable[i]]
    if u and (inst.rules.keep_startable == "always" or not inst.corr.any()):  # as planner._allocate
        m += pulp.lpSum(q[i] for i in u) <= len(u) - 1
    for i in idx:  # eq. opt2_cons5: who holds a block of the spot's color
        if not inst.robot_can[i]:
            m += q[i] == pm.Q_HUMAN
        if not inst.human_can[i]:
            m += q[i] == pm.Q_ROBOT
    for f in clauses:  # X not in F
        m += pulp.lpSum((1 - q[i]) if f[i] == pm.Q_HUMAN else q[i] for i in idx) >= 1
    m.solve(solver or cbc())
    st = _status(m)
    if st not in ("optimal", "feasible"):
        return AllocResult(None, float("nan"), st, time.perf_counter() - t0)
    for i in idx:
        q_out[i] = int(round(q[i].value()))
    return AllocResult(q_out, float(pulp.value(m.objective)), st, time.perf_counter() - t0)


def cpsat_z(inst: pm.Instance, q: np.ndarray, scale: int) -> int:
    """hrcsim's integer allocation objective z of allocation q (cost units)."""
    ch, cr, load = pm.allocation_costs(inst, scale)
    idx = np.flatnonzero(inst.in_i)
    hum = q[idx] == pm.Q_HUMAN
    return int(max(ch[idx][hum].sum(), cr[idx][~hum].sum() + load))


# --------------------------------------------------------------------------- lin2: scheduling


@dataclass
class SchedResult:
    makespan: float | None  # solver units; None when no schedule
    status: str
    first: tuple = ()  # ("place" | "correct", spot) that starts at 0
    solve_s: float = 0.0
    binaries: int = 0


def lin2(inst: pm.Instance, q: np.ndarray, solver=None) -> SchedResult:
    """Scheduling MILP (eq. lin2, big-M disjunctive) for allocation q, in solver units."""
    t0 = time.perf_counter()
    q = np.asarray(q)
    idx = [int(i) for i in np.flatnonzero(inst.in_i)]
    corr = [int(i) for i in np.flatnonzero(inst.corr)]
    human = [i for i in idx if q[i] == pm.Q_HUMAN]
    robot = [i for i in idx if q[i] == pm.Q_ROBOT]
    dur = {("p", i): int(inst.dh[i] if q[i] == pm.Q_HUMAN else inst.dr[i]) for i in idx}
    dur.update({("e", i): int(inst.dr[i]) for i in corr})
    horizon = inst.busy_end + sum(dur.values())
    big_m = horizon  # every start and finish lies in [0, horizon]

    m = pulp.LpProblem("lin2", pulp.LpMinimize)
    s = {k: m.add_variable(f"s_{k[0]}{k[1]}", 0, horizon) for k in dur}
    f = {k: s[k] + dur[k] for k in dur}  # f_tau = s_tau + duration
    z = m.add_variable("z", 0, horizon)
    m += z
    human_tasks = [("p", i) for i in human]
    robot_tasks = [("p", i) for i in robot] + [("e", i) for i in corr]
    if inst.busy_end > 0:  # the human's action in progress: a fixed human task [0, busy_end]
        s[("busy", 0)] = 0
        f[("busy", 0)] = inst.busy_end
        human_tasks.append(("busy", 0))

    # Precedence P(tau_i, tau_j).f_i <= s_j: chains, tau^e before the redo.
    for i in idx:
        p = int(_PRED[i])
        if p >= 0 and inst.in_i[p]:
            m += s[("p", i)] >= f[("p", p)]
        elif p >= 0 and inst.human_busy[p]:
            m += s[("p", i)] >= inst.busy_end
        if i in corr:
            m += s[("p", i)] >= f[("e", i)]

    # One agent does one thing at a time: big-M disjunctions with o_ij.
    n_bin = 0
    for name, tasks in (("h", human_tasks), ("r", robot_tasks)):
        for x in range(len(tasks)):
            for y in range(x + 1, len(tasks)):
                ti, tj = tasks[x], tasks[y]
                o = m.add_variable(f"o{name}_{ti[0]}{ti[1]}_{tj[0]}{tj[1]}", cat=pulp.LpBinary)
                n_bin += 1
                m += s[ti] - f[tj] + big_m * (1 - o) >= 0
                m += s[tj] - f[ti] + big_m * o >= 0

    # The robot starts one of V at time 0: s_i - M b_i <= 0, sum b_i <= |V| - 1 (V empty: no constraint).
    v = [("p", i) for i in robot if inst.startable[i]] + [("e", i) for i in corr]
    if v:
        bv = {k: m.add_variable(f"b_{k[0]}{k[1]}", cat=pulp.LpBinary) for k in v}
        n_bin += len(v)
        for k in v:
            m += s[k] - big_m * bv[k] <= 0
        m += pulp.lpSum(bv.values()) <= len(v) - 1

    for k in dur:
        m += z - f[k] >= 0
    m += z >= inst.busy_end
    m.solve(solver or cbc())
    st = _status(m)
    if st not in ("optimal", "feasible"):
        return SchedResult(None, st, (), time.perf_counter() - t0, n_bin)
    first = [k for k in v if (s[k].value() or 0.0) < 0.5]
    kind = {"p": "place", "e": "correct"}
    first_t = (kind[first[0][0]], first[0][1]) if first else ()
    return SchedResult(float(pulp.value(m.objective)), st, first_t, time.perf_counter() - t0, n_bin)


# --------------------------------------------------------------------------- the MILP planner


class MilpPlanner:
    """hrcsim's decision pipeline (allocate, schedule, no-good retries) with lin1 / lin2 on CBC.

    Every solve is kept (``alloc_memo`` by no-good list, ``sched_memo`` by
    allocation) so that the agreement check can reuse them.
    """

    def __init__(self, solver_cfg, time_limit_s=CBC_TIME_LIMIT_S):
        self.scale = int(solver_cfg.cost_scale)
        self.max_retries = int(solver_cfg.max_retries)
        self.time_limit_s = time_limit_s
        self.reset()

    def reset(self):
        self.alloc_memo: dict[bytes, AllocResult] = {}
        self.sched_memo: dict[bytes, SchedResult] = {}

    def allocate(self, inst, forbidden) -> AllocResult:
        key = b"|".join(np.asarray(f, np.int8).tobytes() for f in forbidden)
        if key not in self.alloc_memo:
            self.alloc_memo[key] = lin1(inst, self.scale, forbidden, cbc(self.time_limit_s))
        return self.alloc_memo[key]

    def schedule(self, inst, q) -> SchedResult:
        key = np.asarray(q, np.int8).tobytes()
        if key not in self.sched_memo:
            self.sched_memo[key] = lin2(inst, q, cbc(self.time_limit_s))
        return self.sched_memo[key]

    def plan(self, d: pm.Decision) -> tuple[str, float, int]:
        """(status, makespan in seconds or nan, retries) of one decision."""
        self.reset()
        inst = pm.prepare(d, self.scale)
        if not inst.in_i.any() and not inst.corr.any():
            return pm.STATUS_IDLE, float("nan"), 0
        forbidden, retries = [], 0
        while True:
            a = self.allocate(inst, forbidden)
            if a.q is None:
                return pm.STATUS_FALLBACK, float("nan"), retries
            sch = self.schedule(inst, a.q)
            if sch.makespan is not None:
                if not sch.first:
                    return pm.STATUS_IDLE, float("nan"), retries
                both = a.status == sch.status == "optimal"
                return (pm.STATUS_OPTIMAL if both else pm.STATUS_FEASIBLE), sch.makespan / self.scale, retries
            if retries >= self.max_retries:
                return pm.STATUS_FALLBACK, float("nan"), retries
            forbidden.append(a.q)
            retries += 1


# --------------------------------------------------------------------------- agreement and timing


def no_cache(solver_cfg):
    return replace(solver_cfg, cache=False)


def agreement_rows(d: pm.Decision, solver_cfg, milp: MilpPlanner) -> list[dict]:
    """Per allocation step of hrcsim's CP-SAT path: z and makespan of CP-SAT and of the MILPs.

    Uses the MILP planner's memo of the decision it last planned (solving
    more only where the CP-SAT path went elsewhere). Also times CP-SAT's two
    models on their own.
    """
    p = pm.Planner(no_cache(solver_cfg))
    scale = p.scale
    inst = pm.prepare(d, scale)
    if not inst.in_i.any() and not inst.corr.any():
        return []
    rows, forbidden = [], []
    for step in range(p.max_retries + 1):
        t0 = time.perf_counter()
        q, st = pm._allocate(inst, scale, forbidden, p.params)
        t_alloc = time.perf_counter() - t0
        a = milp.allocate(inst, forbidden)
        row = {
            "step": step,
            "n_i": int(inst.in_i.sum()),
            "n_corr": int(inst.corr.sum()),
            "human_busy": bool(inst.busy_end > 0),
            "cp_alloc_status": st if q is not None else "infeasible",
            "milp_alloc_status": a.status,
            "cp_z": cpsat_z(inst, q, scale) / scale if q is not None else float("nan"),
            "milp_z": a.z,
            "z_tol": 0.5 * int(inst.in_i.sum()) / scale + 1e-6,
            "load_s": float(inst.dr[inst.corr].sum()) / scale,
            "same_q": bool(q is not None and a.q is not None and np.array_equal(q, a.q)),
            "cp_alloc_s": t_alloc,
            "milp_alloc_s": a.solve_s,
        }
        if q is None:
            rows.append(row)
            break
        t0 = time.perf_counter()
        sch = pm._schedule(inst, q, p.params)
        t_sched = time.perf_counter() - t0
        ms = milp.schedule(inst, q)
        row.update(
            cp_sched_status=sch.status if sch is not None else "infeasible",
            milp_sched_status=ms.status,
            cp_makespan=float(sch.makespan) if sch is not None else float("nan"),
            milp_makespan=ms.makespan if ms.makespan is not None else float("nan"),
            milp_binaries=ms.binaries,
            cp_sched_s=t_sched,
            milp_sched_s=ms.solve_s,
        )
        rows.append(row)
        if sch is not None or step >= p.max_retries:
            break
        forbidden.append(q)
    return rows


def summarize_agreement(rows: list[dict]) -> dict:
    """Counts of equal / differing objectives; a solve stopped at its limit is counted apart."""
    c = {k: 0 for k in (
        "z_equal", "z_differ", "z_not_proven",
        "makespan_equal", "makespan_equal_not_proven", "makespan_not_proven_and_worse", "makespan_differ",
        "makespan_differ_milp_longer", "makespan_differ_milp_shorter", "feasibility_differ")}
    dz, dms, bad = [], [], []
    for r in rows:
        cp_a, mi_a = r["cp_alloc_status"], r["milp_alloc_status"]
        if "feasible" in (cp_a, mi_a):
            c["z_not_proven"] += 1  # a solver stopped at its limit without proving optimality
        elif cp_a == mi_a == "optimal":
            d = abs(r["cp_z"] - r["milp_z"])
            dz.append(d)
            if d <= r["z_tol"]:
                c["z_equal"] += 1
            else:
                c["z_differ"] += 1
                bad.append(r)
        elif (cp_a == "optimal") != (mi_a == "optimal"):
            c["feasibility_differ"] += 1
            bad.append(r)
        if "cp_sched_status" not in r:
            continue
        cp_s, mi_s = r["cp_sched_status"], r["milp_sched_status"]
        cp_inf, mi_inf = cp_s == "infeasible", mi_s in ("infeasible", "not_solved")
        if cp_inf or mi_inf:
            if cp_inf != mi_inf:
                c["feasibility_differ"] += 1
                bad.append(r)
            else:
                c["makespan_equal"] += 1
            continue
        d = abs(r["cp_makespan"] - r["milp_makespan"])
        unproven = "feasible" in (cp_s, mi_s)
        if d < 0.5:  # integer durations: equal makespans differ by CBC's tolerance only
            dms.append(d)
            c["makespan_equal"] += 1
            c["makespan_equal_not_proven"] += unproven
        elif unproven:
            c["makespan_not_proven_and_worse"] += 1  # differs, but a solver stopped at its limit (no proof)
        else:
            dms.append(d)
            c["makespan_differ"] += 1
            bad.append(r)
            c["makespan_differ_milp_longer"] += bool(r["milp_makespan"] > r["cp_makespan"])
            c["makespan_differ_milp_shorter"] += bool(r["milp_makespan"] < r["cp_makespan"])
    c.update(
        steps=len(rows),
        scheduled=sum("cp_sched_status" in r for r in rows),
        z_max_abs_diff_s=max(dz, default=0.0),
        makespan_max_abs_diff_units=max(dms, default=0.0),
        same_allocation=int(sum(r["same_q"] for r in rows)),
        examples_of_differences=bad[:5],
    )
    return c


def _ms(xs) -> dict:
    xs = np.asarray(xs, float)
    return {
        "p50": 1e3 * common.pct(xs, 50),
        "p90": 1e3 * common.pct(xs, 90),
        "p99": 1e3 * common.pct(xs, 99),
        "mean": 1e3 * float(xs.mean()) if xs.size else float("nan"),
    }


def _ratio(num, den) -> dict:
    r = np.asarray(num, float) / np.asarray(den, float)
    return {"p10": common.pct(r, 10), "p50": common.pct(r, 50), "p90": common.pct(r, 90),
            "fraction_below_5x": float(np.mean(r < 5.0)) if r.size else float("nan")}


def compare(ds, solver_cfg, time_limit_s=CBC_TIME_LIMIT_S, progress=None) -> dict:
    """Time both paths per decision (alternating order) and check agreement along the CP-SAT path."""
    cp = pm.Planner(no_cache(solver_cfg))
    milp = MilpPlanner(solver_cfg, time_limit_s)
    t_cp, t_milp, rows, e2e_same, e2e_diff = [], [], [], 0, 0
    for k, d in enumerate(ds):
        out = {}
        for which in ((0, 1) if k % 2 == 0 else (1, 0)):
            t0 = time.perf_counter()
            out[which] = cp.plan(d) if which == 0 else milp.plan(d)
            (t_cp if which == 0 else t_milp).append(time.perf_counter() - t0)
        a, b = out[0].makespan, out[1][1]
        if (np.isnan(a) and np.isnan(b)) or abs(a - b) < 0.5 / cp.scale:
            e2e_same += 1
        else:
            e2e_diff += 1
        rows += agreement_rows(d, solver_cfg, milp)  # reuses the MILP solves just timed
        if progress is not None:
            progress(k + 1, len(ds))
    alloc = [(r["cp_alloc_s"], r["milp_alloc_s"]) for r in rows]
    sched = [(r["cp_sched_s"], r["milp_sched_s"]) for r in rows if "cp_sched_s" in r]
    return {
        "decisions": len(ds),
        "variant": "printed",
        "cbc_time_limit_s": time_limit_s,
        "cpsat_ms": _ms(t_cp),
        "milp_ms": _ms(t_milp),
        "ratio_milp_over_cpsat": _ratio(t_milp, t_cp),
        "ratio_of_totals": float(np.sum(t_milp) / np.sum(t_cp)),
        "allocation_model": {
            "cpsat_ms": _ms([x for x, _ in alloc]),
            "milp_ms": _ms([y for _, y in alloc]),
            "ratio": _ratio([y for _, y in alloc], [x for x, _ in alloc]),
        },
        "scheduling_model": {
            "cpsat_ms": _ms([x for x, _ in sched]),
            "milp_ms": _ms([y for _, y in sched]),
            "ratio": _ratio([y for _, y in sched], [x for x, _ in sched]),
            "milp_binaries_p50": common.pct([r["milp_binaries"] for r in rows if "milp_binaries" in r], 50),
        },
        "end_to_end_makespan_equal": e2e_same,
        "end_to_end_makespan_differ": e2e_diff,
        "agreement": summarize_agreement(rows),
        "rows": [{k: v for k, v in r.items() if not k.endswith("_s") or k == "load_s"} for r in rows],
        "per_decision_s": {"cpsat": t_cp, "milp": t_milp},
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks milp_baseline", description=__doc__.split("\n\n")[0])
    ap.add_argument("--decisions", type=Path, default=DEFAULT_DECISIONS)
    ap.add_argument("--limit", type=int, default=100, help="decisions compared (random, seeded); 0 = all")
    ap.add_argument("--cbc-time-limit", type=float, default=CBC_TIME_LIMIT_S)
    ap.add_argument("--out", type=Path, default=common.RESULTS / "milp_baseline.json")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="Hydra override")
    a = ap.parse_args(argv)
    if not a.decisions.exists():
        print(f"{a.decisions} not found: run python -m benchmarks record first", file=sys.stderr)
        return 2
    cfg = common.compose_or_exit(*a.set)
    df = common.load_decisions(a.decisions)
    if int(df.meta.get("cost_scale", cfg.solver.cost_scale)) != int(cfg.solver.cost_scale):
        print("warning: decisions recorded with another cost_scale", file=sys.stderr)
    ds = [df.decisions[i] for i in common.pick(len(df.decisions), a.limit)]

    def progress(k, n):
        if k % 10 == 0 or k == n:
            print(f"  {k}/{n}", file=sys.stderr, flush=True)

    cpu0 = common.cpu_times()
    t0 = time.perf_counter()
    r = compare(ds, cfg.solver, time_limit_s=a.cbc_time_limit, progress=progress)
    r["wall_s"] = time.perf_counter() - t0
    out = {
        "schema": "hrcsim-bench-milp/2",
        "created": common.now(),
        "decisions_file": str(a.decisions),
        "decisions_meta": {k: df.meta.get(k) for k in ("population", "cells", "humans_per_cell", "episodes", "kept", "created")},
        "selected": len(ds),
        "machine": common.machine(),
        "git": common.git_state(),
        "pulp": pulp.__version__,
        "runs": [r],
    }
    out["machine"]["load_avg_end"] = list(os.getloadavg())
    out["machine"]["cpu_share"] = common.cpu_share(cpu0, common.cpu_times())
    print_run(r)
    print(f"wrote {common.write_json(a.out, out)}")
    return 0


def print_run(r: dict) -> None:
    g = r["agreement"]
    print(f"\n{r['decisions']} decisions, side by side (alternating order), CBC limit {r['cbc_time_limit_s']} s")
    print(f"{'per decision':26s}{'p50 ms':>10s}{'p90 ms':>10s}{'p99 ms':>10s}{'mean ms':>10s}")
    for name, x in (("CP-SAT (Planner.plan)", r["cpsat_ms"]), ("PuLP+CBC (lin1+lin2)", r["milp_ms"]),
                    ("  CP-SAT allocation", r["allocation_model"]["cpsat_ms"]),
                    ("  CBC lin1", r["allocation_model"]["milp_ms"]),
                    ("  CP-SAT scheduling", r["scheduling_model"]["cpsat_ms"]),
                    ("  CBC lin2", r["scheduling_model"]["milp_ms"])):
        print(f"{name:26s}{x['p50']:10.1f}{x['p90']:10.1f}{x['p99']:10.1f}{x['mean']:10.1f}")
    q = r["ratio_milp_over_cpsat"]
    print(f"ratio MILP/CP-SAT per decision: median {q['p50']:.1f}x, p90 {q['p90']:.1f}x, p10 {q['p10']:.1f}x; "
          f"of totals {r['ratio_of_totals']:.1f}x; allocation alone median {r['allocation_model']['ratio']['p50']:.1f}x, "
          f"scheduling alone {r['scheduling_model']['ratio']['p50']:.1f}x; "
          f"CP-SAT less than 5x faster in {100 * q['fraction_below_5x']:.0f} % of decisions")
    print(f"agreement ({g['steps']} allocation steps, {g['scheduled']} schedules): z equal {g['z_equal']}, "
          f"differ {g['z_differ']}, not proven {g['z_not_proven']} (max |dz| {g['z_max_abs_diff_s']:.4f} s); "
          f"same q {g['same_allocation']}; makespan equal {g['makespan_equal']} (of which CBC stopped at its limit "
          f"{g['makespan_equal_not_proven']}), CBC stopped on a worse one {g['makespan_not_proven_and_worse']}, "
          f"differ {g['makespan_differ']}; feasibility differs {g['feasibility_differ']}; "
          f"end to end {r['end_to_end_makespan_equal']} equal / {r['end_to_end_makespan_differ']} differ")


if __name__ == "__main__":
    sys.exit(main())
