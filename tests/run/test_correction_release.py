"""scenario.release_correction_on_start: the 2022 code's correction, finished when selected (the 2022 acting rule, robot.py:294-417).

With the option on, a spot whose wrong block the robot takes away (R3) is free for the
human from the return's start; a block the human puts there meanwhile stands, and the
robot brings back the wrong block it went for. The episodes are replayed from their
action logs: every block is on the table, on a spot or in an agent's hands at all times.
"""

from __future__ import annotations

import numpy as np
import pytest

from conftest import compose_cfg
from hrcsim.model import scenario as scenario_mod
from hrcsim.model import task
from hrcsim.run import population, simulate

PLACE_H = (task.H_DO, task.H_DO_ASSIGNED)
PLACE_R = (task.R_DO, task.R_DO_ASSIGNED)


def _run(on: bool, n=24):
    cfg = compose_cfg("scenario=sim2022", "human.p_follow=0.3", "human.p_error=0.8", "solver.processes=1",
                      f"scenario.release_correction_on_start={str(on).lower()}")
    cells = [population.cell_from_config(cfg.human, cfg.planner)]
    return cfg, simulate.simulate(cfg, cells, n)


def _replay(g, release_at_start: bool, stock0: int):
    """Replay one episode's log in time order, checking conservation after every step.

    Returns (final spot blocks, overlaps): overlaps are (R3 row, human row) pairs where the human
    started a placement on the spot while the robot was returning its wrong block, and the block
    on that spot right after the return ended."""
    g = g.reset_index(drop=True)
    # (time, order, kind, row index). At one instant: ends, then the robot's start (its plan comes
    # first: the engine's round stops for it), then the human's.
    events = []
    for i, r in g.iterrows():
        phys_place = (r.agent == 0 and r.act in PLACE_H) or (r.agent == 1 and r.act in PLACE_R)
        if phys_place:
            events += [(r.t_start, 1 + (r.agent == 0), "take", i), (r.t_end, 0, "put", i)]
        elif r.agent == 1 and r.act == task.R_RETURN:
            events += [(r.t_start, 1, "lift", i), (r.t_end, 0, "back", i)]
        assert not (r.agent == 0 and r.act == task.H_RETURN)  # The 2022 human never removes a block
    events.sort(key=lambda e: (e[0], e[1], e[3]))
    stock = np.full(task.N_COLORS, stock0)
    block = np.full(task.N_SPOTS, -1)
    hands: dict[int, int] = {}  # row -> color in flight
    after_return = {}
    for t, _, kind, i in events:
        r = g.loc[i]
        s, c = int(r.spot), int(r.color)
        if kind == "take":
            stock[c] -= 1
            hands[i] = c
        elif kind == "put":
            assert block[s] < 0, (t, s, block[s])  # a placement goes on an empty spot
            block[s] = hands.pop(i)
        elif kind == "lift":
            if release_at_start:
                assert block[s] == c, (t, s, block[s], c)  # the robot's R3 row carries the old wrong color
                block[s] = -1
                hands[i] = c
        else:  # "back": the block goes onto the table
            if release_at_start:
                stock[hands.pop(i)] += 1
            else:  # the block stayed on the spot until now
                assert block[s] == c, (t, s, block[s], c)
                block[s] = -1
                stock[c] += 1
            after_return[i] = block[s]
        assert (stock >= 0).all()
        on_spots = np.bincount(block[block >= 0], minlength=task.N_COLORS)
        carried = np.bincount(np.array(list(hands.values()), int), minlength=task.N_COLORS)
        assert (stock + on_spots + carried == stock0).all(), (t, kind)
    overlaps = []
    r3 = g[(g.agent == 1) & (g.act == task.R_RETURN)]
    hp = g[(g.agent == 0) & g.act.isin(PLACE_H)]
    for i, r in r3.iterrows():
        during = hp[(hp.spot == r.spot) & (hp.t_start >= r.t_start) & (hp.t_start < r.t_end)]
        overlaps += [(r, h, after_return[i]) for _, h in during.iterrows()]
    return block, overlaps, stock


@pytest.mark.parametrize("on", [False, True])
@pytest.mark.slow
def test_correction_release_keeps_the_log_consistent(on):
    cfg, r = _run(on)
    df, a = r.episodes, r.actions
    assert set(df.status) == {"done"}
    assert (df.n_correct_spots == task.N_SPOTS).all()
    colors = np.asarray(scenario_mod.build(cfg.scenario, cfg.robot, float(cfg.planner.assumed_human_speed)).colors)
    stock0 = cfg.scenario.human_stock
    taken, placed_during = 0, 0
    for row, g in a.groupby("row"):
        block, overlaps, stock = _replay(g, on, stock0)
        assert (block == colors).all(), row  # every spot ends with its right block
        ep = df.iloc[row]
        for c, name in enumerate(task.COLORS):  # the engine's stock agrees with the replay
            assert ep[f"stock_human_{name}"] == stock[c], (row, name)
        for r3, h, after in overlaps:
            taken += 1
            if h.t_end < r3.t_end:
                # The human's block, put there while the robot was on its way back, stands.
                placed_during += 1
                assert after == h.color, (row, r3.spot)
    if on:
        assert taken > 0 and placed_during > 0
    else:
        assert taken == 0  # the spot stays the robot's until its return ends
