"""Episodes/s of dynamics=mjx against dynamics=event, side by side in one process.

    python -m benchmarks.mjx_vs_event [--sizes 64,256,1024] [--population cell|study] [--repeats R]
                                      [--set KEY=VALUE ...] [--out benchmarks/results/NAME.json]

For each N, both backends run the same population (``cell``: p_follow=0.6,
p_error=0.4, adaptive, N humans; ``study``: the 27 paper cells, N // 27 each)
through ``hrcsim.run.simulate`` with ``batch_size=N`` (one batch), event first,
then mjx, so that both see the same machine load. Reported per run: wall
time, episodes/s (with and without compile), the split of the wall time into
stepping (jitted advance and write-back), planning (host CP-SAT), compile (first
call of each jitted function, which includes that call's own run; repeats reuse
the engine, so only the first compiles and its compile time is the one reported)
and rest (transfers, records, pool start), and for mjx the physics steps per episode.
Timings of other devices: run the same command there (``--sizes 1024,4096,16384``).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks import common

SPLIT = ("stepping_s", "planning_s", "transfer_s", "compile_s", "rest_s")

DEFAULT_SIZES = (64, 256, 1024)
SCHEMA = "hrcsim-bench-mjx-vs-event/1"


def run_once(cfg, cells, per_cell) -> dict:
    from hrcsim.run import simulate

    with common.instrumented():
        r = simulate.simulate(cfg, cells, per_cell)
    t, df = r.timing, r.episodes
    out = {k: float(getattr(t, k)) for k in SPLIT}
    out.update(wall_s=float(t.total_s), rounds=int(t.rounds), decisions=int(t.decisions), n_episodes=len(df),
               physics_steps_per_episode=float(df.n_physics_steps.mean()),
               solved=int(r.pool["solved"]), cache_hits=int(r.pool["cache_hits"]),
               statuses={str(k): int(v) for k, v in df.status.value_counts().items()},
               means={c: float(df[c].mean()) for c in ("makespan", "n_human_errors", "n_assigned_to_human",
                                                       "human_red_wait_s", "human_idle_s", "min_clearance_m")})
    return out


def measure(cfg, kind: str, n: int, repeats: int) -> dict:
    cells, per_cell = common.population(cfg, kind, n)
    runs = [run_once(cfg, cells, per_cell) for _ in range(repeats)]
    med = lambda k: float(np.median([r[k] for r in runs]))  # noqa: E731
    n_ep = runs[0]["n_episodes"]
    res = {"n_requested": n, "n_episodes": n_ep, "repeats": repeats, "wall_s": med("wall_s"),
           "episodes_per_s": float(np.median([n_ep / r["wall_s"] for r in runs])),
           "episodes_per_s_excl_compile": float(np.median([n_ep / (r["wall_s"] - r["compile_s"]) for r in runs])),
           "rounds": int(med("rounds")), "decisions": int(med("decisions")),
           "physics_steps_per_episode": med("physics_steps_per_episode"), "per_repeat": runs}
    res.update({k: med(k) for k in SPLIT})
    # Repeats reuse the engine: only the first compiles, so report its compile time.
    res["compile_s"] = runs[0]["compile_s"]
    return res


def table(rows: list[dict]) -> str:
    head = (f"{'N':>6s} {'dynamics':>8s} {'wall s':>7s} {'ep/s':>7s} {'ep/s*':>7s} {'step s':>7s} {'plan s':>7s} "
            f"{'comp s':>7s} {'rest s':>7s} {'steps/ep':>8s}")
    lines = [head, "-" * len(head)]
    for r in rows:
        rest = r["rest_s"] + r["transfer_s"]
        lines.append(
            f"{r['n_episodes']:>6d} {r['dynamics']:>8s} {r['wall_s']:7.1f} {r['episodes_per_s']:7.1f} "
            f"{r['episodes_per_s_excl_compile']:7.1f} {r['stepping_s']:7.1f} {r['planning_s']:7.1f} "
            f"{r['compile_s']:7.1f} {rest:7.1f} {r.get('physics_steps_per_episode', 0):8.0f}")
    lines.append("ep/s* excludes compile; rest includes host transfers; steps/ep: mjx control periods stepped")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default=",".join(map(str, DEFAULT_SIZES)))
    ap.add_argument("--population", choices=("cell", "study"), default="cell")
    ap.add_argument("--dynamics", default="event,mjx", help="comma-separated backends, run in this order")
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="Hydra override (repeatable)")
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args(argv)
    sizes = [int(x) for x in a.sizes.split(",")]
    backends = a.dynamics.split(",")
    out = a.out or common.RESULTS / f"mjx_vs_event_{a.population}.json"
    doc = {"schema": SCHEMA, "created": common.now(), "argv": sys.argv[1:] if argv is None else list(argv),
           "machine": common.machine(), "git": common.git_state(), "population": a.population,
           "overrides": a.set, "results": []}
    print(f"benchmarks.mjx_vs_event: sizes={sizes} population={a.population} cpus={os.cpu_count()} "
          f"load={os.getloadavg()[0]:.1f}", flush=True)
    t0 = time.perf_counter()
    for n in sizes:
        for dyn in backends:
            cfg = common.compose(f"dynamics={dyn}", f"batch_size={n}", *a.set)
            res = measure(cfg, a.population, n, a.repeats)
            res["dynamics"] = dyn
            doc["results"].append(res)
            print(f"  N={n} {dyn}: {res['episodes_per_s']:.1f} episodes/s, stepping {res['stepping_s']:.1f} s, "
                  f"planning {res['planning_s']:.1f} s, compile {res['compile_s']:.1f} s", flush=True)
            common.write_json(out, doc)
    doc["total_wall_s"] = time.perf_counter() - t0
    doc["machine"]["load_avg_end"] = list(os.getloadavg())
    common.write_json(out, doc)
    print(table(doc["results"]))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
