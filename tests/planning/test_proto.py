"""The proto path (hrcsim.planning.proto) writes the same CP-SAT models as the modelling layer, so the same plans.

``solver.build=proto`` (the default) and ``solver.build=reference`` must give
byte-identical models for every decision and byte-identical episode tables
for whole runs of both worlds (issue 16, target 4), the fast path planning in
threads (``solver.threads``) against the reference in one process.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from ortools.sat.python import cp_model

from conftest import compose_cfg
from hrcsim.model import task
from hrcsim.planning import planner as pm
from hrcsim.planning import pool, proto
from hrcsim.run import population, simulate

REPO = Path(__file__).resolve().parents[2]
SAMPLE = REPO / "benchmarks" / "data" / "sample_decisions.npz"
TABLES = ("episodes", "trajectories", "actions")


@pytest.fixture
def models(monkeypatch):
    """The text of every model each path hands to CP-SAT (both still solve for real)."""
    seen = {"reference": [], "proto": []}
    solve_ref, solve_proto = cp_model.CpSolver.solve, proto.solve

    def ref(self, m, *a, **k):
        seen["reference"].append(str(m.proto))
        return solve_ref(self, m, *a, **k)

    def fast(p, *a, **k):
        seen["proto"].append(str(p))
        return solve_proto(p, *a, **k)

    monkeypatch.setattr(cp_model.CpSolver, "solve", ref)
    monkeypatch.setattr(proto, "solve", fast)
    return seen


def _planners(**solver):
    base = compose_cfg(*(f"solver.{k}={v}" for k, v in solver.items())).solver
    return {b: pm.Planner(replace(base, cache=False, schedule_memo=False, build=b)) for b in pm.BUILDS}


def _same_plan(a: pm.Plan, b: pm.Plan) -> bool:
    scalars = ("action", "spot", "status", "retries", "excluded", "wall_limited")
    return (all(np.array_equal(getattr(a, f), getattr(b, f)) for f in ("reject", "assign"))
            and all(getattr(a, f) == getattr(b, f) for f in scalars)
            and (a.makespan == b.makespan or (np.isnan(a.makespan) and np.isnan(b.makespan))))


def _generated(n: int, seed: int) -> list[pm.Decision]:
    """Decisions off the engine's path too: missing colors, wrong blocks, a busy human, every rule option."""
    rng = np.random.default_rng(seed)
    states = (task.INITIAL, task.ASSIGNED_HUMAN, task.ASSIGNED_ROBOT_CORRECT, task.ASSIGNED_ROBOT_WRONG,
              task.PLACED_CORRECT, task.MISPLACED)
    rule_sets = [pm.DEFAULT_RULES, pm.Rules(keep_startable="always", preassign=False, startable_ties="robot"),
                 pm.Rules(keep_one_assigned="fallback", robot_switch="tr_pf"),
                 pm.Rules(robot_switch="tr_pf", correction_load=False, release_on_selection=True),
                 pm.Rules(assign_when="needed", assign_lag_s=2.0, reference_fixed=True, startable_ties="human"),
                 pm.Rules(schedule_lags="code2022", release_on_selection=True, keep_one_assigned="fallback")]
    out = []
    for k in range(n):
        state = rng.choice(states, size=task.N_SPOTS, p=[0.45, 0.1, 0.05, 0.05, 0.25, 0.1])
        busy = np.zeros(task.N_SPOTS, np.int32)
        if rng.random() < 0.5:
            busy[rng.integers(task.N_SPOTS)] = task.BUSY_HUMAN
        out.append(pm.Decision(
            state=state.astype(np.int32), busy=busy, human_remaining=float(rng.uniform(0, 20)) * bool(busy.any()),
            t_h=rng.uniform(5, 25, task.N_SPOTS), t_r=rng.uniform(40, 80, task.N_SPOTS),
            robot_can=rng.random(task.N_SPOTS) < 0.85, human_can=rng.random(task.N_SPOTS) < 0.85,
            p_f=float(rng.uniform()), p_e=float(rng.uniform()), c_f=140.0, c_v=140.0, c_e=280.0,
            rules=rule_sets[k % len(rule_sets)]))
    return out


@pytest.mark.parametrize("allocation", ["items", "classes"])
def test_proto_models_and_plans_equal_the_modelling_layer(models, allocation):
    from benchmarks import common

    ds = list(common.load_decisions(SAMPLE).decisions) + _generated(72, seed=3)
    planners = _planners(allocation=allocation)
    for d in ds:
        a, b = planners["reference"].plan(d), planners["proto"].plan(d)
        assert _same_plan(a, b), d
    ref, fast = models["reference"], models["proto"]
    assert len(ref) == len(fast) > len(ds)
    assert planners["proto"].solves == planners["reference"].solves
    for k, (x, y) in enumerate(zip(ref, fast)):
        assert x == y, f"model {k} differs"
    for part in ("enforcement_literal", 'name: "busy"', "domain: -9223372036854775808", "exactly_one"):
        assert any(part in m for m in ref), part  # the cases the models have are all met


def test_no_schedule_and_infeasible_allocation_agree(models):
    """A forbidden allocation over an empty I, and an allocation the no-goods leave nothing for."""
    planners = _planners()
    d = _generated(1, seed=0)[0]
    inst = pm.prepare(d, 100)
    params = planners["proto"].params
    q_ref, s_ref = pm._allocate(inst, 100, [], params)
    q_fast, s_fast = proto.allocate(inst, 100, [], params)
    assert np.array_equal(q_ref, q_fast) and s_ref == s_fast
    idx = np.flatnonzero(inst.in_i)
    every = []  # all 2^|I| allocations of a small I would be too many: forbid the optimum repeatedly
    for _ in range(3):
        q_ref, s_ref = pm._allocate(inst, 100, every, params)
        q_fast, s_fast = proto.allocate(inst, 100, every, params)
        assert (q_ref is None) == (q_fast is None) and s_ref == s_fast
        if q_ref is None:
            break
        assert np.array_equal(q_ref, q_fast)
        every.append(q_ref)
    empty = replace(inst, in_i=np.zeros(task.N_SPOTS, bool))
    none = np.full(task.N_SPOTS, pm.NOT_IN_I)
    assert pm._allocate(empty, 100, [none], params) == proto.allocate(empty, 100, [none], params) == (None, "infeasible")
    assert len(idx) > 0 and len(every) >= 2
    assert models["reference"] == models["proto"] and any("bool_or" in m for m in models["proto"])


@pytest.mark.parametrize("scenario", ["sim2022", "kitting"])
@pytest.mark.slow
def test_episode_tables_are_byte_equal_on_both_build_paths(tmp_path, scenario):
    files = {}
    for build in pm.BUILDS:
        for planner in ("adaptive", "nonadaptive_e035"):
            # The fast path in planning threads (as solver.threads=true runs it), the reference in-process.
            execution = ("solver.processes=2", "solver.threads=true", "solver.min_batch_for_pool=1") \
                if build == "proto" else ("solver.processes=1",)
            cfg = compose_cfg(f"scenario={scenario}", f"planner={planner}", *execution,
                              f"solver.build={build}", "human.p_follow=0.6", "human.p_error=0.8", "seed=3")
            cells = [population.cell_from_config(cfg.human, cfg.planner)]
            pool.clear_shared_plans()  # each path solves every plan itself
            out = tmp_path / build / planner
            r = simulate.simulate(cfg, cells, 12, stream=out)
            assert r.timing.decisions > 12
            files[build, planner] = {t: (out / f"{t}.parquet").read_bytes() for t in TABLES}
    for planner in ("adaptive", "nonadaptive_e035"):
        for t in TABLES:
            assert files["proto", planner][t] == files["reference", planner][t], (planner, t)
