"""The MJX positions of one episode, recorded step by step for its pictures (``dynamics=mjx``).

A batch run keeps no positions. ``trace_episode`` runs the one episode
``hrcsim render`` draws again, through the engine's own round functions
except that the round loop is ``MjxDynamics.round_loop_traced``: the same
operations in the same order, plus one record (time, both agents' MJX
``qpos``, their phases) per physics operation. The host side of a round is
``simulate``'s: the pending decisions go to the same planning pool and the
plans are written back with the engine's ``apply_plans``. The episode's
action log comes out of the same rollout, so the caller can check that it is
the episode of the batch run (``hrcsim render`` does, and stops if not).

``MjxTrace.positions_at`` is what the frames are drawn from: the recorded
positions at a recorded time, linear interpolation between the two records
around any other time (a control period, or a jump over a dwell during
which nothing moves).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

TRACE_CHUNK = 4096  # records per call of the traced round loop (a chunk is emptied to the host in between)


@dataclass
class MjxTrace:
    """One episode's recorded MJX state: ``t`` (n,) ascending from 0, ``qpos`` (n, 4), phases (n,)."""

    t: np.ndarray
    qpos: np.ndarray  # human x, y, robot x, y (the scene's qpos layout)
    h_ph: np.ndarray  # mjx.HP_* after each record's operation
    r_ph: np.ndarray  # mjx.RP_*
    actions: pd.DataFrame  # the rollout's own action log (``metrics.action_frame``)
    period_s: float  # the MJX control period (one ``mjx.step``)

    def qpos_at(self, t: float) -> np.ndarray:
        """(4,) qpos at sim time ``t``: the last record at ``t``, else interpolated between its neighbours."""
        i = int(np.searchsorted(self.t, t, side="right")) - 1
        if i < 0:
            return self.qpos[0].copy()
        if i >= len(self.t) - 1 or self.t[i] == t:
            return self.qpos[i].copy()
        w = (t - self.t[i]) / (self.t[i + 1] - self.t[i])
        return ((1.0 - w) * self.qpos[i] + w * self.qpos[i + 1]).astype(self.qpos.dtype)

    def first_phase(self, agent: int, phase: int, t0: float, t1: float) -> float | None:
        """First recorded time in ``(t0, t1]`` at which ``agent`` (0 human, 1 robot) is in ``phase``."""
        ph = self.h_ph if agent == 0 else self.r_ph
        hit = np.nonzero((ph == phase) & (self.t > t0) & (self.t <= t1))[0]
        return float(self.t[hit[0]]) if len(hit) else None


def trace_episode(cfg, cell, index: int, chunk: int = TRACE_CHUNK) -> MjxTrace:
    """Run episode ``index`` of ``cell`` under ``cfg`` (``dynamics=mjx``) with the per-step trace on.

    ``chunk``: records per call of the traced round loop (memory only: the records do not depend on it).
    """
    import jax
    import jax.numpy as jnp

    from hrcsim.dynamics import mjx as mjx_dyn
    from hrcsim.model import state as state_lib
    from hrcsim.run import engine, metrics, population, simulate

    _, eng, pool = simulate.build(cfg)
    dyn = eng.dyn
    if not isinstance(dyn, mjx_dyn.MjxDynamics):
        raise ValueError(f"dynamics={dyn.name}: only dynamics=mjx steps positions that can be traced")
    table = population.EpisodeTable(cell=np.array([0]), index=np.array([int(index)]), cells=(cell,))
    rows = np.arange(1)
    ep = population.params(table, rows, int(cfg.seed))
    ep = ep._replace(dyn=jnp.asarray(dyn.episode_data(np.asarray(ep.human.speed)), jnp.float32))
    advance = jax.jit(lambda ep, s, tr: dyn.round_loop_traced(eng.steps, ep, s, tr))
    running = jax.jit(lambda s: jax.vmap(state_lib.running)(s).any())
    if chunk <= dyn.steps_per_iteration:
        raise ValueError(f"chunk={chunk}: must exceed dynamics.steps_per_iteration={dyn.steps_per_iteration}")
    empty = mjx_dyn.Trace.empty(1, int(chunk), int(dyn.home_qpos.shape[0]))

    state = eng.init(ep)
    first = jax.device_get(state)
    chunks = [(np.zeros(1, np.float32), np.asarray(first.phys.qpos)[:1], np.asarray(first.phys.h_ph)[:1],
               np.asarray(first.phys.r_ph)[:1])]
    try:
        for _ in range(simulate.max_rounds(cfg)):
            while True:
                state, tr = advance(ep, state, empty)
                tr = jax.device_get(tr)
                n = int(tr.n[0])
                chunks.append((tr.t[0, :n], tr.qpos[0, :n], tr.h_ph[0, :n], tr.r_ph[0, :n]))
                if not bool(running(state)):
                    break
            planned = simulate.plan_pending(eng, pool, ep, state, 1)
            if planned is None:
                break
            state = planned
    finally:
        pool.close()
    final = jax.device_get(state)
    t, qpos, h_ph, r_ph = (np.concatenate(c) for c in zip(*chunks))
    return MjxTrace(t=t.astype(np.float64), qpos=qpos.astype(np.float64), h_ph=h_ph, r_ph=r_ph,
                    actions=metrics.action_frame(final, slice(0, 1), rows), period_s=float(dyn.period))
