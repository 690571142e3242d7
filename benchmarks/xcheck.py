"""Do two runs of the same cells agree? Per cell and metric: 95% CIs of the mean and a Welch z.

    python -m benchmarks xcheck A B [--metrics m1,m2] [--out FILE.json]

A and B are each an ``episodes.parquet`` (``hrcsim run`` / ``hrcsim study``),
or a folder: a run's or study's ``out`` (its ``episodes.parquet``), or a
sweep's (``hrcsim sweep``: one ``episodes.parquet`` in each cell folder).
Used for the mjx/event cross-check (docs/mjx.md): the same cells run under
``dynamics=event`` and ``dynamics=mjx`` with the same seed. Cells are
matched by (planner, P_follow, P_error), or by cell folder when both are
sweeps; both runs must hold the same cells. Prints, per metric, in how many
cells the two 95% CIs overlap and |z| < 1.96, and the mean and range of the
difference B - A.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd

CELL = ["planner", "p_follow", "p_error"]
METRICS = ("n_human_errors", "n_assigned_to_human", "makespan", "human_red_wait_s", "human_idle_s",
           "human_travel_m", "robot_idle_s")
Z95 = 1.959964


def load(path: Path) -> tuple[pd.DataFrame, bool]:
    """(episodes, whether they come from a sweep's cell folders, each tagged in column ``cell``)."""
    path = Path(path)
    if not path.is_dir():
        return pd.read_parquet(path), False
    if (path / "episodes.parquet").exists():
        return pd.read_parquet(path / "episodes.parquet"), False
    files = sorted(path.glob("*/episodes.parquet"))
    if not files:
        raise SystemExit(f"{path}: neither an episodes.parquet nor cell folders holding one")
    return pd.concat([pd.read_parquet(f).assign(cell=f.parent.name) for f in files], ignore_index=True), True


def compare(a: pd.DataFrame, b: pd.DataFrame, metrics=METRICS, by=CELL) -> dict:
    out = {}
    for m in metrics:
        if m not in a or m not in b:
            continue
        ga, gb = a.groupby(by)[m], b.groupby(by)[m]
        ma, mb = ga.mean(), gb.mean()
        sa, sb = ga.std() / np.sqrt(ga.count()), gb.std() / np.sqrt(gb.count())
        if not ma.index.equals(mb.index):
            raise SystemExit(f"the two runs hold different cells: {sorted(set(ma.index) ^ set(mb.index))}")
        overlap = (ma - Z95 * sa <= mb + Z95 * sb) & (mb - Z95 * sb <= ma + Z95 * sa)
        d = mb - ma
        se = np.sqrt(sa**2 + sb**2).fillna(0.0)
        z = (d / se.where(se > 0)).where(se > 0, np.where(d == 0, 0.0, np.inf))  # no spread: equal or not
        out[m] = {"cells": len(ma), "ci_overlap": int(overlap.sum()), "z_below_1.96": int((z.abs() < Z95).sum()),
                  "mean_diff": float(d.mean()), "min_diff": float(d.min()), "max_diff": float(d.max()),
                  "mean_a": float(ma.mean()), "mean_b": float(mb.mean())}
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks xcheck", description=__doc__.splitlines()[0])
    ap.add_argument("a", type=Path)
    ap.add_argument("b", type=Path)
    ap.add_argument("--metrics", default=",".join(METRICS), help="comma-separated episode columns")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    (a, sweep_a), (b, sweep_b) = load(args.a), load(args.b)
    by = ["cell"] if sweep_a and sweep_b else CELL
    res = compare(a, b, metrics=tuple(args.metrics.split(",")), by=by)
    print(f"{'metric':<22}{'CI overlap':>12}{'|z|<1.96':>10}{'mean A':>10}{'mean B':>10}{'B-A mean':>10}{'B-A range':>22}")
    for m, r in res.items():
        print(f"{m:<22}{r['ci_overlap']:>7}/{r['cells']:<4}{r['z_below_1.96']:>6}/{r['cells']:<3}{r['mean_a']:>10.2f}"
              f"{r['mean_b']:>10.2f}{r['mean_diff']:>10.2f}   [{r['min_diff']:8.2f}, {r['max_diff']:8.2f}]")
    if args.out:
        args.out.write_text(json.dumps({"a": str(args.a), "b": str(args.b), "cells_by": by, "metrics": res}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
