"""Record real planning decisions of a simulation run to an npz file (no pickle).

    python -m benchmarks record [--humans 20] [--population study|cell] [--out benchmarks/data/decisions.npz]
                                [--all] [--set KEY=VALUE ...] [--sample K --sample-out PATH]

Runs the population (default: the paper's 27 study cells x 20 humans, event
dynamics unless ``--set dynamics=...``, cache on) through ``hrcsim.run.simulate.simulate`` with an
instrumented pool and writes every decision the planner actually solved
(the distinct, non-cached ones; ``--all`` keeps the cache hits too) with
the plan hrcsim gave it. ``benchmarks.common.load_decisions`` reads it back
as ``hrcsim.planning.planner.Decision`` objects.

Arrays: state, busy, t_h, t_r, robot_can, human_can (n, 20); human_remaining,
p_f, p_e, c_f, c_v, c_e (n,); x_round, x_cache_hit, x_status, x_action,
x_spot, x_retries, x_makespan, x_solve_s (n,); meta_json (the run's
settings: cost_scale, solver, population, counts).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks import common

DEFAULT_OUT = Path(__file__).resolve().parent / "data" / "decisions.npz"


def record(humans: int, kind: str, overrides: list[str], keep_all: bool = False):
    """(decisions, extra columns, meta) of one instrumented run."""
    from hrcsim.run import simulate

    cfg = common.compose(*common.cell_overrides(kind), *overrides)
    cells, per_cell = common.population(cfg, kind, humans * (27 if kind == "study" else 1))
    t0 = time.perf_counter()
    with common.instrumented(record=True) as pools:
        r = simulate.simulate(cfg, cells, per_cell)
    wall = time.perf_counter() - t0
    p = pools[0]
    keep = [i for i, h in enumerate(p.hit_flags) if keep_all or not h]
    ds = [p.decisions[i] for i in keep]
    plans = [p.plans[i] for i in keep]
    extra = {
        "round": np.asarray([p.round_of[i] for i in keep], np.int32),
        "cache_hit": np.asarray([p.hit_flags[i] for i in keep], bool),
        "status": np.asarray([q.status for q in plans], "U8"),
        "action": np.asarray([q.action for q in plans], np.int8),
        "spot": np.asarray([q.spot for q in plans], np.int8),
        "retries": np.asarray([q.retries for q in plans], np.int8),
        "makespan": np.asarray([q.makespan for q in plans], np.float64),
        "solve_s": np.asarray([q.solve_s for q in plans], np.float64),
    }
    meta = {
        "created": common.now(),
        "population": kind,
        "cells": len(cells),
        "humans_per_cell": per_cell,
        "episodes": len(r.episodes),
        "overrides": overrides,
        "cost_scale": int(cfg.solver.cost_scale),
        "solver": {k: getattr(cfg.solver, k) for k in vars(cfg.solver)},
        "pattern": cfg.scenario.pattern,
        "dynamics": cfg.dynamics.name,
        "decisions_seen": p.n_decisions,
        "cache_hits": p.n_hits,
        "kept": len(ds),
        "keep_all": keep_all,
        "wall_s": wall,
        "git": common.git_state(),
        "machine": common.machine(),
    }
    return ds, extra, meta


def sample(ds, extra, k: int, seed: int = 0) -> list[int]:
    """Indices of ``k`` decisions: the hardest kinds first (retries, corrections, a busy human), then random."""
    rng = np.random.default_rng(seed)
    from hrcsim.model import task

    corr = np.array([bool((d.state == task.MISPLACED).any()) for d in ds])
    busy = np.array([bool((d.busy != 0).any()) for d in ds])
    retry = extra["retries"] > 0
    picked: list[int] = []
    for mask in (retry, corr & busy, corr, busy):
        idx = [i for i in rng.permutation(np.flatnonzero(mask)) if i not in picked]
        picked += idx[: max(1, k // 6)]
    rest = [i for i in rng.permutation(len(ds)) if i not in picked]
    picked += rest[: max(0, k - len(picked))]
    return sorted(picked[:k])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks record", description=__doc__.split("\n\n")[0])
    ap.add_argument("--humans", type=int, default=20, help="humans per cell")
    ap.add_argument("--population", choices=("study", "cell"), default="study")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT)
    ap.add_argument("--all", action="store_true", help="keep cache hits too")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="Hydra override")
    ap.add_argument("--sample", type=int, default=0, help="also write a sample of K decisions")
    ap.add_argument("--sample-out", type=Path, default=None)
    a = ap.parse_args(argv)
    if not any(o.split("=", 1)[0].lstrip("+") == "dynamics" for o in a.set):
        a.set = ["dynamics=event", *a.set]  # as data/decisions.npz was recorded; the config's default is mjx
    ds, extra, meta = record(a.humans, a.population, a.set, a.all)
    path = common.save_decisions(a.out, ds, meta, extra)
    print(
        f"recorded {len(ds)} decisions ({meta['decisions_seen']} seen, {meta['cache_hits']} cache hits) "
        f"from {meta['episodes']} episodes in {meta['wall_s']:.1f} s -> {path}"
    )
    if a.sample:
        idx = sample(ds, extra, a.sample)
        out = a.sample_out or a.out.with_name(a.out.stem + f"_sample{a.sample}.npz")
        m = dict(meta, kept=len(idx), sampled_from=str(a.out.name))
        common.save_decisions(out, [ds[i] for i in idx], m, {k: v[idx] for k, v in extra.items()})
        print(f"sample of {len(idx)} -> {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
