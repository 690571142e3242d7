"""Closed-form travel and zone times against the stepped MJX room (the event backend's room kinematics)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hrcsim.dynamics import kinematics as K
from hrcsim.dynamics import mjx_trip as T
from hrcsim.dynamics import room as room_lib

H, R = room_lib.HUMAN, room_lib.ROBOT
HUMAN_SPEEDS = (0.5, 0.7, 1.2, 1.6, 2.0)
ROUND_TRIP_TOL_S = 0.08  # closed form vs stepped, per round trip (docs/model.md: within 0.055 s measured)


@pytest.fixture(scope="module")
def sim():
    return T.TripSim()


@pytest.fixture(scope="module")
def trips(sim):
    cases = [(H, i, v) for v in HUMAN_SPEEDS for i in range(len(room_lib.PLACES[H]))]
    cases += [(R, i, room_lib.ROBOT_SPEED_MPS) for i in range(len(room_lib.PLACES[R]))]
    f = jax.jit(jax.vmap(sim.round_trip, in_axes=(None, 0, 0, 0)))
    out = f(sim.home(), *(jnp.asarray(c, d) for c, d in zip(zip(*cases), (jnp.int32, jnp.int32, jnp.float32))))
    return cases, jax.device_get(out)


@pytest.mark.slow
def test_round_trip_transient_matches_stepped_room(sim, trips):
    cases, out = trips
    for b, (a, i, v) in enumerate(cases):
        length = sim.room.round_trip_m(a, room_lib.PLACES[a][i])
        closed = length / v + 2.0 * float(K.leg_lag(v, float(sim.room.tau[a])))
        assert abs(closed - float(out.duration_s[b])) < ROUND_TRIP_TOL_S, (a, i, v, closed, float(out.duration_s[b]))


def test_lag_grows_with_speed_and_stays_under_two_tau():
    tau = 0.2
    lag = K.leg_lag(np.array(HUMAN_SPEEDS), tau)
    assert np.all(np.diff(lag) > 0)  # the arrival radius is a larger share of a slow approach
    assert np.all((lag > 0) & (lag < 2 * tau))
    # So slow that the command never drops below the cap before the arrival radius: lag = tau - tol / v.
    v = 0.5 * K.ARRIVE_TOL_M * K.KP_TAU / tau
    assert float(K.leg_lag(v, tau)) == pytest.approx(tau - K.ARRIVE_TOL_M / v)


def test_robot_zone_times_match_stepped_room(sim, trips):
    cases, out = trips
    zone, dt, tau = T.RED_LIGHT_ZONE_M, sim.room.timestep, float(sim.room.tau[R])
    for b, (a, i, v) in enumerate(cases):
        if a != R:
            continue
        # The stepped times have step resolution (first step outside / inside the zone).
        assert abs(K.zone_leave_s(zone, v, tau) - float(out.leave_s[b])) <= dt + 0.01
        assert abs(K.zone_approach_s(zone, v, tau) - (float(out.duration_s[b]) - float(out.enter_s[b]))) <= dt + 0.05


def test_zone_times_limits():
    tau, v = 0.4, 0.4
    assert K.zone_approach_s(K.ARRIVE_TOL_M, v, tau) == 0.0
    # A wide zone: crossing it at cruise, plus the start-up lag (leaving) / braking (arriving).
    assert K.zone_leave_s(5.0, v, tau) == pytest.approx(5.0 / v + tau, abs=1e-3)
    inner, outer = K.zone_approach_s(0.1, v, tau), K.zone_approach_s(1.0, v, tau)
    assert 0.0 < inner < outer
    assert outer - K.zone_approach_s(2.0, v, tau) == pytest.approx(-1.0 / v, abs=1e-9)
