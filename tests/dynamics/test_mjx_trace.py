"""``MjxDynamics.round_loop_traced``: the batch round loop plus a per-step record, same episodes (real MJX).

A batch of three episodes (three walking speeds) is run round by round
twice from the same start, once with the engine's own jitted ``advance``
(the batch path) and once with the traced loop, the plans coming from the
real planning pool both times; a small trace capacity makes the traced loop
stop and resume inside rounds.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from conftest import compose_cfg
from hrcsim.dynamics import mjx as mjx_dyn
from hrcsim.model import state as state_lib
from hrcsim.run import engine, population, simulate

SPEEDS = (0.7, 1.2, 1.6)
ROUNDS = 6  # rounds compared (each ends at a robot decision)
CHUNK = 40  # trace records per call: several calls per round (steps_per_iteration is 16)


def _rounds(cfg, advance, chunk=None):
    """(state after each round, records per episode) of the batch, planning with the real pool."""
    _, eng, pool = simulate.build(cfg)
    cells = [population.Cell(p_follow=0.3, p_error=0.4, planner="adaptive", adaptive=True, fixed_p_f=1.0,
                             fixed_p_e=0.0, speed=v) for v in SPEEDS]
    table = population.episodes(cells, 1)
    rows = np.arange(len(table))
    ep = population.params(table, rows, int(cfg.seed))
    ep = ep._replace(dyn=jnp.asarray(eng.dyn.episode_data(np.asarray(ep.human.speed)), jnp.float32))
    running = jax.jit(lambda s: jax.vmap(state_lib.running)(s).any())
    s = eng.init(ep)
    states, records = [], [[] for _ in rows]
    try:
        for _ in range(ROUNDS):
            if chunk is None:
                s = advance(eng)(ep, s)
            else:
                while True:
                    s, tr = advance(eng)(ep, s, mjx_dyn.Trace.empty(len(rows), chunk))
                    tr = jax.device_get(tr)
                    for b in rows:
                        n = int(tr.n[b])
                        records[b].append(np.column_stack([tr.t[b, :n], tr.qpos[b, :n]]))
                    if not bool(running(s)):
                        break
            states.append(jax.device_get(s))
            s = simulate.plan_pending(eng, pool, ep, s, len(rows))
            if s is None:
                break
    finally:
        pool.close()
    return states, [np.concatenate(r) if r else np.zeros((0, 5)) for r in records]


@pytest.fixture(scope="module")
def both():
    cfg = compose_cfg("dynamics=mjx", "solver.processes=1", "seed=5")
    plain, _ = _rounds(cfg, lambda eng: eng.advance)
    traced_fn = {}

    def traced(eng):
        if "f" not in traced_fn:
            traced_fn["f"] = jax.jit(lambda ep, s, tr: eng.dyn.round_loop_traced(eng.steps, ep, s, tr))
        return traced_fn["f"]

    traced, records = _rounds(cfg, traced, chunk=CHUNK)
    return cfg, plain, traced, records


@pytest.mark.slow
def test_the_traced_loop_gives_the_batch_loops_states(both):
    _, plain, traced, _ = both
    assert len(plain) == len(traced) == ROUNDS
    for a, b in zip(plain, traced):
        for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)):
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_records_are_every_physics_step_up_to_the_rounds_end(both):
    cfg, plain, _, records = both
    final = plain[-1]
    period = cfg.dynamics.control_period_s
    for b, rec in enumerate(records):
        t, qpos = rec[:, 0], rec[:, 1:]
        assert len(t) > 100  # far more records than chunk (several calls per round)
        assert (np.diff(t) >= 0).all()
        # On the control-period grid; the last record is the state at the end of the last round.
        np.testing.assert_allclose(t / period, np.round(t / period), atol=1e-3)
        assert t[-1] <= float(final.t[b]) + 1e-6
        np.testing.assert_array_equal(qpos[-1], np.asarray(final.phys.qpos[b]))
        # One control period moves an agent at most its speed cap times the period.
        dt = np.diff(t)
        moved = np.linalg.norm(np.diff(qpos.reshape(-1, 2, 2), axis=0), axis=-1)  # (n - 1, agent)
        one = (dt > 0) & (dt < 1.5 * period)
        assert one.sum() > 50
        cap = np.array([SPEEDS[b], cfg.dynamics.robot_speed_mps])
        assert (moved[one] <= cap * period * (1 + 1e-4) + 1e-6).all()
        assert (moved[one].max(axis=0) > 0.9 * cap * period).all()  # and both reach their caps
        # A jump over a dwell moves nobody.
        assert (moved[dt > 1.5 * period] == 0).all()


def test_trace_capacity_must_exceed_a_burst():
    from hrcsim.pictures import trace

    cfg = compose_cfg("dynamics=mjx", "solver.processes=1")
    cell = population.cell_from_config(cfg.human, cfg.planner)
    with pytest.raises(ValueError, match="chunk=8"):
        trace.trace_episode(cfg, cell, 0, chunk=8)
