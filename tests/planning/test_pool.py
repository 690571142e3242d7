"""The decision pool: cache, worker processes, and a worker that dies."""

from __future__ import annotations

import pytest

import numpy as np

from conftest import compose_cfg
from hrcsim.planning import planner, pool
from hrcsim.model import scenario, task


def _decisions(n, seed=0):
    """Random mid-episode decisions of pattern B."""
    cfg = compose_cfg("solver.processes=2", "solver.min_batch_for_pool=1")
    scen = scenario.build(cfg.scenario, cfg.robot)
    p = pool.DecisionPool(cfg.solver, cfg.planner, scen)
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        state = np.full(task.N_SPOTS, task.INITIAL)
        for ws in range(task.N_WORKSPACES):
            k = rng.integers(0, task.SPOTS_PER_WORKSPACE + 1)
            state[ws * 5 : ws * 5 + k] = task.PLACED_CORRECT
        busy = np.zeros(task.N_SPOTS, np.int32)
        out.append(
            planner.Decision(
                state=state, busy=busy, human_remaining=0.0, t_h=p.t_h, t_r=p.t_r,
                robot_can=np.ones(task.N_SPOTS, bool), human_can=np.ones(task.N_SPOTS, bool),
                p_f=float(rng.uniform()), p_e=float(rng.uniform()), c_f=p.c_f, c_v=p.c_v, c_e=p.c_e,
            )
        )
    return cfg, p, out


def _same(a, b):
    return all(
        (x.action, x.spot, x.status) == (y.action, y.spot, y.status)
        and np.array_equal(x.assign, y.assign) and np.array_equal(x.reject, y.reject)
        for x, y in zip(a, b)
    )


def test_processes_give_the_same_plans_as_in_process_and_cache_dedupes():
    pool.clear_shared_plans()
    cfg, p, ds = _decisions(40)
    local = [planner.Planner(cfg.solver).plan(d) for d in ds]
    try:
        plans, hit = p.plan(ds + ds[:10])
    finally:
        p.close()
    assert _same(plans[:40], local)
    assert hit[40:].all() and p.solved == len({planner.cache_key(d, p.scale) for d in ds})


def test_planning_threads_give_the_same_plans_as_in_process():
    """solver.threads: the chunks are planned in threads of this process, one planner each."""
    import threading

    pool.clear_shared_plans()
    cfg, _, ds = _decisions(40, seed=6)
    local = [planner.Planner(cfg.solver).plan(d) for d in ds]
    threaded = compose_cfg("solver.processes=2", "solver.min_batch_for_pool=1", "solver.threads=true")
    p = pool.DecisionPool(threaded.solver, threaded.planner, scenario.build(threaded.scenario, threaded.robot))
    processes = dict(pool._EXECUTORS)
    plans, hit = p.plan(ds + ds[:5])
    assert _same(plans[:40], local) and hit[40:].all() and not hit[:40].any()
    assert not any(x.wall_limited for x in plans)
    assert pool._EXECUTORS == processes and len(pool._THREAD_POOLS) == 1  # threads, no worker process
    assert any(t.name.startswith("hrcsim-plan") for t in threading.enumerate())
    pool.shutdown_executors()
    assert not pool._THREAD_POOLS
    pool.clear_shared_plans()


def test_a_dead_worker_is_replaced_and_its_decisions_resolved(tmp_path):
    cfg, p, ds = _decisions(24, seed=1)
    local = [planner.Planner(cfg.solver).plan(d) for d in ds]
    p.crash_marker = str(tmp_path / "crash-once")
    try:
        plans, _ = p.plan(ds)
    finally:
        p.close()
    assert (tmp_path / "crash-once").exists()  # the fault really happened
    assert p.worker_restarts >= 1
    assert len(plans) == len(ds) and _same(plans, local)


def test_a_shared_pool_broken_in_an_earlier_use_is_replaced(tmp_path):
    """A pool broken before this round refuses even the submit; the round must still finish."""
    import concurrent.futures.process as cfp

    pool.clear_shared_plans()
    cfg, p, ds = _decisions(8, seed=3)
    local = [planner.Planner(cfg.solver).plan(d) for d in ds]
    ex = pool.shared_executor(p.n_procs, p.solver_cfg)
    fut = ex.submit(pool._worker_solve, ds[:1], str(tmp_path / "crash-before"))
    try:
        fut.result()
    except cfp.BrokenProcessPool:
        pass
    assert ex._broken  # the shared pool is really broken before the round starts
    try:
        plans, _ = p.plan(ds)
    finally:
        p.close()
    assert p.worker_restarts >= 1
    assert _same(plans, local)
    assert pool.shared_executor(p.n_procs, p.solver_cfg) is not ex  # the broken one was dropped


def test_pools_of_a_process_share_plans_but_count_hits_per_run():
    pool.clear_shared_plans()
    cfg, p, ds = _decisions(12, seed=2)
    cfg1 = compose_cfg("solver.processes=1")
    first = pool.DecisionPool(cfg1.solver, cfg1.planner, p_scen := scenario.build(cfg1.scenario, cfg1.robot))
    a, hit_a = first.plan(ds + ds[:3])
    assert first.solved == 12 and first.hits == 3 and hit_a[12:].all() and not hit_a[:12].any()
    second = pool.DecisionPool(cfg1.solver, cfg1.planner, p_scen)
    b, hit_b = second.plan(ds + ds[:3])
    # Nothing solved again, yet the run reports what a cache of its own would: 3 repeats.
    assert second.solved == 0 and second.shared_hits == 12
    assert second.hits == 3 and list(hit_b) == list(hit_a)
    assert _same(a, b) and all(x.solve_s == 0.0 for x in b)
    # Other plan-relevant solver settings get a store of their own.
    cfg2 = compose_cfg("solver.processes=1", "solver.seed=1")
    third = pool.DecisionPool(cfg2.solver, cfg2.planner, p_scen)
    third.plan(ds[:2])
    assert third.solved == 2 and third.shared_hits == 0
    pool.clear_shared_plans()


def test_a_full_plan_store_drops_its_older_half(monkeypatch):
    pool.clear_shared_plans()
    monkeypatch.setattr(pool, "SHARED_MAX_PLANS", 8)
    cfg = compose_cfg("solver.processes=1")
    _, _, ds = _decisions(12, seed=3)
    p = pool.DecisionPool(cfg.solver, cfg.planner, scenario.build(cfg.scenario, cfg.robot))
    plans, _ = p.plan(ds[:6])
    p.plan(ds[6:])
    assert len(p.cache) <= 8
    again, hit = p.plan(ds[:6])  # some were dropped: solved again, same plans, still repeats of this run
    assert hit.all() and _same(plans, again)
    pool.clear_shared_plans()


def test_a_full_memory_of_seen_decisions_drops_its_older_half(monkeypatch):
    """Memory flat in N: the digests a pool keeps to tell repeats are bounded; plans do not change."""
    pool.clear_shared_plans()
    monkeypatch.setattr(pool, "SEEN_MAX", 8)
    cfg = compose_cfg("solver.processes=1")
    _, _, ds = _decisions(12, seed=4)
    p = pool.DecisionPool(cfg.solver, cfg.planner, scenario.build(cfg.scenario, cfg.robot))
    plans, hit = p.plan(ds)
    assert len(p.seen) <= 8 and not hit.any()
    again, hit = p.plan(ds[-4:])  # the newest are still known as repeats, with the same plans
    assert hit.all() and _same(plans[-4:], again)
    pool.clear_shared_plans()


def test_pools_of_a_process_share_their_worker_processes():
    """A sweep's cells reuse one set of workers; a broken pool is replaced, not reused."""
    pool.shutdown_executors()
    pool.clear_shared_plans()
    cfg, p1, ds = _decisions(16, seed=3)
    p1.plan(ds)
    ex = p1._executor
    pids = set(ex._processes)
    p1.close()
    assert pool.shared_executor(p1.n_procs, cfg.solver) is ex and len(pids) == p1.n_procs
    pool.clear_shared_plans()
    _, p2, ds2 = _decisions(16, seed=4)
    p2.plan(ds2)
    assert p2._executor is ex and set(ex._processes) == pids  # no new spawn
    p2.close()
    pool.drop_executor(p2.n_procs, cfg.solver)
    assert pool.shared_executor(p2.n_procs, cfg.solver) is not ex
    pool.shutdown_executors()


@pytest.mark.slow
def test_non_adaptive_episodes_get_the_fixed_allocation_rule():
    """planner.fixed_allocation=reference: with no error term, the two non-adaptive planners plan alike and
    their episodes are the same; under the paper's costs, and under reference_pe (the sim2022 default), p_e = 0.35
    changes them. An adaptive episode of the same batch keeps the world's rules."""
    from hrcsim.run import population, simulate

    def episodes(fixed):
        cfg = compose_cfg("scenario=sim2022", "dynamics=event", "solver.processes=1", "human.p_follow=0.3",
                          "human.p_error=0.8", f"planner.fixed_allocation={fixed}")
        cells = [population.Cell(p_follow=0.3, p_error=0.8, planner=name, adaptive=name == "adaptive",
                                 fixed_p_f=1.0, fixed_p_e=pe)
                 for name, pe in (("nonadaptive_e0", 0.0), ("nonadaptive_e035", 0.35), ("adaptive", 0.0))]
        df = simulate.simulate(cfg, cells, 8).episodes
        cols = ["n_human_errors", "n_assigned_to_human", "makespan"]
        return [df[df.planner == c.planner][cols].reset_index(drop=True) for c in cells]

    e0, e035, adaptive = episodes("reference")
    assert e0.equals(e035)
    s0, s035, s_adaptive = episodes("spec")
    assert not s0.equals(s035)
    assert adaptive.equals(s_adaptive)
    p0, p035, p_adaptive = episodes("reference_pe")  # the block with the fixed p_e: e0 is the block itself
    assert p0.equals(e0) and not p035.equals(e035) and p_adaptive.equals(adaptive)


def test_plans_cut_short_by_the_wall_clock_never_reach_a_later_pool(monkeypatch):
    """A loaded machine: CP-SAT stops every search at the wall clock with nothing found. Those plans
    (greedy fallbacks) go out to their own round, flagged, and are kept out of the shared store, so a
    later cell with the same settings on an idle machine solves the decisions again."""
    pool.clear_shared_plans()
    cfg = compose_cfg("solver.processes=1")
    _, _, ds = _decisions(10, seed=5)
    scen = scenario.build(cfg.scenario, cfg.robot)
    idle = [planner.Planner(cfg.solver).plan(d) for d in ds]
    assert all(p.status in (planner.STATUS_OPTIMAL, planner.STATUS_FEASIBLE) for p in idle)
    real = planner._solver

    def starved(params, *a):  # the same settings, but the machine leaves the search no wall time
        s = real(params, *a)
        s.parameters.max_time_in_seconds = 1e-9
        return s

    with monkeypatch.context() as m:
        m.setattr(planner, "_solver", starved)
        loaded = pool.DecisionPool(cfg.solver, cfg.planner, scen)
        plans, _ = loaded.plan(ds + ds[:2])
    assert all(p.status == planner.STATUS_FALLBACK and p.wall_limited for p in plans)
    assert loaded.wall_limited == len(ds) and not pool.shared_plans(cfg.solver)
    later = pool.DecisionPool(cfg.solver, cfg.planner, scen)
    again, hit = later.plan(ds)
    assert later.solved == len(ds) and later.shared_hits == 0 and not hit.any()
    assert _same(again, idle) and not any(p.wall_limited for p in again)
    assert len(pool.shared_plans(cfg.solver)) == len(ds)  # these are stored
    pool.clear_shared_plans()
