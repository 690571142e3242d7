"""One agent's trip through the room, simulated with MJX (docs/mjx.md).

``trip`` drives one agent (human or robot base) along a polyline of
waypoints with a proportional velocity controller capped at a speed, one
control per model step (``mjx.step``), inside a ``lax.while_loop`` until it
stands within a tolerance of the last waypoint or a step cap is hit. The
arrival time is interpolated within the last step (the returned state is the
one at the end of that step). It is written for one trip; the caller vmaps
it (different agents, speeds and waypoints in one batch: the agent is chosen
by the address arrays in ``TripParams``, batched like any other leaf).

Controller, per step: the agent heads for waypoint ``k`` (switching to
``k + 1`` within ``switch_tol``) at speed ``min(cap, kp * remaining path)``.
The velocity servo (force ``kv (ctrl - qvel)``) relaxes the speed toward the
command with time constant ``tau = mass / kv``; with the implicit integrator
each new velocity is a convex combination of the old one and the command,
so the speed never exceeds the cap. ``kp = KP_TAU / tau`` gives the
position loop a damping ratio of 1/sqrt(2): a leg takes about 1.25-1.5 tau
longer than distance / speed, a third of what critical damping adds, and
the agent coasts past the stand point by about 3.8 cm per m/s after arrival
(docs/mjx.md).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from hrcsim.dynamics import kinematics
from hrcsim.dynamics import room as room_lib

KP_TAU = kinematics.KP_TAU  # the controller's constants live with their closed-form consequences
ARRIVE_TOL_M = kinematics.ARRIVE_TOL_M
SWITCH_TOL_M = 0.3  # pass an intermediate waypoint within 30 cm (under half a step length)
MAX_TRIP_S = 600.0  # step cap per leg: 10 min, far above any trip in the room (~40 s)
RED_LIGHT_ZONE_M = 1.0  # choice: the light is on while the robot is within 1 m of its SA stand point
_EPS = 1e-9  # guards a zero-length direction


class TripParams(NamedTuple):
    """Per-trip constants (a pytree: vmap it with the waypoints and speeds)."""

    qpos_adr: jax.Array  # (2,) int32 qpos addresses of the agent's x, y
    qvel_adr: jax.Array  # (2,) int32
    ctrl_adr: jax.Array  # (2,) int32
    kp: jax.Array  # position gain (1/s)
    arrive_tol: jax.Array  # m
    switch_tol: jax.Array  # m
    max_steps: jax.Array  # int32 step cap
    zone: jax.Array  # m: radius of the start / end zones whose leave / enter times are reported


class Trip(NamedTuple):
    data: mjx.Data  # the state at arrival (or at the step cap)
    duration_s: jax.Array  # time from start to crossing the arrival radius, interpolated within the last step
    max_speed: jax.Array  # largest agent speed over all steps (m/s)
    path_length: jax.Array  # metres travelled (sum of per-step displacements)
    arrived: jax.Array  # bool: within arrive_tol of the last waypoint before the step cap
    leave_s: jax.Array  # first time outside ``zone`` of the start point (step resolution)
    enter_s: jax.Array  # first time inside ``zone`` of the last waypoint (step resolution)


def trip_params(room: room_lib.Room, agent: int, kp: float | None = None, arrive_tol: float = ARRIVE_TOL_M,
                switch_tol: float = SWITCH_TOL_M, max_trip_s: float = MAX_TRIP_S,
                zone: float = RED_LIGHT_ZONE_M) -> TripParams:
    """Default parameters of a trip by ``agent`` (room.HUMAN or room.ROBOT)."""
    kp = KP_TAU / float(room.tau[agent]) if kp is None else kp
    return TripParams(
        qpos_adr=jnp.asarray(room.qpos_adr[agent]),
        qvel_adr=jnp.asarray(room.qvel_adr[agent]),
        ctrl_adr=jnp.asarray(room.ctrl_adr[agent]),
        kp=jnp.float32(kp),
        arrive_tol=jnp.float32(arrive_tol),
        switch_tol=jnp.float32(switch_tol),
        max_steps=jnp.int32(np.ceil(max_trip_s / room.timestep)),
        zone=jnp.float32(zone),
    )


def agent_pos(data: mjx.Data, params: TripParams) -> jax.Array:
    """(2,) world xy of the trip's agent (qpos is world xy in the scene)."""
    return data.qpos[params.qpos_adr]


def agent_speed(data: mjx.Data, params: TripParams) -> jax.Array:
    return jnp.linalg.norm(data.qvel[params.qvel_adr])


def tail_lengths(waypoints: jax.Array, n_waypoints: jax.Array) -> jax.Array:
    """(W,) path length from waypoint k to the last valid waypoint."""
    seg = jnp.linalg.norm(waypoints[1:] - waypoints[:-1], axis=-1)
    valid = jnp.arange(seg.shape[0]) < n_waypoints - 1
    seg = jnp.where(valid, seg, 0.0)
    tail = jnp.cumsum(seg[::-1])[::-1]
    return jnp.concatenate([tail, jnp.zeros((1,), tail.dtype)])


def _to_last(data, waypoints, n_waypoints, params):
    return jnp.linalg.norm(waypoints[n_waypoints - 1] - agent_pos(data, params))


def _arrived(data, waypoints, n_waypoints, k, params):
    return (k == n_waypoints - 1) & (_to_last(data, waypoints, n_waypoints, params) < params.arrive_tol)


def control(data, waypoints, n_waypoints, tail, k, speed_cap, params):
    """Advance the waypoint index if due and write the agent's velocity command."""
    p = agent_pos(data, params)
    near = jnp.linalg.norm(waypoints[k] - p) < params.switch_tol
    k = jnp.where(near & (k < n_waypoints - 1), k + 1, k)
    e = waypoints[k] - p
    d = jnp.linalg.norm(e)
    speed = jnp.minimum(speed_cap, params.kp * (d + tail[k]))
    u = e / jnp.maximum(d, _EPS) * speed
    return data.replace(ctrl=data.ctrl.at[params.ctrl_adr].set(u)), k


def _step(mx, carry, waypoints, n_waypoints, tail, speed_cap, params):
    data, k = carry
    p0 = agent_pos(data, params)
    data, k = control(data, waypoints, n_waypoints, tail, k, speed_cap, params)
    data = mjx.step(mx, data)
    moved = jnp.linalg.norm(agent_pos(data, params) - p0)
    return (data, k), (agent_speed(data, params), moved)


class _Loop(NamedTuple):
    data: mjx.Data
    k: jax.Array  # current waypoint
    n: jax.Array  # steps taken
    vmax: jax.Array
    length: jax.Array
    frac: jax.Array  # part of the last step before the arrival radius was crossed (1 = its end)
    leave: jax.Array  # steps until first outside ``zone`` of the start (-1: not yet)
    enter: jax.Array  # steps until first inside ``zone`` of the last waypoint (-1: not yet)
    arrived: jax.Array


def trip(mx: mjx.Model, data: mjx.Data, waypoints: jax.Array, n_waypoints: jax.Array, speed_cap: jax.Array,
         params: TripParams) -> Trip:
    """Drive one agent from where it stands through ``waypoints[:n_waypoints]`` ((W, 2) world xy).

    The other agent's control is left as it is in ``data``.
    """
    tail = tail_lengths(waypoints, n_waypoints)
    start = agent_pos(data, params)
    k0, zero_i = jnp.int32(0), jnp.int32(0)
    zero, one = jnp.zeros((), data.qpos.dtype), jnp.ones((), data.qpos.dtype)
    inside = _to_last(data, waypoints, n_waypoints, params) < params.zone
    init = _Loop(data, k0, zero_i, zero, zero, one, jnp.int32(-1), jnp.where(inside, zero_i, -1),
                 _arrived(data, waypoints, n_waypoints, k0, params))

    def cond(c: _Loop):
        return ~c.arrived & (c.n < params.max_steps)

    def body(c: _Loop):
        before = _to_last(c.data, waypoints, n_waypoints, params)
        (data, k), (v, moved) = _step(mx, (c.data, c.k), waypoints, n_waypoints, tail, speed_cap, params)
        after = _to_last(data, waypoints, n_waypoints, params)
        n = c.n + 1
        # Linear interpolation of the distance to the last waypoint within the step.
        frac = jnp.clip((before - params.arrive_tol) / jnp.maximum(before - after, _EPS), 0.0, 1.0)
        out = jnp.linalg.norm(agent_pos(data, params) - start) >= params.zone
        return _Loop(
            data=data,
            k=k,
            n=n,
            vmax=jnp.maximum(c.vmax, v),
            length=c.length + moved,
            frac=frac,
            leave=jnp.where((c.leave < 0) & out, n, c.leave),
            enter=jnp.where((c.enter < 0) & (after < params.zone), n, c.enter),
            arrived=_arrived(data, waypoints, n_waypoints, k, params),
        )

    c = jax.lax.while_loop(cond, body, init)
    dt = mx.opt.timestep
    steps = jnp.where(c.arrived & (c.n > 0), c.n - 1 + c.frac, c.n.astype(c.frac.dtype))
    duration = steps * dt
    # A trip that never leaves (or never enters) the zone: it leaves at the end (enters at the end).
    leave = jnp.where(c.leave < 0, duration, jnp.minimum(c.leave * dt, duration))
    enter = jnp.where(c.enter < 0, duration, jnp.minimum(c.enter * dt, duration))
    return Trip(c.data, duration, c.vmax, c.length, c.arrived, leave, enter)


def trip_trace(mx: mjx.Model, data: mjx.Data, waypoints: jax.Array, n_waypoints: jax.Array, speed_cap: jax.Array,
               params: TripParams, n_steps: int) -> tuple[mjx.Data, jax.Array, jax.Array]:
    """The same controller for a fixed ``n_steps`` (static): (data, (n,) speeds, (n, 2) positions).

    For tests and plots; after arrival the controller holds the agent at the last waypoint.
    """
    tail = tail_lengths(waypoints, n_waypoints)

    def body(carry, _):
        carry, (v, _) = _step(mx, carry, waypoints, n_waypoints, tail, speed_cap, params)
        return carry, (v, agent_pos(carry[0], params))

    (data, _), (speeds, pos) = jax.lax.scan(body, (data, jnp.int32(0)), None, length=n_steps)
    return data, speeds, pos


def round_trip(mx: mjx.Model, data: mjx.Data, legs: jax.Array, n_legs: jax.Array, speed_cap: jax.Array,
               params: TripParams) -> Trip:
    """Two legs in a row (SA -> table -> SA): ``legs`` (2, W, 2), ``n_legs`` (2,); totals over both.

    ``leave_s`` is when the agent leaves the zone around its start (SA) on the
    way out, ``enter_s`` when it re-enters the zone around SA on the way back:
    for the robot, the red light is on before ``leave_s`` and after ``enter_s``.
    """

    def leg(data, x):
        wp, n = x
        t = trip(mx, data, wp, n, speed_cap, params)
        return t.data, t._replace(data=None)

    data, t = jax.lax.scan(leg, data, (legs, n_legs))
    # Zone times of the round trip: leaving the start on the way out, entering it on the way back.
    return Trip(data, t.duration_s.sum(), t.max_speed.max(), t.path_length.sum(), t.arrived.all(),
                t.leave_s[0], t.duration_s[0] + t.enter_s[1])


def clearance(pos_a: jax.Array, pos_b: jax.Array, radius_a, radius_b) -> jax.Array:
    """Gap between two agents' footprints: centre distance minus both radii (m; < 0 = overlap)."""
    return jnp.linalg.norm(pos_a - pos_b, axis=-1) - radius_a - radius_b


def crossing_fraction(d0: jax.Array, d1: jax.Array, radius) -> jax.Array:
    """When, as a fraction of a period, a distance going from ``d0`` to ``d1`` fell below ``radius``.

    Linear in between: 0 if it was inside already, 1 if it is still outside.
    """
    return jnp.clip((d0 - radius) / jnp.maximum(d0 - d1, _EPS), 0.0, 1.0)


def red_light_on(robot_pos: jax.Array, robot_sa_stand: jax.Array, zone: float = RED_LIGHT_ZONE_M) -> jax.Array:
    """The robot is at (or within ``zone`` of) its shared-area stand point."""
    return jnp.linalg.norm(robot_pos - robot_sa_stand, axis=-1) < zone


class TripSim:
    """Static host side of the trip simulation: model, mjx.Model, legs and params per agent.

    Places are indexed per agent in ``room.places`` order (kitting room,
    human: HT1, HT2; robot: RT1, RT2, conveyor; sim2022: W1..W4 for both).
    Methods are pure functions of their array arguments and can be jitted
    and vmapped by the caller.
    """

    def __init__(self, room: room_lib.Room | None = None):
        self.room = room_lib.load() if room is None else room
        self.mx = mjx.put_model(self.room.sim_model, impl="jax")
        n_places = max(len(p) for p in self.room.places)
        legs = np.zeros((len(room_lib.AGENTS), n_places, 2, room_lib.MAX_WAYPOINTS, 2), np.float32)
        n_legs = np.ones((len(room_lib.AGENTS), n_places, 2), np.int32)
        for a, places in enumerate(self.room.places):
            for i in range(n_places):
                # Agents with fewer places repeat their last one (never selected).
                legs[a, i], n_legs[a, i] = self.room.legs(a, places[min(i, len(places) - 1)])
        self.legs = jnp.asarray(legs)
        self.n_legs = jnp.asarray(n_legs)
        self.params = [trip_params(self.room, a) for a in range(len(room_lib.AGENTS))]
        self.sa_stand = jnp.asarray(np.stack([self.room.home_stand(a) for a in range(2)]), jnp.float32)
        self.radius = jnp.asarray(self.room.radius, jnp.float32)
        self.ctrl_max = jnp.asarray(self.room.ctrl_max, jnp.float32)

    def home(self) -> mjx.Data:
        """Both agents at their SA stand points, at rest."""
        m = self.room.sim_model
        d = mujoco.MjData(m)
        d.qpos[:] = self.room.home_qpos
        return mjx.put_data(m, d, impl="jax")

    def params_of(self, agent: jax.Array) -> TripParams:
        """TripParams of a (traced) agent index."""
        stacked = jax.tree.map(lambda *x: jnp.stack(x), *self.params)
        return jax.tree.map(lambda x: x[agent], stacked)

    def positions(self, data: mjx.Data) -> jax.Array:
        """(2, 2) xy of human and robot."""
        return data.qpos[jnp.asarray(self.room.qpos_adr)]

    def with_positions(self, data: mjx.Data, positions: jax.Array) -> mjx.Data:
        """``data`` with both agents placed at ``positions`` (2, 2) and at rest."""
        adr = jnp.asarray(self.room.qpos_adr).reshape(-1)
        qpos = data.qpos.at[adr].set(positions.reshape(-1).astype(data.qpos.dtype))
        return data.replace(qpos=qpos, qvel=jnp.zeros_like(data.qvel), ctrl=jnp.zeros_like(data.ctrl))

    def round_trip(self, data: mjx.Data, agent: jax.Array, place: jax.Array, speed: jax.Array) -> Trip:
        """SA -> place -> SA by ``agent`` at ``speed`` (m/s), from the state in ``data``."""
        # Above the per-axis ctrlrange the servo would clip the command per axis.
        cap = jnp.minimum(speed, self.ctrl_max[agent])
        return round_trip(self.mx, data, self.legs[agent, place], self.n_legs[agent, place], cap,
                          self.params_of(agent))

    def human_trip_duration(self, data: mjx.Data, table: jax.Array, speed: jax.Array) -> jax.Array:
        """Seconds of the human's round trip to HT1 (0) or HT2 (1) at its speed."""
        return self.round_trip(data, jnp.int32(room_lib.HUMAN), table, speed).duration_s

    def robot_trip_duration(self, data: mjx.Data, place: jax.Array, speed=room_lib.ROBOT_SPEED_MPS) -> jax.Array:
        """Seconds of the robot's round trip to RT1 (0), RT2 (1) or the conveyor (2)."""
        return self.round_trip(data, jnp.int32(room_lib.ROBOT), place, jnp.float32(speed)).duration_s

    def clearance(self, data: mjx.Data) -> jax.Array:
        """Human-robot clearance (m) in ``data``."""
        p = self.positions(data)
        return clearance(p[0], p[1], self.radius[0], self.radius[1])
