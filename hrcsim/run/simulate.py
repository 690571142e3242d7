"""Run a population of episodes to the end and collect one record per episode.

The host loop of the paper's algorithm (§III-D): per batch, rounds of (jitted advance) -> (one
transfer of the pending decisions) -> (CP-SAT planning on the host) ->
(jitted write-back) until every episode has ended. The batches of a run are
equal (the last one is padded by less than one row per batch) so the round
functions compile once. When JAX sees several devices, each batch is split
across them along the episode axis (``Rounds``; docs/performance.md). With an
output folder, the records are streamed to Parquet batch by batch, so memory
does not grow with the number of episodes (``results.ParquetStream``).

The rounds of a batch are capped at ``episode.max_events`` (``max_rounds``);
an episode still running when its batch reaches the cap ends with the status
``round_cap`` (``metrics.STATUS_ROUND_CAP``), never as ``running``, and the run's
health check (``hrcsim.run.health``) reports it.
"""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd

from hrcsim import dynamics
from hrcsim.run import engine, health, metrics, population, results
from hrcsim.model import scenario, task
from hrcsim.planning.pool import DecisionPool


@dataclass
class Timing:
    stepping_s: float = 0.0  # jitted advance + write-back
    planning_s: float = 0.0  # host planning (CP-SAT, cache)
    transfer_s: float = 0.0  # device -> host views and final states
    compile_s: float = 0.0  # first call of each jitted function at this batch shape in this process
    total_s: float = 0.0
    rounds: int = 0
    decisions: int = 0

    @property
    def rest_s(self) -> float:
        return self.total_s - self.stepping_s - self.planning_s - self.transfer_s - self.compile_s


STREAMED = ("episodes", "trajectories", "actions")  # the tables of a run, each one Parquet file


class RunResult:
    """What a run returns: the episode table in memory; the long tables in memory or on disk.

    With ``simulate(..., stream=DIR)`` the trajectories and actions were
    written to ``DIR`` batch by batch and are not held: reading
    ``result.trajectories`` loads the file (each access reads it again).
    Without a stream they are in memory, as before.
    """

    def __init__(self, episodes, timing, pool=None, trajectories=None, actions=None, files=None, sharding=None):
        self.episodes = episodes
        self.timing = timing
        self.pool = pool or {}
        self.files = dict(files or {})  # table name -> final Parquet path (streamed runs)
        self.sharding = sharding or {}
        self._tables = {"trajectories": trajectories, "actions": actions}

    def _table(self, name):
        df = self._tables[name]
        if df is None and name in self.files:
            return pd.read_parquet(self.files[name])
        return df

    @property
    def trajectories(self) -> pd.DataFrame:
        return self._table("trajectories")

    @property
    def actions(self) -> pd.DataFrame:
        return self._table("actions")


COMPILE_CACHE_MIN_S = 0.5  # jitted functions that compile faster than this are not cached on disk


def enable_compile_cache() -> None:
    """Keep compiled round functions on disk between runs (``$HRCSIM_JAX_CACHE``)."""
    path = os.environ.get("HRCSIM_JAX_CACHE", str(Path.home() / ".cache" / "hrcsim" / "jax"))
    jax.config.update("jax_compilation_cache_dir", path)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", COMPILE_CACHE_MIN_S)


# Human keys that reach the engine only as per-episode data (population.params), not as constants.
PER_EPISODE_HUMAN_KEYS = ("p_follow", "p_error", "speed", "drift")
ENGINES_KEPT = 4  # engines (with their compiled round functions) kept per process
_ENGINES: dict[str, tuple] = {}


def engine_key(cfg) -> str:
    """Canonical text of everything an engine is built from: the cells of a sweep share it."""
    from omegaconf import OmegaConf

    def plain(x):
        return OmegaConf.to_container(x if OmegaConf.is_config(x) else OmegaConf.structured(x), resolve=True)

    human = {k: v for k, v in plain(cfg.human).items() if k not in PER_EPISODE_HUMAN_KEYS}
    parts = {k: plain(getattr(cfg, k)) for k in ("scenario", "robot", "estimator", "episode", "dynamics")}
    parts["assumed_human_speed"] = float(cfg.planner.assumed_human_speed)  # scenario.robot_time_ratio
    return json.dumps({**parts, "human": human}, sort_keys=True, default=str)


def build(cfg):
    """Scenario, engine and planning pool of a config.

    Engines are kept per process by ``engine_key``, so the cells of a sweep
    (one process, Hydra's basic launcher) compile the round functions once
    instead of once per cell; an engine holds no run state.
    """
    enable_compile_cache()
    key = engine_key(cfg)
    if key not in _ENGINES:
        scen = scenario.build(cfg.scenario, cfg.robot, float(cfg.planner.assumed_human_speed))
        dyn = dynamics.make(cfg.dynamics, scen, cfg.human, cfg.robot)
        if len(_ENGINES) >= ENGINES_KEPT:
            _ENGINES.pop(next(iter(_ENGINES)))
        _ENGINES[key] = (scen, engine.Engine(scen, cfg.human, cfg.estimator, cfg.episode, dyn, cfg.robot))
    scen, eng = _ENGINES[key]
    pool = DecisionPool(cfg.solver, cfg.planner, scen)
    return scen, eng, pool


def max_rounds(cfg) -> int:
    """The cap on a batch's rounds: ``episode.max_events`` (every round of a running episode has an event)."""
    return int(cfg.episode.max_events)


def _timed(fn, *args):
    t0 = time.perf_counter()
    out = jax.block_until_ready(fn(*args))
    return out, time.perf_counter() - t0


def batches(total: int, batch_size: int, multiple: int = 1) -> tuple[int, int]:
    """(number of batches, episodes per batch) for ``total`` episodes in batches of at most ``batch_size``.

    The batches are equal, so the padding of the last one (copies of its last
    row, so that the round functions compile once) is less than one row per
    batch; the size is then rounded up to a multiple of ``multiple`` (the
    number of devices the batch is split over).
    """
    total, batch_size, multiple = int(total), max(1, int(batch_size)), max(1, int(multiple))
    n = math.ceil(total / batch_size)
    size = math.ceil(total / n)
    size = math.ceil(size / multiple) * multiple
    return math.ceil(total / size), size


def device_mesh(cfg):
    """The mesh a run splits its batches over, or None for one device (config key ``devices``).

    ``devices: all`` uses every device JAX sees (``jax.devices()``); an
    integer k uses the first k. Raises ``validate.ConfigError`` when k is more
    than there are.
    """
    from jax.sharding import Mesh

    from hrcsim import validate

    want = str(cfg.devices)
    devs = jax.devices()
    k = len(devs) if want == "all" else int(want)
    if k > len(devs):
        raise validate.ConfigError(
            f"invalid configuration:\n  devices={want!r}: JAX sees {len(devs)} device(s) "
            f"({devs[0].platform}); allowed: 'all' or an integer from 1 to {len(devs)}"
        )
    if k <= 1:
        return None
    return Mesh(np.array(devs[:k]), (BATCH_AXIS,))


BATCH_AXIS = "batch"


class Rounds:
    """The engine's round functions over a batch split across the devices of ``mesh``.

    Every leaf of EpisodeParams, EpisodeState, the decision view and the plan
    arrays has the episode as its leading axis (the engine vmaps over it), so
    one ``NamedSharding(mesh, PartitionSpec('batch'))`` describes them all,
    whatever fields the state holds: between calls the whole batch is one set
    of global ``jax.Array``s, rows ``d*B/k .. (d+1)*B/k`` on device ``d``.

    A call runs the engine's own jitted function once per device, on that
    device's shard (``addressable_shards``), and puts the k results back
    together as global arrays without a copy
    (``jax.make_array_from_single_device_arrays``). JAX dispatches each call
    asynchronously, so the k devices compute at the same time. Each device thus
    runs exactly the program of a one-device run of batch B/k, and the
    records are bit-identical to a one-device run (a single SPMD program
    partitioned by ``jit`` shardings or ``shard_map`` gave float32 beliefs that
    differ in the last bit: XLA optimises the partitioned module differently).
    Episodes are independent, so no device waits for another inside a round.
    Without a mesh these are the engine's jitted functions, called as before.
    """

    def __init__(self, eng, mesh=None):
        self.mesh = mesh
        self.n_devices = 1 if mesh is None else mesh.size
        fns = {"init": eng.init, "advance": eng.advance, "view": eng.view, "apply": eng.apply_plans}
        if mesh is None:
            self.sharding = None
            for k, f in fns.items():
                setattr(self, k, f)
            return
        from jax.sharding import NamedSharding, PartitionSpec

        self.sharding = NamedSharding(mesh, PartitionSpec(BATCH_AXIS))
        for k, f in fns.items():
            setattr(self, k, self._per_device(f))

    def _split(self, tree) -> list:
        """A batch-sharded pytree -> one pytree per device (its rows), in device order."""
        leaves, treedef = jax.tree_util.tree_flatten(tree)
        per = [[] for _ in range(self.n_devices)]
        for x in leaves:
            shards = sorted(x.addressable_shards, key=lambda sh: sh.index[0].start or 0)
            assert len(shards) == self.n_devices, (x.shape, x.sharding)
            for d, sh in enumerate(shards):
                per[d].append(sh.data)
        return [jax.tree_util.tree_unflatten(treedef, p) for p in per]

    def _join(self, parts: list):
        """One pytree per device -> the batch-sharded pytree (no copy)."""
        flat = [jax.tree_util.tree_flatten(p) for p in parts]
        treedef = flat[0][1]
        leaves = []
        for j in range(len(flat[0][0])):
            xs = [f[0][j] for f in flat]
            shape = (sum(x.shape[0] for x in xs),) + tuple(xs[0].shape[1:])
            leaves.append(jax.make_array_from_single_device_arrays(shape, self.sharding, xs))
        return jax.tree_util.tree_unflatten(treedef, leaves)

    def _per_device(self, fn):
        def run(*args):
            parts = [self._split(self.put(a)) for a in args]
            return self._join([fn(*[p[d] for p in parts]) for d in range(self.n_devices)])

        run.__name__ = getattr(fn, "__name__", "round")
        return run

    def put(self, tree):
        """Arrays onto the devices, split along the batch axis (a no-op for arrays already there)."""
        return tree if self.sharding is None else jax.device_put(tree, self.sharding)

    def put_plans(self, arrays):
        return arrays if self.sharding is None else tuple(jax.device_put(tuple(arrays), self.sharding))


def layout(state) -> dict:
    """How a batched state lies on the devices: devices per leaf (fewest) and rows per shard (most)."""
    leaves = [x for x in jax.tree_util.tree_leaves(state) if hasattr(x, "sharding")]
    return {
        "state_devices": min(len(x.sharding.device_set) for x in leaves),
        "state_shard_rows": max(x.sharding.shard_shape(x.shape)[0] for x in leaves if x.ndim),
    }


def plan_pending(eng, pool, ep, state, batch: int):
    """One round of robot decisions without the batch loop's timing and sharding: plan the episodes
    of ``state`` that wait for a plan and apply the plans; None when none waits (the one-episode
    loops of the render trace and of tests)."""
    view = jax.device_get(eng.view(ep, state))
    pend = np.nonzero(view.pending)[0]
    if len(pend) == 0:
        return None
    p_f, p_e = eng.beliefs_used(view)
    plans, _ = pool.plan([pool.decision(view, i, p_f[i], p_e[i]) for i in pend])
    return eng.apply_plans(ep, state, *engine.stack_plans(plans, pend, batch, p_f, p_e))


def simulate(cfg, cells: list[population.Cell], n: int | None = None, progress=None, table=None,
             stream=None) -> RunResult:
    """Every episode of ``n`` humans per cell (or of a given episode table), to its end.

    ``stream``: a folder; the episodes, trajectories and actions tables are
    then written there batch by batch (``episodes.parquet``,
    ``trajectories.parquet``, ``actions.parquet``, each via a temp file renamed
    when the run is complete), and only the episode table is kept in memory.

    ``progress``: None, or a callable ``progress(done, total, elapsed_s)`` that the host loop
    calls between rounds (episodes ended so far, of ``total``), and once as
    ``progress(done, total, elapsed_s, compiling=True)`` before round functions are first
    called at a batch shape (their compilation).
    """
    t_start = time.perf_counter()
    health.allowed_share(cfg)  # a bad solver.max_fallback_share fails before the work, not after it
    mesh = device_mesh(cfg)
    scen, eng, pool = build(cfg)
    if table is None:
        table = population.episodes(cells, n)
    total = len(table)
    rounds = Rounds(eng, mesh)
    n_batches, batch = batches(total, min(int(cfg.batch_size), total), rounds.n_devices)
    timing = Timing()
    frames, trajs, acts = [], [], []
    sinks = {} if stream is None else {k: results.ParquetStream(Path(stream) / f"{k}.parquet") for k in STREAMED}
    sharding = {"devices": rounds.n_devices, "batch": batch, "batches": n_batches, "padded": n_batches * batch - total}
    compiled = eng.first_calls
    shape = (batch, rounds.n_devices)
    try:
        for b in range(n_batches):
            start = b * batch
            rows = np.arange(start, min(start + batch, total))
            padded = np.concatenate([rows, np.full(batch - len(rows), rows[-1])]) if len(rows) < batch else rows
            ep = population.params(table, padded, int(cfg.seed))
            ep = ep._replace(dyn=jnp.asarray(eng.dyn.episode_data(np.asarray(ep.human.speed)), jnp.float32))
            ep = rounds.put(ep)
            hits = np.zeros(batch, np.int64)
            fallbacks = np.zeros(batch, np.int64)
            wall = np.zeros(batch, np.int64)
            capped = False
            if progress is not None and ("init", *shape) not in compiled:
                progress(start, total, time.perf_counter() - t_start, compiling=True)
            state, dt = _timed(rounds.init, ep)
            _account(timing, compiled, ("init", *shape), dt, "stepping_s")
            cap = max_rounds(cfg)
            for k in range(cap + 1):
                if k == cap:  # the cap reached with decisions still pending: what runs ends as round_cap
                    capped = True
                    break
                state, dt = _timed(rounds.advance, ep, state)
                _account(timing, compiled, ("advance", *shape), dt, "stepping_s")
                t0 = time.perf_counter()
                view = jax.device_get(rounds.view(ep, state))
                _account(timing, compiled, ("view", *shape), time.perf_counter() - t0, "transfer_s")
                pend = np.nonzero(view.pending)[0]
                if progress is not None:
                    ended = int(jnp.count_nonzero(state.status[: len(rows)] != task.RUNNING))
                    progress(start + ended, total, time.perf_counter() - t_start)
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
                    wall[i] += bool(p.wall_limited)
                arrays = engine.stack_plans(plans, pend, batch, p_f, p_e)
                arrays = rounds.put_plans(arrays)
                state, dt = _timed(rounds.apply, ep, state, *arrays)
                _account(timing, compiled, ("apply", *shape), dt, "stepping_s")
            if b == 0:
                sharding.update(layout(state))
            t0 = time.perf_counter()
            final = jax.device_get(state)
            del state, ep
            timing.transfer_s += time.perf_counter() - t0
            keep = slice(0, len(rows))
            # Wall-clock solve times are kept only in the run's timing, so that the
            # episode records repeat bit for bit.
            host = {"cache_hits": hits[keep], "fallbacks": fallbacks[keep], "wall_limited": wall[keep],
                    "round_cap": capped & (np.asarray(final.status)[keep] == task.RUNNING)}
            frame = metrics.episode_frame(final, keep, table, rows, cfg, host, eng.dyn)
            frames.append(frame)
            traj = metrics.trajectory_frame(final, keep, rows)
            act = metrics.action_frame(final, keep, rows)
            del final
            if sinks:
                sinks["episodes"].write(frame)
                sinks["trajectories"].write(traj)
                sinks["actions"].write(act)
            else:
                trajs.append(traj)
                acts.append(act)
            del traj, act
            if progress is not None:
                progress(min(start + batch, total), total, time.perf_counter() - t_start)
        files = _commit(sinks)
    finally:
        pool.close()
        for s in sinks.values():
            s.abort()  # after a commit: nothing left to drop
    timing.total_s = time.perf_counter() - t_start
    stats = {"solved": pool.solved, "cache_hits": pool.hits, "statuses": dict(pool.statuses), "solve_s": pool.solve_s,
             "wall_limited": pool.wall_limited}
    return RunResult(
        episodes=pd.concat(frames, ignore_index=True),
        trajectories=None if sinks else pd.concat(trajs, ignore_index=True),
        actions=None if sinks else pd.concat(acts, ignore_index=True),
        timing=timing,
        pool=stats,
        files=files,
        sharding=sharding,
    )


def _commit(sinks: dict) -> dict:
    """Rename every streamed table into place; a SIGINT or SIGTERM meanwhile is held until all are renamed."""
    if not sinks:
        return {}
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return {k: s.commit() for k, s in sinks.items()}
    got = []
    held = (signal.SIGINT, signal.SIGTERM)
    old = {sig: signal.signal(sig, lambda signum, frame: got.append(signum)) for sig in held}
    try:
        return {k: s.commit() for k, s in sinks.items()}
    finally:
        for sig in held:
            signal.signal(sig, old[sig])
        for sig in dict.fromkeys(got):  # each held signal once, as its own handler takes it
            if callable(old[sig]):
                old[sig](sig, None)  # Python's SIGINT handler (KeyboardInterrupt), the CLI's SIGTERM one
            elif sig == signal.SIGINT and old[sig] == signal.SIG_DFL:
                raise KeyboardInterrupt


def _account(timing, compiled, name, dt, field_name):
    """The first call of each jitted function at each batch shape counts as compilation (it includes that call's run)."""
    if name not in compiled:
        compiled.add(name)
        timing.compile_s += dt
    else:
        setattr(timing, field_name, getattr(timing, field_name) + dt)
