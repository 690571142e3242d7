"""The room scene: the kitting room (paper §IV-A) distances, clear paths, names and addresses (no JAX)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from hrcsim.model import task
from hrcsim.dynamics import room as room_lib

DIST_TOL_M = 0.01  # the brief: round trips within 1 cm


@pytest.fixture(scope="module")
def compiled():
    """The scene compiled straight from the XML, forward kinematics at the home keyframe."""
    m = mujoco.MjModel.from_xml_path(str(room_lib.SCENE_PATH))
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key(room_lib.HOME_KEY).id)
    mujoco.mj_forward(m, d)
    return m, d


@pytest.fixture(scope="module")
def room():
    return room_lib.load()


def _site(m, d, name):
    return d.site_xpos[m.site(name).id, :2]


@pytest.mark.parametrize(("agent", "place"), list(room_lib.ROOM_ROUND_TRIP_M))
def test_round_trips_match_spec(compiled, room, agent, place):
    m, d = compiled
    prefix = room_lib.AGENT_PREFIX[agent]
    sa = _site(m, d, f"{prefix}_stand_SA")
    there = _site(m, d, f"{prefix}_stand_{place}")
    want = room_lib.ROOM_ROUND_TRIP_M[(agent, place)]
    # Straight paths: the round trip is twice the stand-to-stand distance.
    assert abs(2 * np.linalg.norm(there - sa) - want) < DIST_TOL_M
    assert abs(room.round_trip_m(agent, place) - want) < DIST_TOL_M


def test_every_color_has_its_tables(room):
    # Round trips by color as the kitting room's table (paper §IV-A): close/near = green; far = blue.
    assert room.round_trip_m(room_lib.HUMAN, "HT1") < room.round_trip_m(room_lib.HUMAN, "HT2")
    assert room.round_trip_m(room_lib.ROBOT, "RT1") < room.round_trip_m(room_lib.ROBOT, "RT2")
    assert room.color_rgba.shape == (task.N_COLORS, 4)
    assert len({tuple(c) for c in room.color_rgba}) == task.N_COLORS


def _segment_box_distance(a, b, centre, half, n=400):
    """Smallest distance from points along segment a-b to an axis-aligned rectangle."""
    t = np.linspace(0.0, 1.0, n)[:, None]
    p = a + t * (b - a)
    q = np.maximum(np.abs(p - centre) - half, 0.0)
    return float(np.linalg.norm(q, axis=1).min())


@pytest.mark.parametrize(("agent", "place"), list(room_lib.ROOM_ROUND_TRIP_M))
def test_paths_clear_tables_and_stay_in_work_area(room, agent, place):
    path = room.path(agent, place)
    r = room.radius[agent]
    for name, (centre, half) in room_lib.table_footprints(room).items():
        for a, b in zip(path[:-1], path[1:]):
            gap = _segment_box_distance(a, b, centre, half)
            assert gap > r, f"{room_lib.AGENTS[agent]} path to {place} hits {name}: gap {gap:.3f} m"
    # The tape is y = 0: the human works at y > 0, the robot at y < 0, footprint included.
    side = 1.0 if agent == room_lib.HUMAN else -1.0
    assert np.all(side * path[:, 1] > r)


MIN_CLEARANCE_M = 1.2  # the default layout keeps the agents' paths this far apart (footprints included)


def test_paths_keep_the_agents_apart(room):
    """Every human path stays clear of every robot path, so clearance is never below MIN_CLEARANCE_M."""
    gaps = []
    for ph in room_lib.PLACES[room_lib.HUMAN]:
        h = room.path(room_lib.HUMAN, ph)
        hs = h[0] + np.linspace(0, 1, 200)[:, None] * (h[-1] - h[0])
        for pr in room_lib.PLACES[room_lib.ROBOT]:
            r = room.path(room_lib.ROBOT, pr)
            rs = r[0] + np.linspace(0, 1, 200)[:, None] * (r[-1] - r[0])
            gaps.append(np.linalg.norm(hs[:, None] - rs[None], axis=-1).min() - room.radius.sum())
    assert min(gaps) > MIN_CLEARANCE_M


def test_tape_separates_the_areas(compiled):
    m, _ = compiled
    for name in ("tape_left", "tape_right"):
        assert abs(m.geom(name).pos[1]) < 1e-9


def test_spots(compiled, room):
    m, d = compiled
    assert room.spots.shape == (task.N_SPOTS, 3)
    xs = room.spots[:, 0].reshape(task.N_WORKSPACES, task.SPOTS_PER_WORKSPACE)
    # A workspace is one column: the same x for its five spots, a different x per workspace.
    assert np.allclose(xs, xs[:, :1])
    assert len(np.unique(xs[:, 0])) == task.N_WORKSPACES
    # Every spot lies on the SA table top.
    centre, half = m.geom("SA").pos, m.geom("SA").size
    assert np.all(np.abs(room.spots[:, :2] - centre[:2]) < half[:2])
    assert np.allclose(room.spots[:, 2], centre[2] + half[2], atol=0.01)


def test_no_contacts_anywhere(compiled):
    m, d = compiled
    assert m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    assert not m.geom_contype.any() and not m.geom_conaffinity.any()
    assert m.npair == 0 and d.ncon == 0


def test_scene_objects(compiled):
    m, _ = compiled
    for name in ("red_light", "conveyor_robot_end", "conveyor_human_end"):
        assert m.site(name).id >= 0
    for name in ("floor", "SA", "HT1", "HT2", "RT1", "RT2", "conveyor"):
        assert m.geom(name).id >= 0
    assert m.nmocap == task.N_SPOTS + 2  # a block per spot and one carried per agent


def test_addresses_move_the_right_body(compiled, room):
    m, _ = compiled
    d = mujoco.MjData(m)
    target = np.array([[1.5, 2.5], [-0.5, -3.0]])
    for agent in (room_lib.HUMAN, room_lib.ROBOT):
        d.qpos[room.qpos_adr[agent]] = target[agent]
    mujoco.mj_forward(m, d)
    for agent, name in enumerate(room_lib.AGENTS):
        assert np.allclose(d.xpos[m.body(name).id, :2], target[agent])
        # Each ctrl drives the dof it claims.
        assert np.array_equal(m.actuator_trnid[room.ctrl_adr[agent], 0], [m.joint(f"{room_lib.AGENT_PREFIX[agent]}_{a}").id for a in "xy"])


def test_home_is_at_sa_with_clearance(room):
    h = room.home_qpos[room.qpos_adr[room_lib.HUMAN]]
    r = room.home_qpos[room.qpos_adr[room_lib.ROBOT]]
    assert np.allclose(h, room.stand(room_lib.HUMAN, "SA"))
    assert np.allclose(r, room.stand(room_lib.ROBOT, "SA"))
    assert np.linalg.norm(h - r) - room.radius.sum() > 1.0


def test_servo_constants(room):
    assert np.allclose(room.tau, [0.2, 0.4])
    # The default caps fit inside the per-axis control bounds (no per-axis clipping).
    assert np.all(np.asarray(room_lib.DEFAULT_SPEED_MPS) <= room.ctrl_max)


def test_legs_are_padded(room):
    legs, n = room.legs(room_lib.HUMAN, "HT2")
    assert legs.shape == (2, room_lib.MAX_WAYPOINTS, 2)
    assert n.tolist() == [1, 1]
    assert np.allclose(legs[0, 0], room.stand(room_lib.HUMAN, "HT2"))
    assert np.allclose(legs[1, 0], room.stand(room_lib.HUMAN, "SA"))
    assert np.allclose(legs[0], legs[0, :1])  # padding repeats the last waypoint


def test_sim_model_moves_like_the_scene(room):
    """The stripped model that MJX steps gives the full scene's trajectory exactly."""
    qpos = []
    for m in (room.model, room.sim_model):
        d = mujoco.MjData(m)
        d.qpos[:] = room.home_qpos
        for k in range(50):
            d.ctrl[:] = np.sin(0.1 * k + np.arange(m.nu))
            mujoco.mj_step(m, d)
        qpos.append(d.qpos.copy())
    assert np.array_equal(qpos[0], qpos[1])
    assert np.abs(qpos[0] - room.home_qpos).max() > 0.1
    assert room.sim_model.nbody == 3 and room.sim_model.nmocap == 0  # world, human, robot
