"""Run a population of episodes to the end and collect one record per episode.

The host loop of SPEC §7: per batch, rounds of (jitted advance) -> (one
transfer of the pending decisions) -> (CP-SAT planning on the host) ->
(jitted write-back) until every episode has ended. Batches have a fixed size
(the last one is padded) so the round functions compile once.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd

from hrcsim import dynamics, engine, metrics, population, scenario, task
from hrcsim.pool import DecisionPool


@dataclass
class Timing:
    stepping_s: float = 0.0  # jitted advance + write-back
    planning_s: float = 0.0  # host planning (CP-SAT, cache)
    transfer_s: float = 0.0  # device -> host views and final states
    compile_s: float = 0.0  # first round of each jitted function
    total_s: float = 0.0
    rounds: int = 0
    decisions: int = 0

    @property
    def rest_s(self) -> float:
        return self.total_s - self.stepping_s - self.planning_s - self.transfer_s - self.compile_s


@dataclass
class RunResult:
    episodes: pd.DataFrame
    trajectories: pd.DataFrame
    timing: Timing
    actions: pd.DataFrame = None
    pool: dict = field(default_factory=dict)


COMPILE_CACHE_MIN_S = 0.5  # jitted functions that compile faster than this are not cached on disk


def enable_compile_cache() -> None:
    """Keep compiled round functions on disk between runs (``$HRCSIM_JAX_CACHE``)."""
    path = os.environ.get("HRCSIM_JAX_CACHE", str(Path.home() / ".cache" / "hrcsim" / "jax"))
    jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", COMPILE_CACHE_MIN_S)


def build(cfg):
    """Scenario, engine and planning pool of a config."""
    enable_compile_cache()
    scen = scenario.build(cfg.scenario, cfg.robot)
    dyn = dynamics.make(cfg.dynamics, scen, cfg.human, cfg.robot)
    eng = engine.Engine(scen, cfg.human, cfg.estimator, cfg.episode, dyn)
    pool = DecisionPool(cfg.solver, cfg.planner, scen)
    return scen, eng, pool


def _timed(fn, *args):
    t0 = time.perf_counter()
    out = jax.block_until_ready(fn(*args))
    return out, time.perf_counter() - t0


def simulate(cfg, cells: list[population.Cell], n: int | None = None, progress=None, table=None) -> RunResult:
    """Every episode of ``n`` humans per cell (or of a given episode table), to its end."""
    t_start = time.perf_counter()
    scen, eng, pool = build(cfg)
    if table is None:
        table = population.episodes(cells, n)
    total = len(table)
    batch = max(1, min(int(cfg.batch_size), total))
    timing = Timing()
    frames, trajs, acts = [], [], []
    compiled = set()
    try:
        for start in range(0, total, batch):
            rows = np.arange(start, min(start + batch, total))
            padded = np.concatenate([rows, np.full(batch - len(rows), rows[-1])]) if len(rows) < batch else rows
            ep = population.params(table, padded, int(cfg.seed))
            ep = ep._replace(dyn=jnp.asarray(eng.dyn.episode_data(np.asarray(ep.human.speed)), jnp.float32))
            hits = np.zeros(batch, np.int64)
            fallbacks = np.zeros(batch, np.int64)
            state, dt = _timed(eng.init, ep)
            timing.compile_s += dt
            for _ in range(int(cfg.episode.max_events)):
                state, dt = _timed(eng.advance, ep, state)
                _account(timing, compiled, "advance", dt, "stepping_s")
                t0 = time.perf_counter()
                view = jax.device_get(eng.view(ep, state))
                _account(timing, compiled, "view", time.perf_counter() - t0, "transfer_s")
                pend = np.nonzero(view.pending)[0]
                if len(pend) == 0:
                    break
                t0 = time.perf_counter()
                p_f, p_e = eng.beliefs_used(view)
                ds = [pool.decision(view, i, p_f[i], p_e[i]) for i in pend]
                plans, hit = pool.plan(ds)
                timing.planning_s += time.perf_counter() - t0
                timing.rounds += 1
                timing.decisions += len(pend)
                for i, p, h in zip(pend, plans, hit):
                    hits[i] += h
                    fallbacks[i] += p.status == "fallback"
                arrays = engine.stack_plans(plans, pend, batch, p_f, p_e)
                state, dt = _timed(eng.apply_plans, ep, state, *arrays)
                _account(timing, compiled, "apply", dt, "stepping_s")
            t0 = time.perf_counter()
            final = jax.device_get(state)
            timing.transfer_s += time.perf_counter() - t0
            keep = slice(0, len(rows))
            # Wall-clock solve times are kept only in the run's timing, so that the
            # episode records repeat bit for bit.
            host = {"cache_hits": hits[keep], "fallbacks": fallbacks[keep]}
            frames.append(metrics.episode_frame(final, keep, table, rows, cfg, host))
            trajs.append(metrics.trajectory_frame(final, keep, rows))
            acts.append(metrics.action_frame(final, keep, rows))
            if progress is not None:
                progress(min(start + batch, total), total, time.perf_counter() - t_start)
    finally:
        pool.close()
    timing.total_s = time.perf_counter() - t_start
    stats = {"solved": pool.solved, "cache_hits": pool.hits, "statuses": dict(pool.statuses), "solve_s": pool.solve_s}
    return RunResult(
        episodes=pd.concat(frames, ignore_index=True),
        trajectories=pd.concat(trajs, ignore_index=True),
        timing=timing,
        pool=stats,
        actions=pd.concat(acts, ignore_index=True),
    )


def _account(timing, compiled, name, dt, field_name):
    """The first call of each jitted function counts as compilation."""
    if name not in compiled:
        compiled.add(name)
        timing.compile_s += dt
    else:
        setattr(timing, field_name, getattr(timing, field_name) + dt)
