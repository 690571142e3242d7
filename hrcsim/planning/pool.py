"""Host-side planning of one round's pending decisions.

Decisions repeat across humans and cells, so the pool keeps a cache in the
main process keyed by the planner's canonical instance key, solves each
distinct miss once, and spreads the misses over worker processes when a
round has many. Workers import no JAX: they are started with ``spawn`` and
load only the planner.

The plans themselves are kept in a store shared by every pool of the process
(``shared_plans``), one per set of plan-relevant solver settings, so the cells
of a sweep that run in one process (Hydra's basic launcher) reuse each other's
solves. A plan is a function of its key and those settings alone (fixed seed,
deterministic limit, no hints), so sharing changes no plan. What a run
reports as a cache hit stays a repeat within that run (``DecisionPool.seen``),
so the episode records do not depend on what ran before in the process.

A plan that the wall-clock backstop cut short (``Plan.wall_limited``) is not a
function of its key: it goes out to the decisions of its own round only and is
never stored, so a loaded machine cannot pass it to a later round or cell.
"""

from __future__ import annotations

import atexit
import hashlib
import os
import threading
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from multiprocessing import get_context

import numpy as np
from dataclasses import replace

from hrcsim.planning import planner as planner_mod
from hrcsim.model import task

_WORKER_PLANNER = None
CHUNKS_PER_PROCESS = 4  # several chunks per worker balance uneven solve times
MAX_POOL_RESTARTS = 3  # then the remaining decisions are solved in the main process
SHARED_MAX_PLANS = 400_000  # per store, about 250 bytes a plan; when full, the oldest half goes
# Digests a pool remembers to tell a repeat (its cache hits), about 100 bytes each: when full, the
# oldest half goes, so a run of a million humans keeps flat memory. Only the cache_hits count can
# differ from an unbounded memory, and only in a run of more distinct decisions than this.
SEEN_MAX = 1_000_000
_SHARED: dict[tuple, dict[bytes, planner_mod.Plan]] = {}
_EXECUTORS: dict[tuple, ProcessPoolExecutor] = {}  # worker pools of this process, by size and settings
_THREAD_POOLS: dict[tuple, ThreadPoolExecutor] = {}  # planning threads (solver.threads), by size and settings
_THREAD_PLANNERS = threading.local()  # each planning thread's planners, by settings


def plan_settings(solver_cfg) -> tuple:
    """The solver settings a plan depends on besides its instance (the shared store's name)."""
    return tuple(
        (k, getattr(solver_cfg, k))
        for k in ("cost_scale", "time_limit_s", "deterministic_limit", "seed", "num_search_workers",
                  "presolve", "max_retries", "allocation")
    )


def shared_plans(solver_cfg) -> dict[bytes, planner_mod.Plan]:
    """This process's plan store for these solver settings (created empty on first use)."""
    return _SHARED.setdefault(plan_settings(solver_cfg), {})


def clear_shared_plans() -> None:
    _SHARED.clear()


def _executor_key(n_procs: int, solver_cfg) -> tuple:
    return (n_procs, plan_settings(solver_cfg), solver_cfg.schedule_memo)


def shared_executor(n_procs: int, solver_cfg) -> ProcessPoolExecutor:
    """This process's worker pool of ``n_procs`` for these solver settings, started on first use.

    The cells of a sweep run one after another in one process; they share the
    workers (about 1 s of spawning and imports saved per cell, and the
    workers' schedule memos carry over; no plan depends on either).
    """
    key = _executor_key(n_procs, solver_cfg)
    ex = _EXECUTORS.get(key)
    if ex is None:
        ex = _EXECUTORS[key] = ProcessPoolExecutor(
            max_workers=n_procs,
            mp_context=get_context("spawn"),
            initializer=_worker_init,
            initargs=(_no_cache(solver_cfg),),
        )
    return ex


def drop_executor(n_procs: int, solver_cfg) -> None:
    """Forget (and stop) a worker pool, e.g. one that broke: the next use starts a fresh one."""
    ex = _EXECUTORS.pop(_executor_key(n_procs, solver_cfg), None)
    if ex is not None:
        ex.shutdown(wait=False, cancel_futures=True)


def shutdown_executors() -> None:
    """Stop every worker pool and planning thread pool of this process (at exit; tests call it too)."""
    while _EXECUTORS:
        _, ex = _EXECUTORS.popitem()
        ex.shutdown(wait=True, cancel_futures=True)
    while _THREAD_POOLS:
        _, ex = _THREAD_POOLS.popitem()
        ex.shutdown(wait=True, cancel_futures=True)


def shared_threads(n_threads: int, solver_cfg) -> ThreadPoolExecutor:
    """This process's planning threads for these settings (``solver.threads``), started on first use.

    CP-SAT releases the GIL while it searches, so one thread's search runs beside another's model
    building: no process to spawn, nothing pickled. Each thread plans with its own ``Planner`` (and
    schedule memo), as each worker process does; a plan depends on its decision alone.
    """
    key = _executor_key(n_threads, solver_cfg)
    ex = _THREAD_POOLS.get(key)
    if ex is None:
        ex = _THREAD_POOLS[key] = ThreadPoolExecutor(max_workers=n_threads, thread_name_prefix="hrcsim-plan")
    return ex


def _thread_solve(key: tuple, solver_cfg, ds):
    """Plan a chunk in this planning thread, with the thread's own planner for these settings."""
    planners = getattr(_THREAD_PLANNERS, "by_key", None)
    if planners is None:
        planners = _THREAD_PLANNERS.by_key = {}
    p = planners.get(key)
    if p is None:
        p = planners[key] = planner_mod.Planner(_no_cache(solver_cfg))
    return [p.plan(d) for d in ds]


atexit.register(shutdown_executors)


def usable_cores() -> int:
    """Cores this process may run on (its CPU affinity where the OS tells it, else the CPU count)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # macOS, Windows
        return os.cpu_count() or 1


def _digest(key: bytes) -> bytes:
    """16 bytes for the 448 of a canonical key (BLAKE2b: no collision in any feasible number of plans)."""
    return hashlib.blake2b(key, digest_size=16).digest()


def _worker_init(solver_cfg):
    global _WORKER_PLANNER
    _WORKER_PLANNER = planner_mod.Planner(solver_cfg)


def _worker_solve(ds, crash_marker=None):
    """Solve a chunk. ``crash_marker`` injects a fault: the first worker to see it dies."""
    if crash_marker is not None:
        try:
            fd = os.open(crash_marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            pass
        else:
            os.close(fd)
            os._exit(1)
    return [_WORKER_PLANNER.plan(d) for d in ds]


class DecisionPool:
    """Plans batches of decisions; counts solves, cache hits and time."""

    def __init__(self, solver_cfg, planner_cfg, scenario):
        self.solver_cfg = solver_cfg
        self.scale = int(solver_cfg.cost_scale)
        self.use_cache = bool(solver_cfg.cache)
        self.min_batch = int(solver_cfg.min_batch_for_pool)
        n = int(solver_cfg.processes)
        self.n_procs = n if n > 0 else usable_cores()
        self.threads = bool(solver_cfg.threads)  # plan in threads, not worker processes
        self.local = planner_mod.Planner(_no_cache(solver_cfg))
        self.cache = shared_plans(solver_cfg)  # digest of the canonical key -> plan
        self.seen: dict[bytes, None] = {}  # digests of this pool's decisions (oldest first): its hits repeat these
        self.hits = 0
        self.shared_hits = 0  # decisions first seen in this pool whose plan an earlier pool of the process solved
        self.solved = 0
        self.solve_s = 0.0
        self.statuses: dict[str, int] = {}
        self.wall_limited = 0  # fresh plans whose solve the wall clock stopped (never stored)
        self._executor = None
        self.crash_marker = None  # tests set a path here to kill one worker
        self.worker_restarts = 0
        t_h = scenario.human_spot_time(float(planner_cfg.assumed_human_speed))
        t_r = scenario.robot_spot_plan()
        self.t_h = t_h.astype(float)
        self.t_r = t_r.astype(float)
        self.c_f, self.c_v, self.c_e = planner_mod.costs(planner_cfg, float(t_h.max()), float(t_r.max()))
        self.rules = planner_mod.rules_from_config(planner_cfg, bool(scenario.release_on_selection))
        # The rules of a non-adaptive episode's decisions (the view says which episodes are).
        fixed = str(planner_cfg.fixed_allocation)
        self.fixed_rules = replace(self.rules, reference_fixed=fixed in ("reference", "reference_pe"),
                                   reference_error=fixed == "reference_pe")

    def decision(self, view, i: int, p_f: float, p_e: float) -> planner_mod.Decision:
        busy = np.zeros(task.N_SPOTS, np.int32)
        hs = int(view.human_spot[i])
        if hs >= 0:
            busy[hs] = task.BUSY_HUMAN
        return planner_mod.Decision(
            state=np.asarray(view.spot_state[i], np.int32),
            busy=busy,
            human_remaining=float(view.human_remaining[i]),
            t_h=self.t_h,
            t_r=self.t_r,
            robot_can=np.asarray(view.robot_can[i], bool),
            human_can=np.asarray(view.human_can[i], bool),
            p_f=float(p_f),
            p_e=float(p_e),
            c_f=self.c_f,
            c_v=self.c_v,
            c_e=self.c_e,
            rules=self.rules if bool(view.adaptive[i]) else self.fixed_rules,
        )

    def plan(self, ds: list[planner_mod.Decision]) -> tuple[list[planner_mod.Plan], np.ndarray]:
        """Plans in the order of ``ds``, and which came from the cache.

        Each distinct instance is solved once; a plan from the cache reports
        no solve time of its own.
        """
        if not self.use_cache:
            plans = self._solve(ds)
            self._count(plans)
            return plans, np.zeros(len(ds), bool)
        keys = [_digest(planner_mod.cache_key(d, self.scale)) for d in ds]
        todo = {k: d for k, d in zip(keys, ds) if k not in self.cache}
        fresh = {}
        if todo:
            plans = self._solve(list(todo.values()))
            self._count(plans)
            fresh = dict(zip(todo, plans))
            self._store({k: p for k, p in fresh.items() if not p.wall_limited})
        this_round = dict(fresh)  # every plan solved now, stored or not (a wall-limited one is not)
        hit = np.zeros(len(ds), bool)
        out = []
        for i, (k, d) in enumerate(zip(keys, ds)):
            if k in self.seen:
                hit[i] = True
            else:
                if len(self.seen) >= SEEN_MAX:
                    for old in list(self.seen)[: SEEN_MAX // 2]:
                        del self.seen[old]
                self.seen[k] = None
                self.shared_hits += k not in this_round
            p = fresh.pop(k, None)  # a fresh plan goes out once with its solve time, then as a hit
            if p is None:
                p = replace(this_round[k] if k in this_round else self._lookup(k, d), solve_s=0.0)
            out.append(p)
        self.hits += int(hit.sum())
        return out, hit

    def _lookup(self, k: bytes, d: planner_mod.Decision) -> planner_mod.Plan:
        p = self.cache.get(k)
        if p is None:  # evicted by another pool of the process since this round began
            p = self.local.plan(d)
            if not p.wall_limited:
                self._store({k: p})
        return p

    def _store(self, plans: dict) -> None:
        excess = len(self.cache) + len(plans) - SHARED_MAX_PLANS
        if excess > 0:
            # Dicts keep insertion order: drop the oldest, at least half. Plans depend on
            # their key alone, so an evicted plan costs only its re-solve.
            for k in list(self.cache)[: max(excess, len(self.cache) // 2)]:
                del self.cache[k]
        self.cache.update(plans)

    def _count(self, plans):
        self.solved += len(plans)
        for p in plans:
            self.solve_s += p.solve_s
            self.statuses[p.status] = self.statuses.get(p.status, 0) + 1
            self.wall_limited += bool(p.wall_limited)

    def _solve(self, ds):
        if len(ds) < self.min_batch or self.n_procs <= 1:
            return [self.local.plan(d) for d in ds]
        chunks = [c for c in np.array_split(np.arange(len(ds)), self.n_procs * CHUNKS_PER_PROCESS) if len(c)]
        if self.threads:
            ex = shared_threads(self.n_procs, self.solver_cfg)
            key = _executor_key(self.n_procs, self.solver_cfg)
            futs = [ex.submit(_thread_solve, key, self.solver_cfg, [ds[i] for i in c]) for c in chunks]
            return [p for f in futs for p in f.result()]
        done: dict[int, list] = {}
        for _ in range(MAX_POOL_RESTARTS + 1):
            try:
                # Submitting is inside the guard too: a worker can die while later chunks are
                # still being submitted, and a shared pool may have broken in an earlier use.
                ex = self._pool()
                futs = {
                    k: ex.submit(_worker_solve, [ds[i] for i in c], self.crash_marker)
                    for k, c in enumerate(chunks)
                    if k not in done
                }
                for k, f in futs.items():
                    done[k] = f.result()
            except BrokenProcessPool:
                # A worker died: start a fresh pool and re-solve the chunks not yet back.
                self.worker_restarts += 1
                drop_executor(self.n_procs, self.solver_cfg)
                self._executor = None
                continue
            break
        for k, c in enumerate(chunks):
            if k not in done:
                done[k] = [self.local.plan(ds[i]) for i in c]
        return [p for k in range(len(chunks)) for p in done[k]]

    def _pool(self):
        if self._executor is None:
            self._executor = shared_executor(self.n_procs, self.solver_cfg)
        return self._executor

    def close(self):
        """Let go of the worker pool; it stays up for the next pool of the process (``shutdown_executors``)."""
        self._executor = None


def _no_cache(solver_cfg):
    """The per-process planners leave caching to the pool."""
    from dataclasses import is_dataclass

    if is_dataclass(solver_cfg):
        return replace(solver_cfg, cache=False)
    from omegaconf import OmegaConf

    c = OmegaConf.to_object(solver_cfg) if OmegaConf.is_config(solver_cfg) else solver_cfg
    return replace(c, cache=False)
