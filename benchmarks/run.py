"""End-to-end throughput of hrcsim: episodes/s and where the wall time goes, per population size.

    python -m benchmarks.run [--sizes 64,256,1024] [--dynamics event] [--population study|cell]
                             [--repeats R] [--set KEY=VALUE ...] [--out benchmarks/results/NAME.json] [--quick]

For each size N, one population runs to the end through
``hrcsim.run.simulate.simulate``:

* ``study`` (default): the paper's 27 study cells (3 p_follow x 3 p_error x
  3 planners), max(1, N // 27) humans each, so N=64 runs 54 episodes;
* ``cell``: the single mid cell p_follow=0.6, p_error=0.4, adaptive, N humans.

Reported per size (medians over the repeats; the solve-time percentiles
pool the fresh solves of all repeats): episodes/s (with and without the
compile time), the wall-time split of ``RunResult.timing`` (jitted stepping,
planning, host transfer, compile, rest), planning decisions per second of
planning time, the cache hit rate, and p50 / p99 of the per-decision solve
time of the non-cached solves (taken from an instrumented pool:
``benchmarks.common.instrumented``). The JSON also records the machine
(CPU count, JAX devices, load average before and after) and the git commit.

``--dynamics`` takes any backend the config group ``dynamics`` offers
(``conf/dynamics/*.yaml``); ``--set`` passes Hydra overrides
(``--set solver.cache=false``). ``--quick``: one tiny size (27 episodes),
one repeat, for CI. Default repeats: 3 up to 100 episodes, 2 up to 300, else 1.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks import common

DEFAULT_SIZES = (64, 256, 1024)  # about 4 minutes on a lightly loaded 2-core machine
QUICK_SIZES = (27,)
SPLIT = ("stepping_s", "planning_s", "transfer_s", "compile_s", "rest_s")
SCHEMA = "hrcsim-bench-run/1"
RESULT_KEYS = (
    "n_requested", "n_episodes", "cells", "humans_per_cell", "repeats", "wall_s", "episodes_per_s",
    "episodes_per_s_excl_compile", *SPLIT, "split_fraction", "rounds", "decisions", "solved", "cache_hits",
    "cache_hit_rate", "decisions_per_planning_s", "solve_ms_p50", "solve_ms_p99", "solve_statuses",
    "episode_statuses", "batch_size", "batches", "padded_episodes", "cpu_share", "per_repeat",
)


def default_repeats(n_episodes: int) -> int:
    return 3 if n_episodes <= 100 else 2 if n_episodes <= 300 else 1


def run_once(cfg, cells, per_cell) -> dict:
    """One instrumented run: timing split, pool counters, fresh solve times."""
    from hrcsim.run import simulate

    with common.instrumented() as pools:
        r = simulate.simulate(cfg, cells, per_cell)
    p, t = pools[0], r.timing
    out = {k: float(getattr(t, k)) for k in SPLIT}
    out.update(
        wall_s=float(t.total_s),
        rounds=int(t.rounds),
        decisions=int(t.decisions),
        solved=int(p.solved),
        cache_hits=int(p.hits),
        solve_statuses=dict(p.statuses),
        episode_statuses={str(k): int(v) for k, v in r.episodes.status.value_counts().items()},
        n_episodes=len(r.episodes),
        fresh_solve_s=p.fresh_solve_s,
    )
    return out


def measure(cfg, kind: str, n: int, repeats: int | None) -> dict:
    cells, per_cell = common.population(cfg, kind, n)
    n_ep = len(cells) * per_cell
    reps = repeats or default_repeats(n_ep)
    cpu0 = common.cpu_times()
    runs = [run_once(cfg, cells, per_cell) for _ in range(reps)]
    cpu = common.cpu_share(cpu0, common.cpu_times())
    batch = max(1, min(int(cfg.batch_size), n_ep))
    batches = -(-n_ep // batch)
    med = lambda k: float(np.median([r[k] for r in runs]))  # noqa: E731
    fresh = np.concatenate([np.asarray(r.pop("fresh_solve_s"), float) for r in runs])
    wall = med("wall_s")
    res = {
        "n_requested": n,
        "n_episodes": n_ep,
        "cells": len(cells),
        "humans_per_cell": per_cell,
        "repeats": reps,
        "wall_s": wall,
        "episodes_per_s": float(np.median([n_ep / r["wall_s"] for r in runs])),
        "episodes_per_s_excl_compile": float(np.median([n_ep / (r["wall_s"] - r["compile_s"]) for r in runs])),
    }
    res.update({k: med(k) for k in SPLIT})
    res["split_fraction"] = {k: float(np.median([r[k] / r["wall_s"] for r in runs])) for k in SPLIT}
    res.update(
        rounds=int(med("rounds")),
        decisions=int(med("decisions")),
        solved=int(med("solved")),
        cache_hits=int(med("cache_hits")),
        cache_hit_rate=float(np.median([r["cache_hits"] / max(1, r["decisions"]) for r in runs])),
        decisions_per_planning_s=float(np.median([r["decisions"] / r["planning_s"] for r in runs if r["planning_s"] > 0] or [np.nan])),
        solve_ms_p50=1e3 * common.pct(fresh, 50),
        solve_ms_p99=1e3 * common.pct(fresh, 99),
        solve_statuses=runs[-1]["solve_statuses"],
        episode_statuses=runs[-1]["episode_statuses"],
        batch_size=batch,
        batches=batches,
        padded_episodes=batches * batch - n_ep,  # copies of the last episode that fill the last batch
        cpu_share=cpu,  # machine-wide, during this size's runs: idle, stolen by other VMs, user
        per_repeat=runs,
    )
    return res


def compose_or_exit(overrides: list[str]):
    from hydra.errors import HydraException

    from hrcsim import validate

    try:
        return common.compose(*overrides)
    except (HydraException, validate.ConfigError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"benchmarks.run: {msg}\n  dynamics backends in conf/dynamics: {common.dynamics_options()}", file=sys.stderr)
        sys.exit(2)


def table(results: list[dict]) -> str:
    head = (
        f"{'N':>6s} {'eps':>6s} {'rep':>3s} {'wall s':>7s} {'ep/s':>7s} {'ep/s*':>7s} {'step s':>7s} {'plan s':>7s} "
        f"{'xfer s':>7s} {'comp s':>7s} {'rest s':>7s} {'dec':>7s} {'dec/s':>7s} {'hit %':>6s} {'p50 ms':>7s} {'p99 ms':>7s}"
    )
    lines = [head, "-" * len(head)]
    for r in results:
        lines.append(
            f"{r['n_requested']:>6d} {r['n_episodes']:>6d} {r['repeats']:>3d} {r['wall_s']:7.1f} {r['episodes_per_s']:7.1f} "
            f"{r['episodes_per_s_excl_compile']:7.1f} {r['stepping_s']:7.2f} {r['planning_s']:7.1f} {r['transfer_s']:7.2f} "
            f"{r['compile_s']:7.1f} {r['rest_s']:7.2f} {r['decisions']:>7d} {r['decisions_per_planning_s']:7.0f} "
            f"{100 * r['cache_hit_rate']:6.1f} {r['solve_ms_p50']:7.2f} {r['solve_ms_p99']:7.2f}"
        )
    lines.append("ep/s* excludes compile; dec/s = decisions per second of planning; p50/p99: non-cached solves")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default=None, help="comma-separated N (default %s)" % ",".join(map(str, DEFAULT_SIZES)))
    ap.add_argument("--dynamics", default="event", help="a backend of conf/dynamics (%s)" % ", ".join(common.dynamics_options()))
    ap.add_argument("--population", choices=("study", "cell"), default="study")
    ap.add_argument("--repeats", type=int, default=None)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="Hydra override (repeatable)")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--quick", action="store_true", help="one tiny size, one repeat (CI)")
    a = ap.parse_args(argv)
    sizes = [int(x) for x in a.sizes.split(",")] if a.sizes else list(QUICK_SIZES if a.quick else DEFAULT_SIZES)
    repeats = 1 if a.quick and a.repeats is None else a.repeats
    overrides = [f"dynamics={a.dynamics}", *a.set]
    cfg = compose_or_exit(overrides)
    out_path = a.out or common.RESULTS / ("quick.json" if a.quick else f"run_{a.dynamics}_{a.population}.json")
    doc = {
        "schema": SCHEMA,
        "created": common.now(),
        "argv": sys.argv[1:] if argv is None else list(argv),
        "machine": common.machine(),
        "git": common.git_state(),
        "config": {
            "dynamics": cfg.dynamics.name,
            "population": a.population,
            "overrides": overrides,
            "batch_size": int(cfg.batch_size),
            "seed": int(cfg.seed),
            "pattern": cfg.scenario.pattern,
            "solver": {k: getattr(cfg.solver, k) for k in vars(cfg.solver)},
        },
        "results": [],
    }
    print(f"benchmarks.run: population={a.population} dynamics={cfg.dynamics.name} sizes={sizes} "
          f"cpus={os.cpu_count()} load={os.getloadavg()[0]:.1f}", flush=True)
    t0 = time.perf_counter()
    for n in sizes:
        res = measure(cfg, a.population, n, repeats)
        doc["results"].append(res)
        print(f"  N={n}: {res['n_episodes']} episodes x {res['repeats']}, {res['episodes_per_s']:.1f} episodes/s", flush=True)
        common.write_json(out_path, doc)  # partial results survive an interrupted run
    doc["total_wall_s"] = time.perf_counter() - t0
    doc["machine"]["load_avg_end"] = list(os.getloadavg())
    common.write_json(out_path, doc)
    print(table(doc["results"]))
    print(f"wrote {out_path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
