"""Do two runs of the same cells agree? Per cell and metric: 95% CIs of the mean and a Welch z.

    python -m benchmarks.xcheck A/episodes.parquet B/episodes.parquet [--out FILE.json]

Used for the mjx/event cross-check of the study cells (SPEC §8): both runs
must hold the same cells (planner, P_follow, P_error). Prints, per metric,
in how many cells the two 95% CIs overlap and |z| < 1.96, and the mean and
range of the difference B - A.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pandas as pd

CELL = ["planner", "p_follow", "p_error"]
METRICS = ("n_human_errors", "n_assigned_to_human", "makespan", "human_red_wait_s", "human_idle_s",
           "human_travel_m", "robot_idle_s")
Z95 = 1.959964


def compare(a: pd.DataFrame, b: pd.DataFrame, metrics=METRICS) -> dict:
    out = {}
    for m in metrics:
        ga, gb = a.groupby(CELL)[m], b.groupby(CELL)[m]
        ma, mb = ga.mean(), gb.mean()
        sa, sb = ga.std() / np.sqrt(ga.count()), gb.std() / np.sqrt(gb.count())
        if not ma.index.equals(mb.index):
            raise SystemExit(f"the two runs hold different cells: {sorted(set(ma.index) ^ set(mb.index))}")
        overlap = (ma - Z95 * sa <= mb + Z95 * sb) & (mb - Z95 * sb <= ma + Z95 * sa)
        z = (mb - ma) / np.sqrt(sa**2 + sb**2)
        d = mb - ma
        out[m] = {"cells": len(ma), "ci_overlap": int(overlap.sum()), "z_below_1.96": int((z.abs() < Z95).sum()),
                  "mean_diff": float(d.mean()), "min_diff": float(d.min()), "max_diff": float(d.max()),
                  "mean_a": float(ma.mean()), "mean_b": float(mb.mean())}
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("a", type=Path)
    ap.add_argument("b", type=Path)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    res = compare(pd.read_parquet(args.a), pd.read_parquet(args.b))
    print(f"{'metric':<22}{'CI overlap':>12}{'|z|<1.96':>10}{'mean A':>10}{'mean B':>10}{'B-A mean':>10}{'B-A range':>22}")
    for m, r in res.items():
        print(f"{m:<22}{r['ci_overlap']:>7}/{r['cells']:<4}{r['z_below_1.96']:>6}/{r['cells']:<3}{r['mean_a']:>10.2f}"
              f"{r['mean_b']:>10.2f}{r['mean_diff']:>10.2f}   [{r['min_diff']:8.2f}, {r['max_diff']:8.2f}]")
    if args.out:
        args.out.write_text(json.dumps({"a": str(args.a), "b": str(args.b), "metrics": res}, indent=1))


if __name__ == "__main__":
    main()
