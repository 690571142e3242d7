"""dynamics=mjx: both agents stepped in MJX inside the jitted round loop (real MJX, no mocks)."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import compose_cfg
from hrcsim.run import population, simulate
from hrcsim.model import scenario, task
from hrcsim import validate
from hrcsim.dynamics import mjx_trip

PLACING = (task.H_DO, task.H_DO_ASSIGNED, task.H_RETURN)
SPEEDS = (0.7, 1.2, 1.6)
MIN_CLEARANCE_M = 1.2  # the layout keeps every human path this far from every robot path (tests/test_room.py)


def _cells():
    # A leading, error-prone human (many corrections and waits at the red light) at three speeds.
    return [
        population.Cell(p_follow=0.3, p_error=0.4, planner="adaptive", adaptive=True, fixed_p_f=1.0, fixed_p_e=0.0,
                        speed=v)
        for v in SPEEDS
    ]


def _run(*overrides, n=3):
    cfg = compose_cfg("dynamics=mjx", "solver.processes=1", "seed=11", *overrides)
    return cfg, simulate.simulate(cfg, _cells(), n)


@pytest.fixture(scope="module")
def batch():
    return _run()


@pytest.mark.slow
def test_episodes_end_done_with_physical_measures(batch):
    cfg, r = batch
    df = r.episodes
    assert len(df) == 3 * len(SPEEDS)
    assert (df.status == "done").all() and (df.dynamics == "mjx").all()
    assert (df.n_correct_spots == task.N_SPOTS).all()
    assert (df.n_physics_steps > 0).all()
    assert np.isfinite(df[["min_clearance_m", "human_max_speed_mps", "robot_max_speed_mps"]].to_numpy()).all()
    # Timers are whole control periods: every logged time is on the grid.
    grid = r.actions[["t_start", "t_end"]].to_numpy() / cfg.dynamics.control_period_s
    assert np.allclose(grid, np.round(grid), atol=2e-3)


def test_speed_never_exceeds_the_cap_in_any_step(batch):
    cfg, r = batch
    df = r.episodes
    cap = np.minimum(df.speed.to_numpy(), 2.5)
    assert (df.human_max_speed_mps <= cap * (1 + 1e-5)).all()
    assert (df.robot_max_speed_mps <= cfg.dynamics.robot_speed_mps * (1 + 1e-5)).all()
    # ... and is reached: the agents walk at their caps between stand points.
    assert (df.human_max_speed_mps > 0.95 * cap).all()
    assert (df.robot_max_speed_mps > 0.95 * cfg.dynamics.robot_speed_mps).all()


def test_agents_walk_the_whole_way_to_each_stand_point(batch):
    """Travel measured step by step matches the round trips of the actions (arrival within 5 cm)."""
    cfg, r = batch
    scen = scenario.build(cfg.scenario, cfg.robot)
    tol = 4 * mjx_trip.ARRIVE_TOL_M  # per round trip: two legs, each may start and end 5 cm off
    for row, a in r.actions.groupby("row"):
        ep = r.episodes.iloc[row]
        h = a[(a.agent == 0) & a.act.isin(PLACING)]
        want = scen.human_trip_m[h.color.to_numpy()].sum()
        assert abs(ep.human_travel_m - want) <= tol * len(h), row
        rb = a[(a.agent == 1) & a.act.isin([task.R_DO, task.R_DO_ASSIGNED, task.R_RETURN])]
        far = scen.robot_far[scen.colors[rb.spot.to_numpy()]] & (rb.act != task.R_RETURN).to_numpy()
        want_r = np.where(far, scen.robot_trip_m.max(), scen.robot_trip_m.min()).sum()
        assert abs(ep.robot_travel_m - want_r) <= tol * len(rb), row


def test_red_light_rule_holds_in_every_step(batch):
    cfg, r = batch
    df = r.episodes
    # At every human place/remove the busy robot was outside its SA zone (checked in the loop).
    assert (df.red_light_margin_m >= cfg.dynamics.red_light_zone_m).all()
    assert (df.human_red_wait_s > 0).any()  # the rule was active: humans did wait
    for _, a in r.actions.groupby("row"):
        robot = a[(a.agent == 1) & a.act.isin([task.R_DO, task.R_DO_ASSIGNED, task.R_RETURN])]
        assert robot.sa_start.notna().all() and robot.pass_start.notna().all()
        human_sa = a[(a.agent == 0) & a.act.isin(PLACING)].t_end.to_numpy()
        for cols in (("sa_start", "sa_end"), ("pass_start", "pass_end")):
            for s0, s1 in robot[list(cols)].to_numpy():
                assert s0 < s1
                assert not ((human_sa > s0 + 1e-4) & (human_sa < s1 - 1e-4)).any()
        # The two stays are the start and the end of each robot action.
        assert np.allclose(np.minimum(robot.sa_start, robot.pass_start), robot.t_start)
        assert np.allclose(np.maximum(robot.sa_end, robot.pass_end), robot.t_end)


def test_clearance_never_below_the_minimum(batch):
    _, r = batch
    assert (r.episodes.min_clearance_m >= MIN_CLEARANCE_M - 1e-6).all()


def test_robot_keeps_its_nominal_action_times(batch):
    """Placements take exactly their nominal times; returns within a few control periods."""
    cfg, r = batch
    scen = scenario.build(cfg.scenario, cfg.robot)
    a = r.actions
    rb = a[(a.agent == 1) & a.act.isin([task.R_DO, task.R_DO_ASSIGNED])]
    want = scen.robot_exec_s[scen.colors[rb.spot.to_numpy()]]
    assert np.abs((rb.t_end - rb.t_start).to_numpy() - want).max() <= 1e-3 * want.max()
    # ... with most of the SA dwell left for placing.
    assert ((rb.sa_end - rb.sa_start) >= cfg.robot.sa_dwell_s).all()
    ret = a[(a.agent == 1) & (a.act == task.R_RETURN)]
    want = scen.robot_return_exec_s[ret.spot.to_numpy()]
    assert len(ret) > 0
    assert np.abs((ret.t_end - ret.t_start).to_numpy() - want).max() <= 10 * cfg.dynamics.control_period_s


def test_same_seed_gives_identical_episodes(batch):
    _, a = batch
    _, b = _run()
    cols = [c for c in a.episodes.columns if c != "cache_hits"]
    assert a.episodes[cols].equals(b.episodes[cols])
    assert a.actions.equals(b.actions)


@pytest.mark.parametrize(
    "key,value",
    [("control_period_s", 0.0), ("control_period_s", 0.5), ("robot_speed_mps", 2.0), ("red_light_zone_m", -1.0)],
)
def test_bad_dynamics_values_are_rejected(key, value):
    cfg = compose_cfg("dynamics=mjx", f"dynamics.{key}={value}")
    with pytest.raises(validate.ConfigError, match=f"dynamics.{key}={value}"):
        validate.check(cfg)


@pytest.mark.slow
def test_mjx_and_event_agree_on_errors_and_assignments():
    """Small-N sanity check of docs/mjx.md: same decisions, physical durations."""
    n = 24
    out = {}
    for dyn in ("event", "mjx"):
        cfg = compose_cfg(f"dynamics={dyn}", "solver.processes=1", "seed=2", "human.p_follow=0.6", "human.p_error=0.4")
        out[dyn] = simulate.simulate(cfg, [population.cell_from_config(cfg.human, cfg.planner)], n).episodes
        assert (out[dyn].status == "done").all()
    for col in ("n_human_errors", "n_assigned_to_human"):
        e, m = out["event"][col], out["mjx"][col]
        se = np.sqrt(e.var() / n + m.var() / n)
        assert abs(e.mean() - m.mean()) <= 3 * se + 0.5, col
    # mjx is slower by the physical transients and the longer red light, by well under a third.
    ratio = out["mjx"].makespan.mean() / out["event"].makespan.mean()
    assert 0.95 < ratio < 1.3


@pytest.mark.slow
def test_results_do_not_depend_on_burst_length(batch):
    """The physics bursts change how the batch is scheduled, never what an episode does."""
    _, a = batch
    _, b = _run("dynamics.steps_per_iteration=1")
    cols = [c for c in a.episodes.columns if c != "cache_hits"]
    assert a.episodes[cols].equals(b.episodes[cols])
    assert a.actions.equals(b.actions)


def _zone_entries(a):
    """Times the busy robot entered its SA zone: a placement's approach, a return's way back."""
    rb = a[a.agent == 1]
    return np.concatenate([rb.sa_start[rb.sa_start > rb.t_start + 1e-4].to_numpy(),
                           rb.pass_start[rb.pass_start > rb.t_start + 1e-4].to_numpy()])


@pytest.mark.slow
def test_a_human_reaching_sa_in_the_period_the_robot_enters_goes_first_if_it_crossed_first():
    # 24 humans of a cell whose plans pack the human's SA visits against the robot's (docs/mjx.md).
    cfg = compose_cfg("dynamics=mjx", "solver.processes=1", "human.p_follow=0.6", "human.p_error=0.4",
                      "planner=adaptive")
    r = simulate.simulate(cfg, [population.cell_from_config(cfg.human, cfg.planner)], 24)
    ties = 0
    for _, a in r.actions.groupby("row"):
        human_sa = a[(a.agent == 0) & a.act.isin(PLACING)].t_end.to_numpy()
        ties += int((np.abs(human_sa[:, None] - _zone_entries(a)[None, :]) < 1e-4).sum())
    # Some human placed in the very period the robot entered its zone (before the rule, a
    # same-period tie always went to the robot) ...
    assert ties > 0
    # ... and at that instant, interpolated inside the period, the robot was still outside.
    assert (r.episodes.red_light_margin_m >= cfg.dynamics.red_light_zone_m).all()
