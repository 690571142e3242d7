"""One study cell, several override sets, run in turn (order alternating per repeat); medians and plan agreement.

    python -m benchmarks.cell_ab --cell 0.6,0.8,adaptive --n 400 --repeats 3 \\
        --variant "solver.schedule_memo=false" --variant "" [--out benchmarks/results/x.json]

A variant is a ``;``-separated list of Hydra overrides ("" is the config as
it is). The first variant is the reference: every other one is reported as
the ratio of its median planning and total wall time to the reference's, and
whether its episode records (all but ``cache_hits``) equal the reference's.
The process-wide plan store is cleared and the worker processes are stopped
before every run, so no run reuses another's solves or schedules; the
compiled engine is shared, as in a sweep.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from benchmarks import common


def main(argv=None) -> dict:
    from hrcsim.planning import pool
    from hrcsim.run import population, simulate

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cell", default="0.6,0.8,adaptive", help="p_follow,p_error,planner")
    ap.add_argument("--n", type=int, default=400)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--variant", action="append", default=[])
    ap.add_argument("--set", action="append", default=["dynamics=event"], metavar="KEY=VALUE")
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    variants = args.variant or ["", "solver.schedule_memo=false"]
    pf, pe, planner = args.cell.split(",")
    base = [f"human.p_follow={pf}", f"human.p_error={pe}", f"planner={planner}", f"n_humans={args.n}",
            f"batch_size={args.n}", *args.set]
    runs = {v: [] for v in variants}
    episodes = {}
    for r in range(args.repeats):
        for v in (variants if r % 2 == 0 else variants[::-1]):
            pool.clear_shared_plans()
            pool.shutdown_executors()
            cfg = common.compose(*base, *[x for x in v.split(";") if x])
            out = simulate.simulate(cfg, [population.cell_from_config(cfg.human, cfg.planner)], args.n)
            t = out.timing
            runs[v].append({"total_s": t.total_s, "planning_s": t.planning_s, "stepping_s": t.stepping_s,
                            "solved": out.pool["solved"], "decisions": t.decisions})
            episodes[v] = out.episodes.drop(columns=["cache_hits"])
            print(f"repeat {r} [{v or 'as configured'}]: total {t.total_s:.1f} s, planning {t.planning_s:.1f} s", flush=True)
    ref = variants[0]
    med = {v: {k: float(np.median([x[k] for x in runs[v]])) for k in ("total_s", "planning_s")} for v in variants}
    summary = {}
    for v in variants:
        summary[v or "as configured"] = {
            **med[v],
            "planning_vs_ref": med[v]["planning_s"] / med[ref]["planning_s"],
            "total_vs_ref": med[v]["total_s"] / med[ref]["total_s"],
            "same_records_as_ref": bool(episodes[v].equals(episodes[ref])),
            "runs": runs[v],
        }
        s = summary[v or "as configured"]
        print(f"{v or 'as configured':>40}: median total {s['total_s']:.1f} s, planning {s['planning_s']:.1f} s "
              f"({s['planning_vs_ref']:.3f} of the reference), same records {s['same_records_as_ref']}")
    result = {"machine": common.machine(), "git": common.git_state(), "cell": args.cell, "n": args.n,
              "repeats": args.repeats, "overrides": base, "variants": summary}
    if args.out:
        common.write_json(args.out, result)
    return result


if __name__ == "__main__":
    main()
