"""Where does mjx's extra red-light wait come from? One cell, event vs mjx at several periods or zones.

    python -m benchmarks.red_light_wait [--n 400] [--periods 0.1,0.05,0.025] [--zones 1.0,0.35]
                                        [--cell 0.6,0.4,adaptive] [--set KEY=VALUE ...]
                                        [--out benchmarks/results/NAME.json]

The mjx backend checks the light, counts its timers and crosses the robot's
zone on a grid of ``dynamics.control_period_s``; the event backend times the
same room in closed form (``dynamics.kinematics=room``). If the extra wait of
mjx is a grid effect it shrinks with the period. Same humans (seed) in every
run. ``--zones`` adds mjx runs at the default period with other red-light zone
radii (a zone near 0 leaves only the SA dwell). Reported per run, with 95 % CI
half-widths: the human's red-light wait per episode, the same per block the
robot placed (the wait a robot action causes), makespan, assigned-to-human and
errors, and the human SA visits that ended less than
0.1 s before the light went on (near-ties the grid may turn into waits).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

METRICS = ("human_red_wait_s", "wait_per_robot_block_s", "makespan", "n_assigned_to_human", "n_human_errors")


NEAR_TIE_S = 0.1  # a human SA visit that ends this close before the light goes on is a near-tie


def near_ties(actions, within: float = NEAR_TIE_S) -> int:
    """Human SA visits (H1, H4, H3: they end at SA) that end less than ``within`` before a light-on.

    The light goes on at each robot zone entry (``sa_start`` of a placement,
    ``pass_start`` of a return); such a visit got in just ahead of the robot.
    """
    from hrcsim.run import engine
    from hrcsim.model import task

    n = 0
    for _, g in actions.groupby("row"):
        on = np.sort(np.concatenate([g.sa_start.dropna().to_numpy(), g.pass_start.dropna().to_numpy()]))
        human = g[(g.agent == engine.AGENT_HUMAN) & task.human_walks(g.act)].t_end.to_numpy()
        nxt = np.searchsorted(on, human, side="left")
        gap = np.where(nxt < len(on), on[np.minimum(nxt, len(on) - 1)] - human, np.inf)
        n += int(((gap >= 0) & (gap < within)).sum())
    return n


def _summary(ep) -> dict:
    robot_blocks = ep[[c for c in ep.columns if c.startswith("n_robot_") and c.split("_")[-1] in
                       ("green", "orange", "pink", "blue")]].sum(axis=1)
    ep = ep.assign(wait_per_robot_block_s=ep.human_red_wait_s / robot_blocks.clip(lower=1))
    n = len(ep)
    return {m: {"mean": float(ep[m].mean()), "ci95": float(1.96 * ep[m].std() / np.sqrt(n))} for m in METRICS} | {
        "n": n, "statuses": {str(k): int(v) for k, v in ep.status.value_counts().items()}}


def main(argv=None) -> dict:
    from benchmarks import common
    from hrcsim.run import population, simulate

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=400)
    ap.add_argument("--periods", default="0.1,0.05,0.025", help="mjx control periods (s), comma-separated")
    ap.add_argument("--zones", default="", help="mjx red-light zone radii (m) at the default period")
    ap.add_argument("--cell", default="0.6,0.4,adaptive", help="P_follow,P_error,planner")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    pf, pe, planner = args.cell.split(",")
    base = [f"human.p_follow={pf}", f"human.p_error={pe}", f"planner={planner}", f"n_humans={args.n}",
            f"batch_size={args.n}", *args.set]
    runs = [("event room", ["dynamics=event"])]
    runs += [(f"mjx {p} s", ["dynamics=mjx", f"dynamics.control_period_s={p}"]) for p in args.periods.split(",") if p]
    runs += [(f"mjx zone {z} m", ["dynamics=mjx", f"dynamics.red_light_zone_m={z}"]) for z in args.zones.split(",") if z]
    doc = {"created": common.now(), "argv": sys.argv[1:] if argv is None else list(argv), "machine": common.machine(),
           "git": common.git_state(), "cell": args.cell, "runs": {}}
    for name, ov in runs:
        cfg = common.compose(*base, *ov)
        with common.instrumented():
            r = simulate.simulate(cfg, [population.cell_from_config(cfg.human, cfg.planner)], args.n)
        s = _summary(r.episodes) | {"wall_s": float(r.timing.total_s), "near_ties": near_ties(r.actions)}
        doc["runs"][name] = s
        print(f"{name:>15}: " + ", ".join(f"{m} {s[m]['mean']:.2f} ± {s[m]['ci95']:.2f}" for m in METRICS)
              + f", near-ties {s['near_ties']}  ({s['statuses']}, {s['wall_s']:.0f} s)", flush=True)
    if args.out:
        common.write_json(args.out, doc)
        print(f"wrote {args.out}")
    return doc


if __name__ == "__main__":
    main()
