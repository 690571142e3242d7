"""How much of the mjx/event gap comes from the red-light zone? One cell, event vs mjx at two zone radii.

    python -m benchmarks.red_light_zone [--n 200] [--zones 1.0,0.35] [--set KEY=VALUE ...]

Same humans (seed) in every run; prints mean assigned-to-human, errors,
red-light wait and makespan with 95% CI half-widths (docs/mjx.md, cross-check).
"""

from __future__ import annotations

import argparse

import numpy as np

CELL = ("human.p_follow=0.9", "human.p_error=0.1", "planner=adaptive")


def main(argv=None) -> None:
    from benchmarks import common
    from hrcsim import population, simulate

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=200)
    ap.add_argument("--zones", default="1.0,0.35")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args(argv)
    base = [*CELL, f"n_humans={args.n}", f"batch_size={args.n}", *args.set]
    runs = [("event", ["dynamics=event"])]
    runs += [(f"mjx zone {z} m", ["dynamics=mjx", f"dynamics.red_light_zone_m={z}"]) for z in args.zones.split(",")]
    for name, ov in runs:
        cfg = common.compose(*base, *ov)
        ep = simulate.simulate(cfg, [population.cell_from_config(cfg.human, cfg.planner)], args.n).episodes
        ci = {c: 1.96 * ep[c].std() / np.sqrt(len(ep)) for c in ("n_assigned_to_human", "n_human_errors")}
        print(f"{name:>16}: assigned to human {ep.n_assigned_to_human.mean():.2f} ± {ci['n_assigned_to_human']:.2f}, "
              f"errors {ep.n_human_errors.mean():.2f} ± {ci['n_human_errors']:.2f}, "
              f"red-light wait {ep.human_red_wait_s.mean():.1f} s, makespan {ep.makespan.mean():.0f} s", flush=True)


if __name__ == "__main__":
    main()
