"""Synthetic-human populations: which humans, with which planner, in a run.

A run is a list of cells; a cell is one human behaviour (p_follow, p_error,
speed, drift) and one planner variant, replicated ``n`` times. Episode ``i``
of every cell draws from the same PRNG stream ``fold_in(seed, i)``, so the
planners of a study meet the same humans (common random numbers) and a
human's result does not depend on how the episodes are batched.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from hrcsim.run import engine
from hrcsim.model import human

NEVER = 2.0  # a drift fraction above 1: the drift never happens


@dataclass(frozen=True)
class Cell:
    p_follow: float
    p_error: float
    planner: str
    adaptive: bool
    fixed_p_f: float
    fixed_p_e: float
    speed: float = 1.2
    drift_at: float | None = None
    p_follow_after: float | None = None
    p_error_after: float | None = None
    drift_to: float | None = None  # a gradual change ends here (fraction of spots placed correctly); None: a step
    p_assign: float | None = None  # None: g(p_follow)
    p_assign_first: float | None = None  # the episode's first move; None: p_assign
    p_assign_queued: float | None = None  # while the robot has a human-assigned subtask waiting; None: p_assign
    start_s: float = 0.0  # the human's first decision, s after the start
    think_s: float = 0.0  # an own placement is chosen no sooner than this after the previous action's end
    oracle: bool = False  # the planner plans with the human's true current p_follow, p_error


def cell_from_config(human_cfg, planner_cfg) -> Cell:
    d = human_cfg.drift
    return Cell(
        p_follow=float(human_cfg.p_follow),
        p_error=float(human_cfg.p_error),
        planner=str(planner_cfg.name),
        adaptive=bool(planner_cfg.adaptive),
        fixed_p_f=float(planner_cfg.fixed_p_f),
        fixed_p_e=float(planner_cfg.fixed_p_e),
        speed=float(human_cfg.speed),
        drift_at=None if d.at_fraction is None else float(d.at_fraction),
        p_follow_after=None if d.p_follow is None else float(d.p_follow),
        p_error_after=None if d.p_error is None else float(d.p_error),
        drift_to=None if d.to_fraction is None else float(d.to_fraction),
        oracle=bool(planner_cfg.oracle),
    )


@dataclass(frozen=True)
class EpisodeTable:
    """Host-side list of all episodes of a run (one row each)."""

    cell: np.ndarray  # index into the cell list
    index: np.ndarray  # episode index within its cell (the PRNG stream)
    cells: tuple

    def __len__(self) -> int:
        return len(self.cell)


def episodes(cells: list[Cell], n: int) -> EpisodeTable:
    cell = np.repeat(np.arange(len(cells)), n)
    index = np.tile(np.arange(n), len(cells))
    return EpisodeTable(cell=cell, index=index, cells=tuple(cells))


def rows(table: EpisodeTable, lo: int, hi: int) -> EpisodeTable:
    """Rows ``[lo, hi)`` of ``table``: the same episodes (cells and PRNG streams) as in the whole table.

    A shard of a cell (``shard=i/k``) runs these; its records are those rows of the whole run's."""
    return EpisodeTable(cell=table.cell[lo:hi], index=table.index[lo:hi], cells=table.cells)


def individuals(cells: list[Cell]) -> EpisodeTable:
    """One episode per cell (a population of distinct humans), each its own PRNG stream."""
    return EpisodeTable(cell=np.arange(len(cells)), index=np.arange(len(cells)), cells=tuple(cells))


def _rate_or_p_assign(cs, field: str) -> jax.Array:
    """Each cell's assignment rate ``field`` (its p_assign where unset; NaN: g(p_follow))."""
    v = [getattr(c, field) if getattr(c, field) is not None else c.p_assign for c in cs]
    return jnp.asarray(np.array([np.nan if x is None else x for x in v], np.float32))


def params(table: EpisodeTable, rows: np.ndarray, seed: int) -> engine.EpisodeParams:
    """Batched episode parameters for the given rows of the table."""
    cs = [table.cells[c] for c in table.cell[rows]]

    def col(f, default=None):
        return jnp.asarray(np.array([default if getattr(c, f) is None else getattr(c, f) for c in cs], np.float32))

    p_follow = col("p_follow")
    p_error = col("p_error")
    hp = human.HumanParams(
        p_follow=p_follow,
        p_error=p_error,
        speed=col("speed"),
        drift_at=col("drift_at", NEVER),
        drift_to=col("drift_to", np.nan),
        p_follow_after=jnp.where(jnp.isnan(col("p_follow_after", np.nan)), p_follow, col("p_follow_after", np.nan)),
        p_error_after=jnp.where(jnp.isnan(col("p_error_after", np.nan)), p_error, col("p_error_after", np.nan)),
        p_assign=jnp.stack([_rate_or_p_assign(cs, "p_assign_first"), col("p_assign", np.nan),
                            _rate_or_p_assign(cs, "p_assign_queued")], axis=-1),
        start_s=col("start_s"),
        think_s=col("think_s"),
    )
    base = jax.random.PRNGKey(seed)
    keys = jax.vmap(lambda i: jax.random.fold_in(base, i))(jnp.asarray(table.index[rows], jnp.uint32))
    return engine.EpisodeParams(
        human=hp,
        adaptive=jnp.asarray(np.array([c.adaptive for c in cs])),
        fixed_p_f=col("fixed_p_f"),
        fixed_p_e=col("fixed_p_e"),
        oracle=jnp.asarray(np.array([c.oracle for c in cs])),
        key=keys,
        dyn=jnp.zeros((len(rows), 1), jnp.float32),  # filled by the dynamics backend
    )
