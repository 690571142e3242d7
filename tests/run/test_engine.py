"""End-to-end episodes on event dynamics (pinned: the default is mjx): completion, conservation, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import compose_cfg
from hrcsim.run import population, simulate
from hrcsim.model import task

TIMING_COLUMNS = ["cache_hits"]  # which decisions hit the cache depends on the batching
BLOCKS_PER_COLOR = None  # set from the scenario config in each test


def _run(n, *overrides, cells=None):
    cfg = compose_cfg("dynamics=event", "solver.processes=1", *overrides)
    if cells is None:
        cells = [population.cell_from_config(cfg.human, cfg.planner)]
    return cfg, simulate.simulate(cfg, cells, n)


def _check_conservation(cfg, df):
    total = cfg.scenario.human_stock + cfg.scenario.robot_stock
    colors = np.asarray(__import__("hrcsim.model.scenario", fromlist=["x"]).load_patterns()[cfg.scenario.pattern])
    for c, name in enumerate(task.COLORS):
        on_spots = np.where(df.status == "done", (colors == name).sum(), np.nan)
        left = df[f"stock_human_{name}"] + df[f"stock_robot_{name}"]
        done = df.status == "done"
        # Every block is on a table or on a spot: nothing is created or lost.
        assert (left[done] + on_spots[done] == total).all(), name


def test_small_batch_completes_and_conserves_blocks():
    cfg, r = _run(24, "human.p_follow=0.3", "human.p_error=0.4")
    df = r.episodes
    assert len(df) == 24
    assert set(df.status) == {"done"}
    assert (df.n_correct_spots == task.N_SPOTS).all()
    _check_conservation(cfg, df)
    # Each spot is placed correctly exactly once at the end: human + robot correct placements
    # minus blocks later removed (none: a correct block is never removed by the model) = 20.
    placed = sum(df[f"n_{a}_{c}"] for a in ("human", "robot") for c in task.COLORS)
    assert (placed == task.N_SPOTS).all()
    # Every wrong placement was corrected by someone.
    assert (df.n_wrong_placements == df.n_robot_returns + df.n_human_returns).all()
    # Every wrong assignment was rejected.
    assert (df.n_wrong_assignments == df.n_robot_rejects).all()
    assert (df.makespan > 0).all()


@pytest.mark.slow
def test_same_seed_identical_and_batch_size_independent():
    cells = None
    cfg, a = _run(12, "human.p_follow=0.6", "human.p_error=0.4", "seed=3")
    _, b = _run(12, "human.p_follow=0.6", "human.p_error=0.4", "seed=3")
    _, c = _run(12, "human.p_follow=0.6", "human.p_error=0.4", "seed=3", "batch_size=5")
    _, d = _run(12, "human.p_follow=0.6", "human.p_error=0.4", "seed=4")
    cols = [k for k in a.episodes.columns if k not in TIMING_COLUMNS]
    assert a.episodes[cols].equals(b.episodes[cols])
    assert a.episodes[cols].equals(c.episodes[cols])
    assert not a.episodes[cols].equals(d.episodes[cols])
    assert a.trajectories.equals(c.trajectories)


def test_nonadaptive_planner_keeps_its_beliefs():
    _, r = _run(6, "planner=nonadaptive_e035", "human.p_follow=0.3", "human.p_error=0.8")
    tr = r.trajectories
    assert np.allclose(tr.p_f, 1.0) and np.allclose(tr.p_e, 0.35)
    assert set(r.episodes.status) == {"done"}


def test_adaptive_beliefs_move_toward_the_human():
    cells = [
        population.Cell(p_follow=pf, p_error=pe, planner="adaptive", adaptive=True, fixed_p_f=1.0, fixed_p_e=0.0)
        for pf, pe in [(0.9, 0.1), (0.3, 0.8)]
    ]
    _, r = _run(16, cells=cells)
    df = r.episodes
    follower = df[df.p_follow == 0.9]
    leader = df[df.p_follow == 0.3]
    assert follower.final_p_f.mean() > leader.final_p_f.mean()
    assert leader.final_p_e.mean() > follower.final_p_e.mean()


@pytest.mark.slow
def test_thousand_humans_all_done():
    cfg, r = _run(1000, "human.p_follow=0.6", "human.p_error=0.4", "solver.processes=2")
    df = r.episodes
    assert len(df) == 1000
    assert (df.status == "done").all()
    assert (df.n_correct_spots == task.N_SPOTS).all()
    _check_conservation(cfg, df)


def test_worker_process_count_and_rerun_give_bit_identical_parquet(tmp_path):
    from hrcsim.run import results

    files = []
    for k, extra in enumerate([(), (), ("solver.processes=2", "solver.min_batch_for_pool=1")]):
        _, r = _run(10, "human.p_follow=0.3", "human.p_error=0.8", "seed=5", *extra)
        for name, df in (("episodes", r.episodes), ("trajectories", r.trajectories), ("actions", r.actions)):
            files.append((k, name, results.write_parquet(df, tmp_path / f"{k}_{name}.parquet").read_bytes()))
    by = {(k, n): b for k, n, b in files}
    for name in ("episodes", "trajectories", "actions"):
        assert by[(0, name)] == by[(1, name)] == by[(2, name)], name


def test_timeline_respects_the_rules():
    """From the action log: one action at a time per agent; no human placement under the red light."""
    _, r = _run(16, "human.p_follow=0.3", "human.p_error=0.4", "seed=2")
    acts = r.actions
    assert len(acts) > 0
    assert (r.episodes.n_actions_logged <= 256).all()
    placing = {task.H_DO, task.H_DO_ASSIGNED, task.H_RETURN}
    for row, a in acts.groupby("row"):
        for agent in (0, 1):
            phys = a[(a.agent == agent) & (a.t_end > a.t_start)].sort_values("t_start")
            assert (phys.t_start.to_numpy()[1:] >= phys.t_end.to_numpy()[:-1] - 1e-4).all()
        robot = a[(a.agent == 1) & a.sa_start.notna()]
        human_sa = a[(a.agent == 0) & a.act.isin(placing)].t_end.to_numpy()
        # Both of a robot action's stays in its zone (room kinematics: driving off / arriving too).
        assert robot.pass_start.notna().all()
        for s0, s1 in [*zip(robot.sa_start, robot.sa_end), *zip(robot.pass_start, robot.pass_end)]:
            assert not ((human_sa > s0 + 1e-4) & (human_sa < s1 - 1e-4)).any()
        # every spot ends with exactly one correct block
        final = a[(a.act.isin([task.H_DO, task.H_DO_ASSIGNED, task.R_DO, task.R_DO_ASSIGNED]))]
        assert set(final.spot) == set(range(task.N_SPOTS))


def _walk_durations(r, act):
    """Shortest logged duration of the human's ``act`` per block color (the ones that did not wait)."""
    a = r.actions
    h = a[(a.agent == 0) & (a.act == act)]
    return (h.t_end - h.t_start).groupby(h.color).min()


@pytest.mark.parametrize("kin", ["nominal", "room"])
@pytest.mark.slow
def test_event_kinematics_walk_times(kin):
    """nominal: the kitting room's (paper §IV-A) (round trip + d_handle) / v exactly; room: plus the servo transient of two legs."""
    from hrcsim.model import scenario as scenario_mod
    from hrcsim.dynamics import kinematics, room as room_lib

    cfg, r = _run(12, "human.p_follow=0.3", "human.p_error=0.4", "human.speed=0.9", f"dynamics.kinematics={kin}")
    scen = scenario_mod.build(cfg.scenario, cfg.robot)
    v = 0.9
    lag = 2 * float(kinematics.leg_lag(v, float(room_lib.load().tau[room_lib.HUMAN]))) if kin == "room" else 0.0
    got = _walk_durations(r, task.H_DO)
    assert len(got) == task.N_COLORS
    for c, d in got.items():
        want = (scen.human_trip_m[int(c)] + scen.d_handle_m) / v + lag
        assert d == pytest.approx(want, abs=1e-3), (c, d, want)


def test_event_room_light_covers_the_robots_zone_passes():
    """Room kinematics: the logged light is the SA dwell plus the zone crossings at the robot's speed."""
    from hrcsim.dynamics import kinematics, room as room_lib

    cfg, r = _run(12, "human.p_follow=0.3", "human.p_error=0.8", "dynamics.kinematics=room")
    tau = float(room_lib.load().tau[room_lib.ROBOT])
    zone, v = cfg.dynamics.red_light_zone_m, cfg.dynamics.robot_speed_mps
    leave, approach = kinematics.zone_leave_s(zone, v, tau), kinematics.zone_approach_s(zone, v, tau)
    a = r.actions
    rb = a[(a.agent == 1) & a.sa_start.notna()]
    ret = rb.act == task.R_RETURN
    assert ret.any() and (~ret).any()
    sa, ps = rb.sa_end - rb.sa_start, rb.pass_end - rb.pass_start
    assert np.allclose(sa[~ret], cfg.robot.sa_dwell_s + approach, atol=1e-3)  # arriving, then placing
    assert np.allclose(ps[~ret], leave, atol=1e-3)  # driving off at the start
    assert np.allclose(rb.pass_start[~ret], rb.t_start[~ret], atol=1e-4)
    assert np.allclose(sa[ret], cfg.robot.sa_dwell_s + leave, atol=1e-3)  # removing, then driving off
    assert np.allclose(ps[ret], approach, atol=1e-3)  # arriving back at the end
    assert np.allclose(rb.pass_end[ret], rb.t_end[ret], atol=1e-4)
    # A human waiting at the light as a placement ends waits through the next action's drive-off too.
    h = a[(a.agent == 0) & a.act.isin([task.H_DO, task.H_DO_ASSIGNED])]
    drive_off_ends = rb.pass_end[~ret].to_numpy()
    assert np.isin(np.round(h.t_end.to_numpy(), 3), np.round(drive_off_ends, 3)).any()
    assert (r.episodes.human_red_wait_s > 0).any()


# ---------------------------------------------------------------------------
# The paper's 2022 simulation world (the 2022 simulator)


def test_sim2022_world_runs_to_the_end_with_one_shared_table():
    cfg, r = _run(24, "scenario=sim2022", "human.p_follow=0.3", "human.p_error=0.8")
    df = r.episodes
    assert set(df.status) == {"done"}
    assert (df.n_correct_spots == task.N_SPOTS).all()
    stock = cfg.scenario.human_stock
    for name in task.COLORS:
        # One table for both agents: the robot's own stock is never touched.
        assert (df[f"stock_robot_{name}"] == cfg.scenario.robot_stock).all()
        # Every block is on the table or on a spot (5 spots of each color in the fixed pattern).
        assert (df[f"stock_human_{name}"] == stock - 5).all(), name
    # A wrong block on the robot's tray is rejected by the robot or carried off by the human (double error).
    assert (df.n_robot_rejects <= df.n_wrong_assignments).all()
    assert (df.n_robot_rejects < df.n_wrong_assignments).any()


def test_sim2022_robot_plans_first_and_assignments_take_no_time():
    _, r = _run(12, "scenario=sim2022", "human.p_follow=0.3", "human.p_error=0.4")
    a = r.actions
    first = a.sort_values(["row", "t_start"]).groupby("row").head(1)
    assert (first.t_start == 0).all()
    h2 = a[(a.agent == 0) & (a.act == task.H_ASSIGN)]
    assert len(h2) and (h2.t_end == h2.t_start).all()


def test_sim2022_human_never_reaches_its_table_while_the_robot_is_at_its_own():
    _, r = _run(24, "scenario=sim2022", "human.p_follow=0.6", "human.p_error=0.4")
    a = r.actions
    for ep, g in a.groupby("row"):
        rob = g[(g.agent == 1) & g.pass_start.notna()]
        ends = g[(g.agent == 0) & g.act.isin([task.H_DO, task.H_DO_ASSIGNED])].t_end.to_numpy()
        for lo, hi in list(zip(rob.pass_start, rob.pass_end)) + list(zip(rob.sa_start, rob.sa_end)):
            assert not ((ends > lo + 1e-4) & (ends < hi - 1e-4)).any(), (ep, lo, hi)
    assert r.episodes.human_red_wait_s.sum() > 0  # the rule did hold some humans back


def test_a_start_delay_shifts_the_whole_episode():
    """HumanParams.start_s: nobody acts before the human's first decision; with the robot waiting for it
    the episode is the same one, later by the delay."""
    cfg = compose_cfg("dynamics=event", "solver.processes=1", "human.p_follow=0.6", "human.p_error=0.2")
    base = population.cell_from_config(cfg.human, cfg.planner)
    delay = 137.5
    r0 = simulate.simulate(cfg, [base], 6)
    r1 = simulate.simulate(cfg, [population.Cell(**{**base.__dict__, "start_s": delay})], 6)
    e0, e1 = r0.episodes, r1.episodes
    assert (e0.status == "done").all() and (e1.status == "done").all()
    np.testing.assert_allclose(e1.makespan - e0.makespan, delay, atol=0.05)
    for col in ("n_assigned_to_human", "n_assigned_to_robot", "n_human_errors", "n_decisions"):
        assert (e0[col].to_numpy() == e1[col].to_numpy()).all(), col
    assert r1.actions.t_start.min() >= delay and r0.actions.t_start.min() == 0


@pytest.mark.parametrize("first_plan_after", ["action", "own_move"])
@pytest.mark.slow
def test_the_robots_first_plan_waits_through_the_humans_assignments(first_plan_after):
    """robot.first_plan_after=own_move (the study robot's code): a human that opens with assignments to
    the robot gets no plan before its first other decision; with `action` the robot plans at the first."""
    cfg = compose_cfg("dynamics=event", "solver.processes=1", f"robot.first_plan_after={first_plan_after}")
    base = population.cell_from_config(cfg.human, cfg.planner)
    cell = population.Cell(**{**base.__dict__, "p_assign_first": 1.0, "p_assign": 0.9, "p_assign_queued": 0.9})
    r = simulate.simulate(cfg, [cell], 8)
    assert (r.episodes.status == "done").all()
    opened = 0
    for _, g in r.actions.groupby("row"):
        hum, rob = g[g.agent == 0], g[g.agent == 1]
        assert hum.sort_values("t_start").act.iloc[0] == task.H_ASSIGN
        first_plan = rob.t_start.min()
        other = hum[hum.act != task.H_ASSIGN].t_start.min()
        if first_plan_after == "own_move":
            assert first_plan >= other
            opened += int((hum.t_start < first_plan).sum() >= 2)
        else:
            assert first_plan == hum.t_start.min()
    if first_plan_after == "own_move":
        assert opened > 0, "some humans assigned twice or more before the robot's first plan"


def _gaps_before(actions, acts):
    """Per human action of ``acts``: its start less the end of the human's previous action (or the start)."""
    out = []
    for _, g in actions[actions.agent == 0].groupby("row"):
        g = g.sort_values("t_start")
        prev_end = np.concatenate([[0.0], g.t_end.to_numpy()[:-1]])
        out.extend((g.t_start.to_numpy() - prev_end)[g.act.isin(acts).to_numpy()])
    return np.asarray(out)


def test_a_think_time_delays_own_placements_only():
    """HumanParams.think_s: an own placement (H1) starts no sooner than think_s after the human's previous
    action ended; follows and assignments are not held back, and the episodes still complete."""
    cfg = compose_cfg("dynamics=event", "solver.processes=1", "human.p_follow=0.5", "human.p_error=0.2")
    base = population.cell_from_config(cfg.human, cfg.planner)
    think = 40.0
    r0 = simulate.simulate(cfg, [base], 8)
    r1 = simulate.simulate(cfg, [population.Cell(**{**base.__dict__, "think_s": think})], 8)
    assert (r0.episodes.status == "done").all() and (r1.episodes.status == "done").all()
    own0, own1 = _gaps_before(r0.actions, [task.H_DO]), _gaps_before(r1.actions, [task.H_DO])
    assert len(own1) > 0 and (own0 < think).any()  # without it, some own placements come sooner
    assert (own1 >= think - 1e-3).all()
    others = _gaps_before(r1.actions, [task.H_DO_ASSIGNED, task.H_ASSIGN])
    assert (others < think).any()
    # Thinking is no action: it counts as the human's idle time.
    assert r1.episodes.human_idle_s.mean() > r0.episodes.human_idle_s.mean() + think
