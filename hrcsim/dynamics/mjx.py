"""MuJoCo dynamics: both agents stepped in MJX inside the engine's jitted round loop.

The room (``hrcsim/assets/room.xml``) has the human and the robot base on
planar joints with velocity actuators. The engine keeps each episode's
physical state (qpos, qvel of both agents) in its ``EpisodeState`` and, when
an agent walks, calls ``control_step``: one control period (one controller
update and one ``mjx.step`` of the stripped 3-body model, whose timestep is
the control period ``dynamics.control_period_s``). Dwell phases (handling,
picking, placing, the tablet) are not stepped: nothing moves, so the engine
jumps to the end of the next dwell. Every timer is an integer number of
control periods, so all of an episode's events fall on one time grid.

This module gives the engine the static pieces (model, legs, tables by
color, dwell lengths in periods) and the per-step physics; the phase logic
(what an agent does next) lives in ``hrcsim.run.engine``.

Two worlds (``scenario.name``), two scenes. The kitting room
(``room.xml``): home is the shared area SA, the human fetches from HT1/HT2
and the robot from RT1/RT2 by the block's color, a returned block goes to the
conveyor, and the red light is on while the busy robot is within
``dynamics.red_light_zone_m`` of its SA stand. The 2022 simulation world
(``sim2022.xml``, SPEC §11.2): home is each agent's table T, every trip goes
to the stand point of the spot's workspace W1..W4 (placing and returning a
wrong block alike), the robot drives at ``scenario.robot_speed_mps`` and
dwells at the workspace for what its action time leaves (no SA dwell), and
the same rule becomes the table exclusion: the human cannot arrive at T
while the busy robot is within ``scenario.table_zone_m`` of its own T. The
engine's phase names (SA, table) read home and place there.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

from hrcsim.model import task
from hrcsim.dynamics import mjx_trip
from hrcsim.dynamics import room as room_lib
from hrcsim.dynamics.event import EventDynamics

HUMAN_TABLE_INDEX = {"HT1": 0, "HT2": 1}
ROBOT_PLACE_INDEX = {"RT1": 0, "RT2": 1, "conveyor": 2}
OUTBOUND, BACK = 0, 1  # leg index of a round trip (SA -> place, place -> SA)
# sim2022: periods per leg by which the robot's dwell away is shortened (its trip may start off the stand).
GRID_MARGIN_PERIODS = 1
ROUND_TRIP_TOL_M = 1e-3  # sim2022: the scene's round trips must be the scenario's (pixels x m_per_px)


class MjxDynamics(EventDynamics):
    name = "mjx"
    physical = True  # the engine steps the agents (the event backend is not physical)

    def __init__(self, scenario, human_cfg, robot_cfg, dynamics_cfg):
        self.world = str(scenario.world)
        room = room_lib.load_world(self.world)
        super().__init__(scenario, human_cfg, robot_cfg, dynamics_cfg, room=room)
        self.period = float(dynamics_cfg.control_period_s)
        self.sim2022 = self.world == "sim2022"
        if self.sim2022:
            # The world's own robot and table exclusion; no dwell at home (it is the robot's table).
            self.robot_speed = float(scenario.robot_speed_mps)
            self.zone = float(scenario.table_zone_m)
            self.sa_dwell = 0.0
            _check_sim2022_scene(room, scenario)
        else:
            self.robot_speed = float(dynamics_cfg.robot_speed_mps)
            self.zone = float(dynamics_cfg.red_light_zone_m)
        if self.robot_speed > float(room.ctrl_max[room_lib.ROBOT]) * (1 + 1e-6):
            raise ValueError(
                f"robot speed {self.robot_speed:g} m/s is above the scene's per-axis robot bound "
                f"{float(room.ctrl_max[room_lib.ROBOT]):g} m/s ({self.world})")
        # Physics operations per burst of the engine's loop (speed only: results do not depend on it).
        self.steps_per_iteration = int(dynamics_cfg.steps_per_iteration)
        # The model step is the control period: one control per mjx.step.
        room.sim_model.opt.timestep = self.period
        room.model.opt.timestep = self.period
        self.room = room
        self.sim = mjx_trip.TripSim(room)
        self.mx = self.sim.mx
        self._home = self.sim.home()
        self.home_qpos = jnp.asarray(self._home.qpos, jnp.float32)
        self.home_qvel = jnp.zeros_like(self._home.qvel)
        self.params = self.sim.params  # per agent TripParams
        self.qpos_adr = jnp.asarray(room.qpos_adr)
        self.qvel_adr = jnp.asarray(room.qvel_adr)
        self.ctrl_adr = jnp.asarray(room.ctrl_adr)
        self.radius = jnp.asarray(room.radius, jnp.float32)
        self.ctrl_max = np.asarray(room.ctrl_max, np.float32)
        # The robot's home stand (SA; sim2022: its table T), the centre of its red-light zone.
        self.robot_sa = jnp.asarray(room.home_stand(room_lib.ROBOT), jnp.float32)

        if self.sim2022:
            # Every trip goes to the spot's workspace (place index = workspace).
            ws = jnp.arange(task.N_SPOTS, dtype=jnp.int32) // task.SPOTS_PER_WORKSPACE
            self.human_place_spot = ws
            self.robot_place_spot = ws
            self.robot_return_place = ws
        else:
            # Where each color is fetched from: human table (HT1/HT2), robot table (RT1/RT2).
            self.human_place = jnp.asarray(
                np.where(np.asarray(scenario.human_far), HUMAN_TABLE_INDEX["HT2"], HUMAN_TABLE_INDEX["HT1"]),
                jnp.int32)
            self.robot_place = jnp.asarray(
                np.where(np.asarray(scenario.robot_far), ROBOT_PLACE_INDEX["RT2"], ROBOT_PLACE_INDEX["RT1"]),
                jnp.int32)
            self.robot_place_spot = self.robot_place[self.colors]
            self.robot_return_place = jnp.full(task.N_SPOTS, ROBOT_PLACE_INDEX["conveyor"], jnp.int32)

        # The robot's simulated round trip per place (RT1, RT2, conveyor; sim2022: W1..W4), for the
        # dwell that keeps its nominal action time: dwell = action time - SA dwell - travel.
        n_places = len(room.places[room_lib.ROBOT])
        if self.sim2022:
            # No dwell at home to absorb the control grid (a kitting placement's SA dwell does):
            # count the trip as the engine steps it, whole periods per leg, stopping in between.
            self.robot_trip_s, self.robot_trip_m = self._robot_trip_on_grid(n_places)
        else:
            home = self._home
            robot = jax.jit(lambda place: self.sim.round_trip(
                home, jnp.int32(room_lib.ROBOT), place, jnp.float32(self.robot_speed)))
            trips = [jax.device_get(robot(jnp.int32(p))) for p in range(n_places)]
            self.robot_trip_s = np.array([float(t.duration_s) for t in trips])
            self.robot_trip_m = np.array([float(t.path_length) for t in trips])
        # Tail lengths of every leg, for the controller's speed profile.
        legs, n_legs = np.asarray(self.sim.legs), np.asarray(self.sim.n_legs)
        tails = np.zeros(legs.shape[:-1], np.float32)
        for idx in np.ndindex(*legs.shape[:3]):
            tails[idx] = np.asarray(mjx_trip.tail_lengths(jnp.asarray(legs[idx]), jnp.int32(n_legs[idx])))
        self.legs, self.n_legs, self.tails = self.sim.legs, self.sim.n_legs, jnp.asarray(tails)

    def _robot_trip_on_grid(self, n_places: int) -> tuple[np.ndarray, np.ndarray]:
        """(seconds, metres) of the robot's round trip per place from home, as the engine steps it.

        Seconds: whole control periods per leg (the robot stopped on arrival)
        plus ``GRID_MARGIN_PERIODS`` per leg: a leg starts where the last one
        stopped, up to ``ARRIVE_TOL_M`` off the stand point, which moves its
        arrival by about a period either way; the placement's wait at home
        absorbs an early arrival, a late one would lengthen the action.
        """
        a = room_lib.ROBOT
        cap = jnp.float32(min(self.robot_speed, float(self.ctrl_max[a])))

        @jax.jit
        def leg(data, place, which):
            t = mjx_trip.trip(self.mx, data, self.sim.legs[a, place, which], self.sim.n_legs[a, place, which], cap,
                              self.params[a])
            periods = jnp.ceil(t.duration_s / self.period - 1e-3) + GRID_MARGIN_PERIODS
            return t.data.replace(qvel=jnp.zeros_like(t.data.qvel)), periods, t.path_length

        secs, metres = [], []
        for p in range(n_places):
            data, n_out, m_out = leg(self._home, jnp.int32(p), jnp.int32(OUTBOUND))
            _, n_back, m_back = leg(data, jnp.int32(p), jnp.int32(BACK))
            secs.append(float(n_out + n_back) * self.period)
            metres.append(float(m_out + m_back))
        return np.array(secs), np.array(metres)

    # ------------------------------------------------------------ time grid
    def ticks(self, seconds) -> jax.Array:
        """Control periods nearest to ``seconds`` (>= 0)."""
        return jnp.maximum(jnp.round(jnp.asarray(seconds, jnp.float32) / self.period), 0).astype(jnp.int32)

    def time_of(self, tick) -> jax.Array:
        return tick.astype(jnp.float32) * jnp.float32(self.period)

    # ------------------------------------------------------- action set-up
    def human_place_of(self, spot, color):
        """The place index of a human action: its table by color (kitting), the spot's workspace (sim2022)."""
        if self.sim2022:
            return self.human_place_spot[jnp.maximum(spot, 0)]
        return self.human_place[jnp.maximum(color, 0)]

    def human_handle_s(self, speed, key):
        """Handling dwell (picking, scanning, placing) of a physical human action."""
        return self._noisy(self.d_handle / speed, key)

    def robot_plan(self, act, spot, key):
        """(place, action time, dwell at the place, dwell at home) of a robot action, in seconds.

        Places: the kitting room's table by the spot's color, or the conveyor
        for a return; sim2022: the spot's workspace either way (no dwell at home).

        The dwell away from SA is the action time less the SA dwell and the
        simulated round trip from the stand point (``robot_trip_s``), so that
        the robot keeps the action times of ``robot.durations``. The stepped
        trip differs from that estimate by a few control periods (a trip
        starts up to 5 cm off its stand point, arrival falls on the grid);
        the engine lets the dwell at SA of a placement end at the nominal end
        of the action, so placements keep their times exactly.
        """
        d = super().robot_timing(act, spot, key)[0]
        s = jnp.maximum(spot, 0)
        ret = act == task.R_RETURN
        place = jnp.where(ret, self.robot_return_place[s], self.robot_place_spot[s])
        sa = jnp.minimum(self.sa_dwell, d)
        away = jnp.maximum(d - sa - jnp.asarray(self.robot_trip_s, jnp.float32)[place], 0.0)
        return place, d, away, sa

    def human_cap(self, speed):
        return jnp.minimum(speed, self.ctrl_max[room_lib.HUMAN])

    def robot_cap(self):
        return jnp.float32(min(self.robot_speed, float(self.ctrl_max[room_lib.ROBOT])))

    # -------------------------------------------------------------- physics
    def positions(self, qpos):
        """(2, 2) xy of human and robot."""
        return qpos[self.qpos_adr]

    def clearance(self, qpos):
        p = self.positions(qpos)
        return mjx_trip.clearance(p[0], p[1], self.radius[0], self.radius[1])

    def robot_sa_distance(self, qpos):
        """The robot's distance from its home stand point (SA; sim2022: T): the light is on below ``zone``."""
        return jnp.linalg.norm(self.positions(qpos)[room_lib.ROBOT] - self.robot_sa)

    def zone_entry_fraction(self, r0, r1):
        """When in a period the robot, going from distance ``r0`` to ``r1`` of its SA stand, entered the zone."""
        return mjx_trip.crossing_fraction(r0, r1, self.zone)

    def control_step(self, qpos, qvel, walk, place, leg, k, cap):
        """One control period of both agents.

        ``walk`` (2,) bool: which agents follow a leg (the others get a zero
        command and, being at rest, stay put); ``place``, ``leg``, ``k`` (2,)
        int: the leg of ``legs[agent, place, leg]`` and its current waypoint;
        ``cap`` (2,) speed caps. Returns (qpos, qvel, k, arrived (2,), speed (2,),
        arrive_frac (2,): when in the period each agent crossed its arrival radius,
        by ``mjx_trip.crossing_fraction``; meaningful where ``arrived``).
        """
        data = self._home.replace(qpos=qpos, qvel=qvel, ctrl=jnp.zeros_like(self._home.ctrl))
        wps, ns, new_k = [], [], []
        for a in (room_lib.HUMAN, room_lib.ROBOT):
            wp = self.legs[a, place[a], leg[a]]
            n = self.n_legs[a, place[a], leg[a]]
            tail = self.tails[a, place[a], leg[a]]
            moved, ka = mjx_trip.control(data, wp, n, tail, k[a], cap[a], self.params[a])
            ctrl = jnp.where(walk[a], moved.ctrl, data.ctrl)
            data = data.replace(ctrl=ctrl)
            wps.append((wp, n))
            new_k.append(jnp.where(walk[a], ka, k[a]))
        before = [mjx_trip._to_last(data, wps[a][0], wps[a][1], self.params[a]) for a in (0, 1)]
        data = mjx.step(self.mx, data)
        arrived = jnp.stack([
            walk[a] & mjx_trip._arrived(data, wps[a][0], wps[a][1], new_k[a], self.params[a]) for a in (0, 1)])
        speed = jnp.stack([mjx_trip.agent_speed(data, self.params[a]) for a in (0, 1)])
        frac = jnp.stack([
            mjx_trip.crossing_fraction(before[a], mjx_trip._to_last(data, wps[a][0], wps[a][1], self.params[a]),
                                       self.params[a].arrive_tol) for a in (0, 1)])
        return data.qpos, data.qvel, jnp.stack(new_k), arrived, speed, frac

    def stop(self, qvel, agent_mask):
        """``qvel`` with the agents in ``agent_mask`` (2,) at rest (an agent stops at its stand point)."""
        m = jnp.zeros(qvel.shape, bool).at[self.qvel_adr.reshape(-1)].set(jnp.repeat(agent_mask, 2))
        return jnp.where(m, 0.0, qvel)


def _check_sim2022_scene(room, scenario) -> None:
    """The scene's stand points must give the scenario's round trips (``scenario.sim2022`` geometry)."""
    ws = np.arange(task.N_SPOTS) // task.SPOTS_PER_WORKSPACE
    want = {
        room_lib.HUMAN: np.asarray(scenario.human_trip_sc, float)[:, 0],
        room_lib.ROBOT: np.asarray(scenario.robot_trip_spot_m, float),
    }
    for agent, trips in want.items():
        for w, place in enumerate(room.places[agent]):
            have = room.round_trip_m(agent, place)
            need = float(trips[ws == w][0])
            if abs(have - need) > ROUND_TRIP_TOL_M:
                raise ValueError(
                    f"dynamics=mjx with scenario=sim2022: the scene {room_lib.SIM2022_SCENE_PATH.name} gives the "
                    f"{room_lib.AGENTS[agent]}'s round trip to {place} as {have:.3f} m, the scenario "
                    f"(scenario.sim2022 points x m_per_px) {need:.3f} m; the scene has the default geometry only")
