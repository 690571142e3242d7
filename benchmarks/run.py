"""Throughput of hrcsim: episodes/s and where the wall time goes, per population size, backend and variant.

    python -m benchmarks run [--sizes 64,256,1024] [--dynamics event[,mjx]] [--population study|cell]
                             [--cell 0.6,0.4,adaptive] [--variant "KEY=V;KEY=V" ...] [--one-batch]
                             [--repeats R] [--set KEY=VALUE ...] [--out benchmarks/results/NAME.json] [--quick]

For each size N, one population runs to the end through
``hrcsim.run.simulate.simulate``:

* ``study`` (default): the paper's 27 study cells (3 p_follow x 3 p_error x
  3 planners), max(1, N // 27) humans each, so N=64 runs 54 episodes;
* ``cell``: one cell (``--cell``, default p_follow=0.6, p_error=0.4, adaptive), N humans.

Reported per size and variant (medians over the repeats; the solve-time
percentiles pool the fresh solves of all repeats): episodes/s (with and
without compile), the wall-time split of ``RunResult.timing`` (jitted
stepping, planning, host transfer, compile, rest), decisions per second of
planning, the cache hit rate, p50 / p99 of the non-cached solves (from an
instrumented pool: ``benchmarks.common.instrumented``), physics steps per
episode (mjx) and the means of the main episode metrics. The JSON also
records the machine (CPU count, JAX devices, load and CPU steal) and the commit.

Variants: every backend of ``--dynamics`` (comma-separated) times every
``--variant`` (a ``;``-separated list of Hydra overrides; "" = as
configured). With more than one, each repeat runs them all, the order
rotating from repeat to repeat, and each variant after the first gets the
median of its paired ratios to the first (planning, wall) and whether its
episode records (all but ``cache_hits``) equal the first's. That is the
side-by-side A/B for a shared, noisy machine: ``--dynamics event,mjx
--population cell --one-batch`` is the mjx-vs-event throughput table,
``--variant "" --variant solver.schedule_memo=false`` a planner-setting A/B.

Each run starts with an empty plan store and fresh planning workers. The
engine (and its compiled round functions) is kept across the runs of a
process, so only a variant's first run compiles: ``compile_s`` is that run's,
``episodes_per_s_excl_compile`` leaves it out. ``--one-batch`` sets
``batch_size`` to the size's episode count. ``--quick``: 27 episodes, one
repeat (CI). Default repeats: 3 up to 100 episodes, 2 up to 300, else 1.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks import common

DEFAULT_SIZES = (64, 256, 1024)  # about 2-4 minutes on a lightly loaded 2-core machine
QUICK_SIZES = (27,)
SPLIT = ("stepping_s", "planning_s", "transfer_s", "compile_s", "rest_s")
SCHEMA = "hrcsim-bench-run/2"
MEANS = ("makespan", "n_human_errors", "n_assigned_to_human", "human_red_wait_s", "human_idle_s")
RESULT_KEYS = (
    "variant", "dynamics", "overrides", "n_requested", "n_episodes", "cells", "humans_per_cell", "repeats",
    "wall_s", "episodes_per_s", "episodes_per_s_excl_compile", *SPLIT, "split_fraction", "rounds", "decisions",
    "solved", "cache_hits", "cache_hit_rate", "decisions_per_planning_s", "solve_ms_p50", "solve_ms_p99",
    "solve_statuses", "episode_statuses", "physics_steps_per_episode", "means", "batch_size", "batches",
    "padded_episodes", "cpu_share", "per_repeat",
)


def default_repeats(n_episodes: int) -> int:
    return 3 if n_episodes <= 100 else 2 if n_episodes <= 300 else 1


def records_digest(episodes) -> str:
    """A digest of the episode records, less ``cache_hits`` (which hits a round has depends on its batch)."""
    import pandas as pd

    h = pd.util.hash_pandas_object(episodes.drop(columns=["cache_hits"], errors="ignore"), index=False)
    return hashlib.blake2b(h.to_numpy().tobytes(), digest_size=16).hexdigest()


def run_once(cfg, cells, per_cell) -> dict:
    """One instrumented run: timing split, pool counters, fresh solve times, outcome means."""
    from hrcsim.run import simulate

    with common.instrumented() as pools:
        r = simulate.simulate(cfg, cells, per_cell)
    p, t, df = pools[0], r.timing, r.episodes
    out = {k: float(getattr(t, k)) for k in SPLIT}
    out.update(
        wall_s=float(t.total_s),
        rounds=int(t.rounds),
        decisions=int(t.decisions),
        solved=int(p.solved),
        cache_hits=int(p.hits),
        solve_statuses=dict(p.statuses),
        episode_statuses={str(k): int(v) for k, v in df.status.value_counts().items()},
        n_episodes=len(df),
        physics_steps_per_episode=float(df.n_physics_steps.mean()) if "n_physics_steps" in df else 0.0,
        means={c: float(df[c].mean()) for c in MEANS if c in df},
        records=records_digest(df),
        fresh_solve_s=p.fresh_solve_s,
    )
    return out


def summarize(runs: list[dict], cfg, n: int, n_cells: int, per_cell: int, cpu: dict) -> dict:
    """Medians over the repeats of one size and variant (compile: the first run's)."""
    n_ep = runs[0]["n_episodes"]
    med = lambda k: float(np.median([r[k] for r in runs]))  # noqa: E731
    fresh = np.concatenate([np.asarray(r.pop("fresh_solve_s"), float) for r in runs])
    batch = max(1, min(int(cfg.batch_size), n_ep))
    batches = -(-n_ep // batch)
    res = {
        "n_requested": n,
        "n_episodes": n_ep,
        "cells": n_cells,
        "humans_per_cell": per_cell,
        "repeats": len(runs),
        "wall_s": med("wall_s"),
        "episodes_per_s": float(np.median([n_ep / r["wall_s"] for r in runs])),
        "episodes_per_s_excl_compile": float(np.median([n_ep / (r["wall_s"] - r["compile_s"]) for r in runs])),
    }
    res.update({k: med(k) for k in SPLIT})
    res["compile_s"] = runs[0]["compile_s"]  # later runs reuse the engine: they compile nothing
    res["split_fraction"] = {k: float(np.median([r[k] / r["wall_s"] for r in runs])) for k in SPLIT}
    res.update(
        rounds=int(med("rounds")),
        decisions=int(med("decisions")),
        solved=int(med("solved")),
        cache_hits=int(med("cache_hits")),
        cache_hit_rate=float(np.median([r["cache_hits"] / max(1, r["decisions"]) for r in runs])),
        decisions_per_planning_s=float(np.median(
            [r["decisions"] / r["planning_s"] for r in runs if r["planning_s"] > 0] or [np.nan])),
        solve_ms_p50=1e3 * common.pct(fresh, 50),
        solve_ms_p99=1e3 * common.pct(fresh, 99),
        solve_statuses=runs[-1]["solve_statuses"],
        episode_statuses=runs[-1]["episode_statuses"],
        physics_steps_per_episode=med("physics_steps_per_episode"),
        means=runs[-1]["means"],
        batch_size=batch,
        batches=batches,
        padded_episodes=batches * batch - n_ep,  # copies of the last episode that fill the last batch
        cpu_share=cpu,  # machine-wide, during this size's runs: idle, stolen by other VMs, user
        per_repeat=runs,
    )
    return res


def paired(runs: list[dict], ref: list[dict]) -> dict:
    """Median over repeats of each run's planning / wall over the same repeat's run of the first variant."""
    ratio = lambda k: float(np.median([a[k] / b[k] for a, b in zip(runs, ref) if b[k] > 0] or [np.nan]))  # noqa: E731
    return {"planning_paired_ratio": ratio("planning_s"), "wall_paired_ratio": ratio("wall_s"),
            "same_records": all(a["records"] == b["records"] for a, b in zip(runs, ref))}


def measure(variants: dict, kind: str, cell: str, n: int, repeats: int | None, one_batch: bool) -> list[dict]:
    """One size: every variant (name -> overrides) ``repeats`` times, the order rotating; one result each."""
    first = common.compose_or_exit(*common.cell_overrides(kind, cell), *variants[next(iter(variants))])
    cells, per_cell = common.population(first, kind, n)
    n_ep = len(cells) * per_cell
    reps = repeats or default_repeats(n_ep)
    cfgs = {}
    for name, ov in variants.items():  # the cell first, so that a variant or --set may change it
        cfg = common.compose_or_exit(*common.cell_overrides(kind, cell), *ov, *([f"batch_size={n_ep}"] if one_batch else []))
        cfgs[name] = (cfg, *common.population(cfg, kind, n))
    names = list(variants)
    runs = {k: [] for k in names}
    cpu0 = common.cpu_times()
    for rep in range(reps):
        for name in names[rep % len(names):] + names[: rep % len(names)]:
            runs[name].append(run_once(*cfgs[name]))
            if len(names) > 1:
                r = runs[name][-1]
                print(f"    rep {rep} {name}: wall {r['wall_s']:.1f} s, planning {r['planning_s']:.1f} s", flush=True)
    cpu = common.cpu_share(cpu0, common.cpu_times())
    out = []
    for name in names:
        cfg, cells_v, per_cell_v = cfgs[name]
        res = {"variant": name, "dynamics": cfg.dynamics.name, "overrides": variants[name]}
        if name != names[0]:
            res["vs_first"] = paired(runs[name], runs[names[0]])
        res.update(summarize(runs[name], cfg, n, len(cells_v), per_cell_v, cpu))
        out.append(res)
    return out


def table(results: list[dict]) -> str:
    w = max([7] + [len(r["variant"]) for r in results])
    head = (
        f"{'N':>6s} {'variant':<{w}s} {'eps':>6s} {'rep':>3s} {'wall s':>7s} {'ep/s':>7s} {'ep/s*':>7s} {'step s':>7s} "
        f"{'plan s':>7s} {'xfer s':>7s} {'comp s':>7s} {'rest s':>7s} {'dec':>7s} {'dec/s':>7s} {'hit %':>6s} "
        f"{'p50 ms':>7s} {'p99 ms':>7s} {'plan x':>7s}"
    )
    lines = [head, "-" * len(head)]
    for r in results:
        x = r.get("vs_first", {}).get("planning_paired_ratio", 1.0)
        lines.append(
            f"{r['n_requested']:>6d} {r['variant']:<{w}s} {r['n_episodes']:>6d} {r['repeats']:>3d} {r['wall_s']:7.1f} "
            f"{r['episodes_per_s']:7.1f} {r['episodes_per_s_excl_compile']:7.1f} {r['stepping_s']:7.2f} "
            f"{r['planning_s']:7.1f} {r['transfer_s']:7.2f} {r['compile_s']:7.1f} {r['rest_s']:7.2f} "
            f"{r['decisions']:>7d} {r['decisions_per_planning_s']:7.0f} {100 * r['cache_hit_rate']:6.1f} "
            f"{r['solve_ms_p50']:7.2f} {r['solve_ms_p99']:7.2f} {x:7.2f}"
        )
    lines.append("ep/s* excludes compile; dec/s = decisions per second of planning; p50/p99: non-cached solves; "
                 "plan x: paired planning ratio to the first variant")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks run", description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default=None, help="comma-separated N (default %s)" % ",".join(map(str, DEFAULT_SIZES)))
    ap.add_argument("--dynamics", default="event",
                    help="comma-separated backends of conf/dynamics (%s)" % ", ".join(common.dynamics_options()))
    ap.add_argument("--population", choices=("study", "cell"), default="study")
    ap.add_argument("--cell", default=common.MID_CELL, help="p_follow,p_error,planner of --population cell")
    ap.add_argument("--variant", action="append", default=None, metavar="OVERRIDES",
                    help='";"-separated Hydra overrides, "" = as configured (repeatable; the first is the reference)')
    ap.add_argument("--one-batch", action="store_true", help="batch_size = the episodes of the size")
    ap.add_argument("--repeats", type=int, default=None)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="Hydra override for every variant")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--quick", action="store_true", help="one tiny size, one repeat (CI)")
    a = ap.parse_args(argv)
    sizes = [int(x) for x in a.sizes.split(",")] if a.sizes else list(QUICK_SIZES if a.quick else DEFAULT_SIZES)
    repeats = 1 if a.quick and a.repeats is None else a.repeats
    backends = [d for d in a.dynamics.split(",") if d]
    variants = {}
    for dyn in backends:
        for v in a.variant or [""]:
            ov = [x for x in v.split(";") if x]
            name = dyn + (f" + {';'.join(ov)}" if ov else "")
            variants[name] = [f"dynamics={dyn}", *a.set, *ov]
    for ov in variants.values():
        common.compose_or_exit(*ov)  # fail before any run on a misspelt key or backend
    tag = a.dynamics.replace(",", "_")
    out_path = a.out or common.RESULTS / ("quick.json" if a.quick else f"run_{tag}_{a.population}.json")
    doc = {
        "schema": SCHEMA,
        "created": common.now(),
        "argv": sys.argv[1:] if argv is None else list(argv),
        "machine": common.machine(),
        "git": common.git_state(),
        "config": {"population": a.population, "cell": a.cell if a.population == "cell" else None,
                   "variants": variants, "one_batch": a.one_batch},
        "results": [],
    }
    first = common.compose(*next(iter(variants.values())))
    doc["config"].update(dynamics=first.dynamics.name, batch_size=int(first.batch_size), seed=int(first.seed),
                         pattern=first.scenario.pattern,
                         solver={k: getattr(first.solver, k) for k in vars(first.solver)})
    print(f"benchmarks run: population={a.population} variants={list(variants)} sizes={sizes} "
          f"cpus={os.cpu_count()} load={os.getloadavg()[0]:.1f}", flush=True)
    t0 = time.perf_counter()
    for n in sizes:
        for res in measure(variants, a.population, a.cell, n, repeats, a.one_batch):
            doc["results"].append(res)
            print(f"  N={n} {res['variant']}: {res['n_episodes']} episodes x {res['repeats']}, "
                  f"{res['episodes_per_s']:.1f} episodes/s", flush=True)
        common.write_json(out_path, doc)  # partial results survive an interrupted run
    doc["total_wall_s"] = time.perf_counter() - t0
    doc["machine"]["load_avg_end"] = list(os.getloadavg())
    common.write_json(out_path, doc)
    print(table(doc["results"]))
    print(f"wrote {out_path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
