"""dynamics=mjx in the 2022 simulation world (scenario=sim2022, the 2022 geometry (visualhci.py:247-319, main.py:44-45)): scene, travel, table exclusion.

Real MJX, no mocks. The scene is ``hrcsim/assets/sim2022.xml``: home is each
agent's table T, the places are the four workspaces W1..W4 (spot i at
workspace i // 5), 1 px = ``scenario.sim2022.m_per_px`` m.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from conftest import compose_cfg
from hrcsim import config, dynamics
from hrcsim.run import population, simulate
from hrcsim.model import scenario, task
from hrcsim.dynamics import mjx_trip
from hrcsim.dynamics import room as room_lib

GEOM = config.Sim2022Geometry()
WALKS_H = (task.H_DO, task.H_DO_ASSIGNED, task.H_RETURN)
WALKS_R = (task.R_DO, task.R_DO_ASSIGNED, task.R_RETURN)
WS = np.arange(task.N_SPOTS) // task.SPOTS_PER_WORKSPACE
DIST_TOL_M = 1e-3  # the scene's stand points reproduce the pixel geometry to 1 mm
LEG_TOL_M = 4 * mjx_trip.ARRIVE_TOL_M  # per round trip: two legs, each may start and end 5 cm off


def _d_px(ws_px, table_px):
    return np.linalg.norm(np.asarray(ws_px, float) - np.asarray(table_px, float), axis=1)


D_H_PX = _d_px(GEOM.human_ws_px, GEOM.human_table_px)  # (4,) T -> W per workspace, pixels
D_R_PX = _d_px(GEOM.robot_ws_px, GEOM.robot_table_px)
HUMAN_ROUND_TRIP_M = 2 * D_H_PX * GEOM.m_per_px
ROBOT_ROUND_TRIP_M = 2 * D_R_PX * GEOM.m_per_px
ROBOT_NOMINAL_S = 2 * D_R_PX / GEOM.robot_px_per_s + GEOM.robot_extra_s
HUMAN_NOMINAL_S = 2 * D_H_PX / GEOM.human_px_per_s
ROBOT_SPEED_MPS = GEOM.robot_px_per_s * GEOM.m_per_px  # 0.9
ZONE_M = GEOM.table_zone_px * GEOM.m_per_px  # 0.54


# ------------------------------------------------------------------ the scene
@pytest.fixture(scope="module")
def room():
    return room_lib.load_world("sim2022")


def test_scene_reproduces_the_pixel_geometry(room):
    assert room.home == "T" and room.places == room_lib.SIM2022_PLACES
    for agent, table, points, trips in (
        (room_lib.HUMAN, GEOM.human_table_px, GEOM.human_ws_px, HUMAN_ROUND_TRIP_M),
        (room_lib.ROBOT, GEOM.robot_table_px, GEOM.robot_ws_px, ROBOT_ROUND_TRIP_M),
    ):
        # x = px m, y = (900 - py) m: the canvas seen from above.
        to_m = lambda p: np.array([p[0], 900.0 - p[1]]) * GEOM.m_per_px  # noqa: E731
        assert np.allclose(room.home_stand(agent), to_m(table), atol=DIST_TOL_M)
        for w, place in enumerate(room.places[agent]):
            assert np.allclose(room.stand(agent, place), to_m(points[w]), atol=DIST_TOL_M)
            assert abs(room.round_trip_m(agent, place) - trips[w]) < DIST_TOL_M
    # Both agents start at home; the servos are stiff (the 2022 agents have no acceleration phase).
    assert np.allclose(room.home_qpos[room.qpos_adr[room_lib.HUMAN]], room.home_stand(room_lib.HUMAN))
    assert np.allclose(room.home_qpos[room.qpos_adr[room_lib.ROBOT]], room.home_stand(room_lib.ROBOT))
    assert np.allclose(room.tau, [0.05, 0.05])
    assert room.ctrl_max[room_lib.ROBOT] >= ROBOT_SPEED_MPS and room.ctrl_max[room_lib.HUMAN] >= 1.2
    # Every spot lies on its workspace's table top.
    for i in range(task.N_SPOTS):
        g = room.model.geom(f"W{WS[i] + 1}")
        assert np.all(np.abs(room.spots[i, :2] - g.pos[:2]) < g.size[:2]), i
    m = room.model
    assert m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    assert not m.geom_contype.any() and not m.geom_conaffinity.any()
    assert room.sim_model.nbody == 3


def test_kitting_scene_is_unchanged():
    r = room_lib.load()
    assert r.home == room_lib.SA and r.places == room_lib.PLACES
    assert room_lib.load_world("kitting").places == room_lib.PLACES
    with pytest.raises(ValueError, match="scenario.name='moon'"):
        room_lib.load_world("moon")


@pytest.mark.slow
def test_round_trips_take_distance_over_speed(room):
    sim = mjx_trip.TripSim(room)
    home = sim.home()
    f = jax.jit(jax.vmap(sim.round_trip, in_axes=(None, 0, 0, 0)))
    agents = jnp.asarray([0] * 4 + [1] * 4, jnp.int32)
    places = jnp.asarray(list(range(4)) * 2, jnp.int32)
    speeds = jnp.asarray([1.2] * 4 + [ROBOT_SPEED_MPS] * 4, jnp.float32)
    out = jax.device_get(f(home, agents, places, speeds))
    nominal = np.concatenate([HUMAN_ROUND_TRIP_M / 1.2, ROBOT_ROUND_TRIP_M / ROBOT_SPEED_MPS])
    assert out.arrived.all()
    # Within a control period of distance / speed (the room's softer servos add 0.5-0.6 s).
    assert np.all(np.abs(out.duration_s - nominal) < room.timestep), out.duration_s - nominal
    assert np.all(out.max_speed <= np.asarray(speeds) * (1 + 1e-5))


def test_scene_and_scenario_geometry_must_agree():
    cfg = compose_cfg("scenario=sim2022", "dynamics=mjx", "scenario.sim2022.m_per_px=0.007")
    scen = scenario.build(cfg.scenario, cfg.robot)
    with pytest.raises(ValueError, match="round trip to W1"):
        dynamics.make(cfg.dynamics, scen, cfg.human, cfg.robot)


# ------------------------------------------------------------------ episodes
def _cfg(*overrides):
    return compose_cfg("scenario=sim2022", "dynamics=mjx", "solver.processes=1", "seed=3", *overrides)


@pytest.fixture(scope="module")
def batch():
    cells = []
    for pf, pe in ((0.3, 0.4), (0.9, 0.1)):
        c = _cfg(f"human.p_follow={pf}", f"human.p_error={pe}")
        cells.append(population.cell_from_config(c.human, c.planner))
    cfg = _cfg()
    return cfg, simulate.simulate(cfg, cells, 3)


@pytest.mark.slow
def test_episodes_end_done(batch):
    cfg, r = batch
    df = r.episodes
    assert len(df) == 6
    assert (df.status == "done").all() and (df.dynamics == "mjx").all()
    assert (df.n_correct_spots == task.N_SPOTS).all()
    assert (df.n_physics_steps > 0).all()
    grid = r.actions[["t_start", "t_end"]].to_numpy() / cfg.dynamics.control_period_s
    assert np.allclose(grid, np.round(grid), atol=2e-3)
    # The world's robot speed (150 px/s), not dynamics.robot_speed_mps (the kitting robot's).
    assert np.allclose(df.robot_max_speed_mps, ROBOT_SPEED_MPS, rtol=1e-4)
    assert (df.human_max_speed_mps <= df.speed * (1 + 1e-5)).all()


def test_travel_per_action_matches_the_pixel_geometry(batch):
    """Each walking action is one round trip T -> W(spot) -> T of 2 d 0.006 m, for both agents."""
    _, r = batch
    for row, a in r.actions.groupby("row"):
        ep = r.episodes.iloc[row]
        h = a[(a.agent == 0) & a.act.isin(WALKS_H)]
        want = HUMAN_ROUND_TRIP_M[WS[h.spot.to_numpy().astype(int)]].sum()
        assert len(h) > 0 and 0 <= want - ep.human_travel_m <= LEG_TOL_M * len(h), row
        rb = a[(a.agent == 1) & a.act.isin(WALKS_R)]
        want = ROBOT_ROUND_TRIP_M[WS[rb.spot.to_numpy().astype(int)]].sum()
        assert len(rb) > 0 and 0 <= want - ep.robot_travel_m <= LEG_TOL_M * len(rb), row


def test_action_times_are_the_nominal_ones(batch):
    """Robot placements take 2 d_r / 150 + 2 s (on the grid), returns up to a few periods less;
    a human walk takes 2 d_h / 200 s plus about a period, plus any wait at its table."""
    cfg, r = batch
    dt = cfg.dynamics.control_period_s
    a = r.actions
    rb = a[(a.agent == 1) & a.act.isin([task.R_DO, task.R_DO_ASSIGNED])]
    want = ROBOT_NOMINAL_S[WS[rb.spot.to_numpy().astype(int)]]
    assert np.abs((rb.t_end - rb.t_start).to_numpy() - want).max() <= dt / 2 + 1e-4
    ret = a[(a.agent == 1) & (a.act == task.R_RETURN)]
    assert len(ret) > 0
    err = (ret.t_end - ret.t_start).to_numpy() - ROBOT_NOMINAL_S[WS[ret.spot.to_numpy().astype(int)]]
    # Each of the two legs ends on entering the 5 cm arrival radius (about 0.06 s early at 0.9 m/s).
    early = max(4 * dt, 2 * 0.05 / 0.9 + dt)
    assert np.all((err >= -early) & (err <= dt / 2 + 1e-4)), err
    h = a[(a.agent == 0) & a.act.isin(WALKS_H)]
    extra = (h.t_end - h.t_start).to_numpy() - HUMAN_NOMINAL_S[WS[h.spot.to_numpy().astype(int)]]
    assert extra.min() >= -2 * dt
    assert np.median(extra) <= 2 * dt
    # An assignment to the robot (H2) takes no time, also while the robot drives.
    h2 = a[(a.agent == 0) & (a.act == task.H_ASSIGN)]
    assert len(h2) > 0 and ((h2.t_end - h2.t_start) <= 1e-4).all()


def test_table_exclusion_holds(batch):
    """Whenever a human walk ends at T_h the busy robot is at least table_zone_px from T_r.

    ``red_light_margin_m`` is, in this world, the smallest distance of the busy
    robot from its own table's stand point T_r at the instants the human
    arrived at its table and its action ended (checked in the loop).
    """
    _, r = batch
    df = r.episodes
    assert (df.red_light_margin_m >= ZONE_M).all()
    for _, a in r.actions.groupby("row"):
        robot = a[(a.agent == 1) & a.act.isin(WALKS_R)]
        ends = a[(a.agent == 0) & a.act.isin(WALKS_H)].t_end.to_numpy()
        # The robot's two stays near T_r in each action: driving off and coming back.
        assert robot.sa_start.notna().all() and robot.pass_start.notna().all()
        assert np.allclose(np.minimum(robot.sa_start, robot.pass_start), robot.t_start)
        assert np.allclose(np.maximum(robot.sa_end, robot.pass_end), robot.t_end)
        for cols in (("sa_start", "sa_end"), ("pass_start", "pass_end")):
            stays = robot[list(cols)].to_numpy()
            length = stays[:, 1] - stays[:, 0]
            # 0.54 m at 0.9 m/s is 0.6 s (the event backend's zone time), on the 0.05 s grid.
            assert np.all((length > 0.5) & (length < 0.8)), length
            for s0, s1 in stays:
                assert not ((ends > s0 + 1e-4) & (ends < s1 - 1e-4)).any()


# ------------------------------------------------------------ mjx vs event
@pytest.mark.slow
def test_mjx_and_event_agree_in_one_sim2022_cell():
    """Errors, assignments and makespan of 50 humans (p_follow 0.3, p_error 0.4) agree within 3 SE."""
    n = 50
    out = {}
    for dyn in ("event", "mjx"):
        cfg = compose_cfg("scenario=sim2022", f"dynamics={dyn}", "solver.processes=1", "seed=5",
                          "human.p_follow=0.3", "human.p_error=0.4")
        out[dyn] = simulate.simulate(cfg, [population.cell_from_config(cfg.human, cfg.planner)], n).episodes
        assert (out[dyn].status == "done").all()
    for col in ("n_human_errors", "n_assigned_to_human", "makespan"):
        e, m = out["event"][col], out["mjx"][col]
        se = np.sqrt(e.var() / n + m.var() / n)
        assert abs(e.mean() - m.mean()) <= 3 * se, (col, e.mean(), m.mean(), se)
    # The exclusion was active in both: some humans waited at their table.
    assert (out["mjx"].human_red_wait_s > 0).any() and (out["event"].human_red_wait_s > 0).any()
    assert (out["mjx"].red_light_margin_m >= ZONE_M).all()
