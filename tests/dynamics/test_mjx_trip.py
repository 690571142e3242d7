"""MJX trips: arrival, speed caps, duration bounds, vmap, determinism, MJX vs C MuJoCo."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from hrcsim.dynamics import mjx_trip as T
from hrcsim.dynamics import room as room_lib

H, R = room_lib.HUMAN, room_lib.ROBOT
SPEED_RTOL = 1e-6  # float32 rounding of the speed norm
MJX_VS_C_TOL = 1e-4  # qpos agreement (m) demanded by the brief
N_COMPARE_STEPS = 60  # 3 s of open-loop control


@pytest.fixture(scope="module")
def sim():
    return T.TripSim()


@pytest.fixture(scope="module")
def home(sim):
    return sim.home()


@pytest.fixture(scope="module")
def trip_fn():
    return jax.jit(T.trip)


@pytest.fixture(scope="module")
def batch_round_trip(sim):
    return jax.jit(jax.vmap(sim.round_trip, in_axes=(None, 0, 0, 0)))


def _transient_bound(room, agent):
    """Upper bound on a leg's time beyond distance / speed: 2 tau (servo lag; 1.25-1.5 tau measured) + one step."""
    return 2.0 * room.tau[agent] + room.timestep


def _leg(room, agent, place):
    wp, n = room.leg(agent, place, True)
    return jnp.asarray(wp), jnp.int32(n)


ALL_TRIPS = [(a, i) for a, places in enumerate(room_lib.PLACES) for i in range(len(places))]


@pytest.mark.slow
def test_round_trips_at_default_speeds(sim, home, batch_round_trip):
    agents = jnp.asarray([a for a, _ in ALL_TRIPS], jnp.int32)
    places = jnp.asarray([i for _, i in ALL_TRIPS], jnp.int32)
    speeds = jnp.asarray([room_lib.DEFAULT_SPEED_MPS[a] for a, _ in ALL_TRIPS], jnp.float32)
    out = batch_round_trip(home, agents, places, speeds)
    tol = T.ARRIVE_TOL_M
    for b, (a, i) in enumerate(ALL_TRIPS):
        place = room_lib.PLACES[a][i]
        length = sim.room.round_trip_m(a, place)
        v = room_lib.DEFAULT_SPEED_MPS[a]
        dur = float(out.duration_s[b])
        assert bool(out.arrived[b])
        # Never faster than the cap allows; slower only by the servo transients of two legs.
        assert (length - 3 * tol) / v <= dur <= length / v + 2 * _transient_bound(sim.room, a), (place, dur)
        assert float(out.max_speed[b]) <= v * (1 + SPEED_RTOL)
        assert float(out.max_speed[b]) > 0.99 * v  # it did reach cruise speed
        assert abs(float(out.path_length[b]) - length) < 3 * tol + 0.1  # ends within tolerance; overshoot < 5 cm
        # Zone times around SA (the robot's red light): out at cruise speed, back with the braking.
        zone, dt, slack = T.RED_LIGHT_ZONE_M, sim.room.timestep, _transient_bound(sim.room, a)
        leave, enter = float(out.leave_s[b]), float(out.enter_s[b])
        assert zone / v - dt <= leave <= zone / v + slack
        assert (zone - tol) / v - dt <= dur - enter <= zone / v + slack
        # Back at the SA stand point, and the other agent did not move.
        pos = np.asarray(sim.positions(jax.tree.map(lambda x: x[b], out.data)))
        assert np.linalg.norm(pos[a] - sim.room.stand(a, "SA")) < tol
        assert np.allclose(pos[1 - a], sim.room.stand(1 - a, "SA"))
    assert all(np.isfinite(np.asarray(x)).all() for x in jax.tree.leaves(out))


def test_durations_ordered_by_speed_and_deterministic(home, batch_round_trip):
    speeds = jnp.asarray([0.6, 0.9, 1.2, 1.5, 2.0], jnp.float32)  # human speeds, all under ctrl_max
    n = speeds.shape[0]
    agents, places = jnp.full((n,), H, jnp.int32), jnp.full((n,), 1, jnp.int32)  # HT2
    out = batch_round_trip(home, agents, places, speeds)
    dur = np.asarray(out.duration_s)
    assert np.all(np.diff(dur) < 0), dur
    assert np.all(np.asarray(out.max_speed) <= np.asarray(speeds) * (1 + SPEED_RTOL))
    again = batch_round_trip(home, agents, places, speeds)
    for x, y in zip(jax.tree.leaves(out), jax.tree.leaves(again)):
        assert np.array_equal(np.asarray(x), np.asarray(y))


@pytest.mark.slow
def test_speed_trace_never_exceeds_cap(sim, home, trip_fn):
    """Every step's qvel of a human and a robot leg stays under the cap; the trace agrees with ``trip``."""
    legs = [_leg(sim.room, H, "HT2"), _leg(sim.room, R, "RT2")]
    caps = [room_lib.HUMAN_SPEED_MPS, room_lib.ROBOT_SPEED_MPS]
    durations = [float(trip_fn(sim.mx, home, wp, n, jnp.float32(c), sim.params[a]).duration_s)
                 for a, ((wp, n), c) in enumerate(zip(legs, caps))]
    n_steps = int(np.ceil(max(durations) / sim.room.timestep)) + 40  # and a while at the stand point
    wps = jnp.stack([wp for wp, _ in legs])
    ns = jnp.stack([n for _, n in legs])
    params = jax.tree.map(lambda *x: jnp.stack(x), *sim.params)
    trace = jax.jit(jax.vmap(T.trip_trace, in_axes=(None, None, 0, 0, 0, 0, None)), static_argnums=6)
    _, speeds, pos = trace(sim.mx, home, wps, ns, jnp.asarray(caps, jnp.float32), params, n_steps)
    speeds, pos = np.asarray(speeds), np.asarray(pos)
    for a in (H, R):
        assert speeds[a].max() <= caps[a] * (1 + SPEED_RTOL)
        target = np.asarray(legs[a][0][0])
        dist = np.linalg.norm(pos[a] - target, axis=1)
        first = int(np.argmax(dist < T.ARRIVE_TOL_M))
        assert dist[first] < T.ARRIVE_TOL_M
        # ``trip`` interpolates the crossing within the step that reached the tolerance.
        dt = sim.room.timestep
        assert first * dt - 1e-4 <= durations[a] <= (first + 1) * dt + 1e-4
        assert dist[-1] < T.ARRIVE_TOL_M  # it stays there


def test_bent_path_passes_its_corner(sim, home, trip_fn):
    start = sim.room.stand(H, "SA")
    corner, end = start + np.array([2.0, 0.0]), start + np.array([2.0, 3.0])
    wp = np.repeat(end[None], room_lib.MAX_WAYPOINTS, axis=0)
    wp[0] = corner
    bent = 5.0  # 2 m then 3 m
    v = room_lib.HUMAN_SPEED_MPS
    out = trip_fn(sim.mx, home, jnp.asarray(wp, jnp.float32), jnp.int32(2), jnp.float32(v), sim.params[H])
    assert bool(out.arrived)
    length = float(out.path_length)
    # Longer than the straight line (sqrt 13 = 3.6 m), shorter only by corner cutting within switch_tol.
    assert bent - T.SWITCH_TOL_M - T.ARRIVE_TOL_M < length <= bent
    assert (length - T.ARRIVE_TOL_M) / v <= float(out.duration_s) <= bent / v + _transient_bound(sim.room, H)


def test_step_cap_and_zero_trip(sim, home, trip_fn):
    wp, n = _leg(sim.room, H, "HT2")
    cap_steps = 10
    p = sim.params[H]._replace(max_steps=jnp.int32(cap_steps))
    out = trip_fn(sim.mx, home, wp, n, jnp.float32(1.2), p)
    assert not bool(out.arrived)
    assert np.isclose(float(out.duration_s), cap_steps * sim.room.timestep)
    here = jnp.broadcast_to(jnp.asarray(sim.room.stand(H, "SA"), jnp.float32), wp.shape)
    out = trip_fn(sim.mx, home, here, n, jnp.float32(1.2), sim.params[H])
    assert bool(out.arrived) and float(out.duration_s) == 0.0


@pytest.mark.slow
def test_vmapped_trip_matches_single_trips(sim, home, trip_fn):
    """A batch mixing agents, speeds and waypoints gives each trip's unbatched result."""
    cases = [(H, "HT1", 1.2), (R, "RT2", 0.4), (H, "HT2", 0.8), (R, "conveyor", 0.3)]
    legs = [_leg(sim.room, a, p) for a, p, _ in cases]
    wps, ns = jnp.stack([w for w, _ in legs]), jnp.stack([n for _, n in legs])
    caps = jnp.asarray([c for *_, c in cases], jnp.float32)
    params = jax.tree.map(lambda *x: jnp.stack(x), *[sim.params[a] for a, *_ in cases])
    batched = jax.jit(jax.vmap(T.trip, in_axes=(None, None, 0, 0, 0, 0)))(sim.mx, home, wps, ns, caps, params)
    for b, (a, _, c) in enumerate(cases):
        one = trip_fn(sim.mx, home, wps[b], ns[b], caps[b], sim.params[a])
        assert float(batched.duration_s[b]) == float(one.duration_s)
        assert np.allclose(np.asarray(batched.data.qpos[b]), np.asarray(one.data.qpos), atol=1e-6)
        assert np.isclose(float(batched.path_length[b]), float(one.path_length), atol=1e-5)


def test_clearance_and_red_light(sim, home):
    sa_h, sa_r = sim.room.stand(H, "SA"), sim.room.stand(R, "SA")
    c = float(sim.clearance(home))
    assert np.isclose(c, np.linalg.norm(sa_h - sa_r) - sim.room.radius.sum(), atol=1e-6)
    assert float(T.clearance(jnp.zeros(2), jnp.asarray([0.3, 0.0]), 0.25, 0.3)) < 0  # overlapping footprints
    assert bool(T.red_light_on(jnp.asarray(sa_r), sim.sa_stand[R]))
    assert not bool(T.red_light_on(jnp.asarray(sim.room.stand(R, "RT1")), sim.sa_stand[R]))
    moved = sim.with_positions(home, jnp.asarray([sim.room.stand(H, "HT1"), sim.room.stand(R, "RT2")]))
    assert np.allclose(np.asarray(sim.positions(moved)), [sim.room.stand(H, "HT1"), sim.room.stand(R, "RT2")])


@pytest.mark.slow
def test_mjx_matches_c_mujoco(sim):
    """Open-loop controls (one beyond the robot's ctrlrange) stepped by both engines."""
    m = sim.room.sim_model
    t = np.arange(N_COMPARE_STEPS) * m.opt.timestep
    ctrls = np.stack([1.2 * np.sin(0.8 * t), 0.8 + 0 * t, -0.3 + 0 * t, 1.5 * np.cos(0.5 * t)], axis=1)
    d = mujoco.MjData(m)
    d.qpos[:] = sim.room.home_qpos
    ref = []
    for u in ctrls:
        d.ctrl[:] = u
        mujoco.mj_step(m, d)
        ref.append(d.qpos.copy())
    dx = sim.home()

    def step(dx, u):
        dx = mjx.step(sim.mx, dx.replace(ctrl=u))
        return dx, dx.qpos

    _, qpos = jax.jit(lambda dx, us: jax.lax.scan(step, dx, us))(dx, jnp.asarray(ctrls, jnp.float32))
    err = np.abs(np.asarray(qpos) - np.asarray(ref)).max()
    assert err < MJX_VS_C_TOL, err
    assert np.abs(np.asarray(ref)[-1] - sim.room.home_qpos).max() > 0.5  # it really moved


def test_crossing_fraction_orders_two_crossings_inside_a_period():
    f = lambda d0, d1, r: float(T.crossing_fraction(jnp.float32(d0), jnp.float32(d1), r))  # noqa: E731
    assert f(1.04, 0.98, 1.0) == pytest.approx(4 / 6, abs=1e-5)  # crossed two thirds of the way in
    assert f(0.07, 0.01, 0.05) == pytest.approx(1 / 3, abs=1e-5)
    assert f(0.04, 0.01, 0.05) == 0.0  # inside already
    assert f(0.09, 0.06, 0.05) == 1.0  # still outside
    assert f(0.06, 0.06, 0.05) == 1.0  # not moving: no crossing, no division by zero
    # a human 1 cm outside its radius at 3 cm a period crossed before a robot 1.5 cm outside at 2 cm a period
    assert f(0.06, 0.03, 0.05) < f(1.015, 0.995, 1.0)
