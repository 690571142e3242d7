"""MuJoCo dynamics: both agents stepped in MJX inside the batch's jitted round loop.

The room (``hrcsim/assets/room.xml``) has the human and the robot base on
planar joints with velocity actuators. Each episode's ``MjxState`` (its
``EpisodeState.phys``) holds both agents' qpos and qvel, a tick counter and
per agent the phase of its current action; ``round_loop`` advances a batch
by the engine's decisions and events and, in between, by ``_physics``: one
control period when an agent walks (``control_step``: one controller update
and one ``mjx.step`` of the stripped 3-body model, whose timestep is the
control period ``dynamics.control_period_s``), or a jump to the end of the
next dwell (handling, picking, placing, the tablet: nothing moves). Every
timer is an integer number of control periods, so all of an episode's events
fall on one time grid. Action times are the scenario's (``times``): the
stepped agents are held to them (docs/mjx.md).

Two worlds (``scenario.name``), two scenes. The kitting room
(``room.xml``): home is the shared area SA, the human fetches from HT1/HT2
and the robot from RT1/RT2 by the block's color, a returned block goes to the
conveyor, and the red light is on while the busy robot is within
``dynamics.red_light_zone_m`` of its SA stand. The 2022 simulation world
(``sim2022.xml``, the 2022 geometry (visualhci.py:247-319, main.py:44-45)): home is each agent's table T, every trip goes
to the stand point of the spot's workspace W1..W4 (placing and returning a
wrong block alike), the robot drives at ``scenario.robot_speed_mps`` and
dwells at the workspace for what its action time leaves (no SA dwell), and
the same rule becomes the table exclusion: the human cannot arrive at T
while the busy robot is within ``scenario.table_zone_m`` of its own T. The
phase names (SA, table) read home and place there.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

from hrcsim.dynamics import base, mjx_trip
from hrcsim.dynamics import room as room_lib
from hrcsim.dynamics.times import ActionTimes
from hrcsim.model import state as state_lib
from hrcsim.model import task
from hrcsim.model.state import INF, R_BUSY, R_IDLE, R_WAIT_FIRST

HUMAN_TABLE_INDEX = {"HT1": 0, "HT2": 1}
ROBOT_PLACE_INDEX = {"RT1": 0, "RT2": 1, "conveyor": 2}
OUTBOUND, BACK = 0, 1  # leg index of a round trip (SA -> place, place -> SA)
# sim2022: periods per leg by which the robot's dwell away is shortened (its trip may start off the stand).
GRID_MARGIN_PERIODS = 1
ROUND_TRIP_TOL_M = 1e-3  # sim2022: the scene's round trips must be the scenario's (pixels x m_per_px)

# Phases of an agent's current action (``MjxState.h_ph`` / ``r_ph``).
PH_NONE = 0
HP_TABLET = 1  # assigning / rejecting on the tablet (a dwell)
HP_OUT = 2  # walking SA -> table
HP_HANDLE = 3  # picking and scanning at the table (a dwell)
HP_BACK = 4  # walking table -> SA
HP_AT_SA = 5  # at SA, waiting for the red light to go off
HP_READY = 6  # the action ends now (h_end = t)
RP_PRE = 1  # returning: removing the wrong block at SA (a dwell)
RP_OUT = 2  # driving SA -> table / conveyor
RP_AWAY = 3  # picking at the table / dropping at the conveyor (a dwell)
RP_BACK = 4  # driving back to SA
RP_POST = 5  # placing at SA (a dwell)
RP_READY = 6  # the action ends now (r_end = t)
NO_TICK = np.iinfo(np.int32).max  # no dwell ends

# What an episode does in an iteration of the round loop (``_kind``).
DO_DECIDE = 0  # a human decision (the engine's step)
DO_EVENT = 1  # an action completes, or the episode ends (the engine's step)
DO_PHYSICS = 2  # a control period, or a jump to the next dwell's end (``_physics``)


class MjxState(NamedTuple):
    """The mjx backend's part of an episode's state: the agents, their phases, what was measured."""

    tick: jax.Array  # control periods since the start; t = tick * period
    qpos: jax.Array  # (4,) human xy, robot xy
    qvel: jax.Array  # (4,)
    h_ph: jax.Array  # human phase (HP_*)
    h_place: jax.Array  # 0 HT1, 1 HT2 (sim2022: the workspace)
    h_k: jax.Array  # waypoint index in the current leg
    h_timer: jax.Array  # tick at which the current dwell ends
    h_dwell: jax.Array  # ticks of the handling dwell of the current action
    r_ph: jax.Array  # robot phase (RP_*)
    r_place: jax.Array  # 0 RT1, 1 RT2, 2 conveyor (sim2022: the workspace)
    r_k: jax.Array
    r_timer: jax.Array
    r_dwell: jax.Array  # ticks of the dwell away from SA
    r_end_tick: jax.Array  # nominal end of the action (a placement ends then)
    h_robot_dist: jax.Array  # the robot's distance from its SA stand when the human last got to act at SA
    min_clear: jax.Array  # smallest human-robot clearance over every step (m)
    h_vmax: jax.Array  # largest speed over every step (m/s)
    r_vmax: jax.Array
    red_margin: jax.Array  # smallest distance of the busy robot from its SA stand at a human place/remove
    n_steps: jax.Array  # physics steps taken


class Trace(NamedTuple):
    """Per-step record of a few episodes' agents (``MjxDynamics.round_loop_traced``); leading axis: episode.

    Record ``i < n`` of an episode is its state after its ``i``-th physics
    operation of this stretch: a control period of ``mjx.step`` or a jump to
    a dwell's end (nothing moves during a jump).
    """

    t: jax.Array  # (B, N) sim time (s)
    qpos: jax.Array  # (B, N, 4) human xy, robot xy (the MJX qpos)
    h_ph: jax.Array  # (B, N) human phase (HP_*)
    r_ph: jax.Array  # (B, N) robot phase (RP_*)
    n: jax.Array  # (B,) records filled

    @staticmethod
    def empty(batch: int, capacity: int, nq: int = 4) -> "Trace":
        """No records yet, room for ``capacity`` per episode."""
        return Trace(t=jnp.zeros((batch, capacity), jnp.float32), qpos=jnp.zeros((batch, capacity, nq), jnp.float32),
                     h_ph=jnp.zeros((batch, capacity), jnp.int32), r_ph=jnp.zeros((batch, capacity), jnp.int32),
                     n=jnp.zeros((batch,), jnp.int32))

    def record(self, mask, t, phys: MjxState) -> "Trace":
        """Append (t, qpos, phases) for the episodes in ``mask`` (B,) (the others keep their records)."""
        rows = jnp.arange(self.n.shape[0])
        i = jnp.minimum(self.n, self.t.shape[1] - 1)

        def put(buf, x):
            return buf.at[rows, i].set(jnp.where(mask.reshape(mask.shape + (1,) * (x.ndim - 1)), x, buf[rows, i]))

        return Trace(t=put(self.t, t), qpos=put(self.qpos, phys.qpos), h_ph=put(self.h_ph, phys.h_ph),
                     r_ph=put(self.r_ph, phys.r_ph), n=self.n + mask.astype(jnp.int32))


class MjxDynamics(base.Dynamics):
    name = "mjx"

    def __init__(self, scenario, human_cfg, robot_cfg, dynamics_cfg):
        plan_time = float(robot_cfg.plan_time_s)
        if plan_time > 0:
            raise ValueError(f"robot.plan_time_s={plan_time!r}: allowed with dynamics=mjx: 0 (event only)")
        self.world = str(scenario.world)
        room = room_lib.load_world(self.world)
        self.times = ActionTimes(scenario, human_cfg, dynamics_cfg)
        self.colors = jnp.asarray(scenario.colors)
        self.sa_dwell = float(robot_cfg.sa_dwell_s)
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
        # Physics operations per burst of the round loop (speed only: results do not depend on it).
        self.steps_per_iteration = int(dynamics_cfg.steps_per_iteration)
        # The model step is the control period: one control per mjx.step.
        room.sim_model.opt.timestep = self.period
        room.model.opt.timestep = self.period
        self.sim = mjx_trip.TripSim(room)
        self.mx = self.sim.mx
        self._home = self.sim.home()
        self.home_qpos = jnp.asarray(self._home.qpos, jnp.float32)
        self.home_qvel = jnp.zeros_like(self._home.qvel)
        self.params = self.sim.params  # per agent TripParams
        self.qpos_adr = jnp.asarray(room.qpos_adr)
        self.qvel_adr = jnp.asarray(room.qvel_adr)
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
            # count the trip as ``_physics`` steps it, whole periods per leg, stopping in between.
            self.robot_trip_s = self._robot_trip_on_grid(n_places)
        else:
            home = self._home
            robot = jax.jit(lambda place: self.sim.round_trip(
                home, jnp.int32(room_lib.ROBOT), place, jnp.float32(self.robot_speed)))
            trips = [jax.device_get(robot(jnp.int32(p))) for p in range(n_places)]
            self.robot_trip_s = np.array([float(t.duration_s) for t in trips])
        # Tail lengths of every leg, for the controller's speed profile.
        legs, n_legs = np.asarray(self.sim.legs), np.asarray(self.sim.n_legs)
        tails = np.zeros(legs.shape[:-1], np.float32)
        for idx in np.ndindex(*legs.shape[:3]):
            tails[idx] = np.asarray(mjx_trip.tail_lengths(jnp.asarray(legs[idx]), jnp.int32(n_legs[idx])))
        self.legs, self.n_legs, self.tails = self.sim.legs, self.sim.n_legs, jnp.asarray(tails)

    def _robot_trip_on_grid(self, n_places: int) -> np.ndarray:
        """Seconds of the robot's round trip per place from home, as ``_physics`` steps it.

        Whole control periods per leg (the robot stopped on arrival)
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
            return t.data.replace(qvel=jnp.zeros_like(t.data.qvel)), periods

        secs = []
        for p in range(n_places):
            data, n_out = leg(self._home, jnp.int32(p), jnp.int32(OUTBOUND))
            _, n_back = leg(data, jnp.int32(p), jnp.int32(BACK))
            secs.append(float(n_out + n_back) * self.period)
        return np.array(secs)

    # ------------------------------------------------------------- host side
    def episode_data(self, speed: np.ndarray) -> np.ndarray:
        """(B, 0): the stepped agents need no per-episode data beyond the human's speed."""
        return np.zeros((len(speed), 0), np.float32)

    def measures(self, phys: MjxState) -> base.Measures:
        return base.Measures(
            min_clearance_m=np.asarray(phys.min_clear, float),
            human_max_speed_mps=np.asarray(phys.h_vmax, float),
            robot_max_speed_mps=np.asarray(phys.r_vmax, float),
            red_light_margin_m=np.asarray(phys.red_margin, float),
            n_physics_steps=np.asarray(phys.n_steps),
        )

    # ------------------------------------------------------ the interface
    def init_state(self) -> MjxState:
        """Both agents at rest at home, no phases, nothing measured yet (the red-light margin infinite)."""
        z = jnp.int32(0)
        still = jnp.float32(0.0)
        return MjxState(
            tick=z, qpos=self.home_qpos, qvel=self.home_qvel,
            h_ph=z, h_place=z, h_k=z, h_timer=z, h_dwell=z,
            r_ph=z, r_place=z, r_k=z, r_timer=z, r_dwell=z, r_end_tick=z,
            h_robot_dist=INF, min_clear=self.clearance(self.home_qpos), h_vmax=still, r_vmax=still,
            red_margin=INF, n_steps=z,
        )

    def human_starts(self, ep, s, act, spot, color, key):
        """The first phase, the place and the dwells of the human's action; it ends when its phases are
        over (``_physics``), a tablet action of under half a period at once."""
        p = s.phys
        speed = ep.human.speed
        dur = self.times.human_s(speed, act, spot, color, key)
        walks = task.human_walks(act)
        tablet = (act == task.H_ASSIGN) | (act == task.H_REJECT)
        h_ph = jnp.select([walks, tablet & (self.ticks(dur) > 0), tablet], [HP_OUT, HP_TABLET, HP_READY],
                          PH_NONE).astype(jnp.int32)
        phys = p._replace(
            h_ph=h_ph,
            h_place=self.human_place_of(spot, color),
            h_k=jnp.int32(0),
            h_timer=p.tick + self.ticks(dur),  # used by the tablet phase
            h_dwell=self.ticks(self.times.handle_s(speed, key)),
        )
        end = jnp.where(h_ph == HP_READY, s.t, INF)
        return phys, base.HumanStart(told_s=dur, end=end, travel_m=jnp.float32(0.0))

    def human_yields(self, s, th, tr):
        """Never: who has the shared area was settled by the crossing times inside the period (``_physics``)."""
        return jnp.bool_(False)

    def red_light(self, s, t):
        """Off: the stepped human waited at the light before its action became due (``_physics``)."""
        return jnp.bool_(False), INF

    def after_event(self, s, ev):
        """Finished actions leave their phases; the red-light margin takes the robot's distance from
        SA at a human place/remove (the check of the rule itself)."""
        p = s.phys
        busy = s.r_phase == R_BUSY
        return p._replace(
            h_ph=jnp.where(ev.human_done, PH_NONE, p.h_ph),
            r_ph=jnp.where(ev.robot_done, PH_NONE, p.r_ph),
            red_margin=jnp.where(ev.human_used_sa & busy, jnp.minimum(p.red_margin, p.h_robot_dist), p.red_margin),
        )

    def robot_starts(self, ep, s, act, spot, key):
        """The first phase, the place and the dwells of the robot's action; its end, its stays in the
        zone and its travel are taken as it is stepped (``_physics``)."""
        p = s.phys
        place, d_nominal, away, sa = self.robot_plan(act, spot, key)
        ret = act == task.R_RETURN
        sa_ticks = self.ticks(sa)
        phys = p._replace(
            r_ph=jnp.where(ret & (sa_ticks > 0), RP_PRE, RP_OUT).astype(jnp.int32),
            r_place=place.astype(jnp.int32),
            r_k=jnp.int32(0),
            r_timer=p.tick + sa_ticks,
            r_dwell=self.ticks(away),
            r_end_tick=p.tick + self.ticks(d_nominal),
        )
        start = base.RobotStart(
            end=INF,
            sa_start=jnp.where(ret, s.t, INF),  # a return starts at SA; a placement's stay is measured
            sa_end=INF,
            pass_start=jnp.where(ret, INF, s.t),  # a placement drives off through the zone now
            pass_end=INF,
            travel_m=jnp.float32(0.0),
        )
        return phys, start

    def round_loop(self, steps, ep, s):
        """The batch loop: bursts of physics, then one decision pass and one event pass.

        Each episode repeatedly does one of: a human decision, an event (an
        action ends), or physics (one control period, or a skip to the end of
        the next dwell), as ``_kind`` says. An outer iteration is a burst of
        up to ``steps_per_iteration`` physics operations (for the episodes
        that need physics; the others wait, masked), then one decision pass
        and one event pass for the episodes that need them. Each pass runs
        only if some episode of the batch needs it (a batch-level
        ``lax.cond`` or loop condition: a real branch); inside a pass every
        episode computes it and those that did not ask keep their state. The
        sequence of operations of an episode, and so its result, does not
        depend on the burst length or the batch.
        """
        return self._round_loop(steps, ep, s, None)

    def round_loop_traced(self, steps, ep, s, trace: "Trace"):
        """``round_loop`` that also records every physics operation's time and positions into ``trace``.

        For the few episodes a picture is made of (``hrcsim render``), not for
        a batch run: the same operations in the same order (so the same
        episode), plus one record per physics operation of each episode. It
        returns ``(state, trace)`` early, with episodes still running, when
        ``trace`` has fewer than ``steps_per_iteration`` free records; the
        caller empties the trace (``Trace.empty``) and calls again, which goes
        on where it stopped (the operations do not depend on where a loop
        iteration ends).
        """
        return self._round_loop(steps, ep, s, trace)

    def _round_loop(self, steps, ep, s, trace):
        """``round_loop``; with a ``trace`` (a static choice: the batch path never builds one) also recording."""
        kind = jax.vmap(self._kind)
        burst = self.steps_per_iteration
        physics = jax.vmap(lambda ep, s: self._physics(ep, s, steps.timeout_s))
        decide, event = jax.vmap(steps.decide), jax.vmap(steps.event)
        active = jax.vmap(state_lib.running)

        def needs(s, k):
            return active(s) & (kind(s) == k)

        def masked(fn, k):
            def run(s):
                m = needs(s, k)
                return jax.lax.cond(m.any(), lambda s: base.select_episodes(m, fn(ep, s), s), lambda s: s, s)
            return run

        if trace is None:
            def burst_cond(c):
                j, s = c
                return (j < burst) & needs(s, DO_PHYSICS).any()

            def burst_body(c):
                j, s = c
                m = needs(s, DO_PHYSICS)
                return j + 1, base.select_episodes(m, physics(ep, s), s)

            def body(s):
                _, s = jax.lax.while_loop(burst_cond, burst_body, (jnp.int32(0), s))
                s = masked(decide, DO_DECIDE)(s)
                return masked(event, DO_EVENT)(s)

            return jax.lax.while_loop(lambda s: active(s).any(), body, s)

        room_left = trace.t.shape[1] - burst

        def burst_cond_t(c):
            j, s, _ = c
            return (j < burst) & needs(s, DO_PHYSICS).any()

        def burst_body_t(c):
            j, s, tr = c
            m = needs(s, DO_PHYSICS)
            s = base.select_episodes(m, physics(ep, s), s)
            return j + 1, s, tr.record(m, s.t, s.phys)

        def body_t(c):
            s, tr = c
            _, s, tr = jax.lax.while_loop(burst_cond_t, burst_body_t, (jnp.int32(0), s, tr))
            s = masked(decide, DO_DECIDE)(s)
            return masked(event, DO_EVENT)(s), tr

        def cond_t(c):
            s, tr = c
            return active(s).any() & (tr.n.max() <= room_left)

        return jax.lax.while_loop(cond_t, body_t, (s, trace))

    # ------------------------------------------------------- one episode
    def _kind(self, s) -> jax.Array:
        """What an episode does this iteration: DO_DECIDE, DO_EVENT or DO_PHYSICS."""
        p = s.phys
        th, tr = state_lib.action_ends(s)
        due = jnp.minimum(th, tr) <= s.t
        # Nothing in progress: the event step ends the episode as stuck.
        idle = (p.h_ph == PH_NONE) & ~((s.r_phase == R_BUSY) & (p.r_ph != PH_NONE))
        return jnp.where(state_lib.human_decides(s), DO_DECIDE, jnp.where(due | idle, DO_EVENT, DO_PHYSICS))

    def _physics(self, ep, s, timeout_s):
        """Advance one episode's agents: one control period if one walks, else to the next dwell end.

        Then apply what happened: arrivals start dwells, ended dwells start
        legs, a human back at SA places or removes unless the busy robot is
        inside its SA zone (then it waits, re-checking every period; if both got
        there in the same period, whoever crossed first inside it), and an
        action whose phases are over is marked due (``h_end`` / ``r_end`` =
        t) for the engine's event step.
        """
        p = s.phys
        busy = s.r_phase == R_BUSY
        h_walk = (p.h_ph == HP_OUT) | (p.h_ph == HP_BACK)
        r_walk = busy & ((p.r_ph == RP_OUT) | (p.r_ph == RP_BACK))
        moving = h_walk | r_walk
        h_timed = (p.h_ph == HP_TABLET) | (p.h_ph == HP_HANDLE)
        r_timed = busy & ((p.r_ph == RP_PRE) | (p.r_ph == RP_AWAY) | (p.r_ph == RP_POST))
        nxt = jnp.minimum(jnp.where(h_timed, p.h_timer, NO_TICK), jnp.where(r_timed, p.r_timer, NO_TICK))
        skip_to = jnp.where(nxt == NO_TICK, p.tick, jnp.maximum(nxt, p.tick))
        tick = jnp.where(moving, p.tick + 1, skip_to)
        t_new = self.time_of(tick)
        dt = t_new - s.t

        walk = jnp.stack([h_walk, r_walk])
        place = jnp.stack([p.h_place, p.r_place])
        leg = jnp.stack([jnp.where(p.h_ph == HP_BACK, BACK, OUTBOUND), jnp.where(p.r_ph == RP_BACK, BACK, OUTBOUND)])
        cap = jnp.stack([self.human_cap(ep.human.speed), self.robot_cap()])
        qpos1, qvel1, k1, arrived, speed, frac = self.control_step(p.qpos, p.qvel, walk, place, leg,
                                                                   jnp.stack([p.h_k, p.r_k]), cap)
        qpos = jnp.where(moving, qpos1, p.qpos)
        qvel = jnp.where(moving, self.stop(qvel1, arrived), p.qvel)
        arrived = arrived & moving
        moved = jnp.linalg.norm((qpos - p.qpos)[self.qpos_adr], axis=-1)

        # Human.
        h_ph = p.h_ph
        h_timer = p.h_timer
        h_out_arr = (h_ph == HP_OUT) & arrived[0]
        h_ph = jnp.where(h_out_arr, jnp.where(p.h_dwell > 0, HP_HANDLE, HP_BACK), h_ph)  # no dwell: turn back
        h_timer = jnp.where(h_out_arr, tick + p.h_dwell, h_timer)
        h_back_arr = (p.h_ph == HP_BACK) & arrived[0]
        h_ph = jnp.where(h_back_arr, HP_AT_SA, h_ph)
        h_due = (h_ph == p.h_ph) & h_timed & (p.h_timer <= tick)
        h_ph = jnp.where(h_due & (p.h_ph == HP_HANDLE), HP_BACK, h_ph)
        h_ph = jnp.where(h_due & (p.h_ph == HP_TABLET), HP_READY, h_ph)
        r0, r1 = self.robot_sa_distance(p.qpos), self.robot_sa_distance(qpos)
        in0, in1 = r0 < self.zone, r1 < self.zone  # the robot inside its red-light zone
        # The human reached SA and the robot entered its zone in the same period: whoever
        # crossed first, by the crossing times inside the period, has the shared area.
        h_first = h_back_arr & busy & ~in0 & in1 & (frac[0] < self.zone_entry_fraction(r0, r1))
        go = (h_ph == HP_AT_SA) & (~(busy & in1) | h_first)
        h_ph = jnp.where(go, HP_READY, h_ph)
        h_robot_dist = jnp.where(go, jnp.where(h_first, r0 + frac[0] * (r1 - r0), r1), p.h_robot_dist)
        h_k = jnp.where(h_out_arr | (h_due & (p.h_ph == HP_HANDLE)), 0, jnp.where(h_walk, k1[0], p.h_k))

        # Robot.
        ret = s.r_act == task.R_RETURN
        r_ph = p.r_ph
        r_timer = p.r_timer
        r_out_arr = (r_ph == RP_OUT) & arrived[1]
        r_back_arr = (r_ph == RP_BACK) & arrived[1]
        r_ph = jnp.where(r_out_arr, RP_AWAY, r_ph)
        r_timer = jnp.where(r_out_arr, tick + p.r_dwell, r_timer)
        r_ph = jnp.where(r_back_arr, jnp.where(ret | (p.r_end_tick <= tick), RP_READY, RP_POST), r_ph)
        # Placing at SA ends at the action's nominal end (the dwell absorbs the stepped travel's deviation).
        r_timer = jnp.where(r_back_arr, jnp.maximum(p.r_end_tick, tick), r_timer)
        r_due = (r_ph == p.r_ph) & r_timed & (p.r_timer <= tick)
        r_ph = jnp.where(r_due & (p.r_ph == RP_PRE), RP_OUT, r_ph)
        r_ph = jnp.where(r_due & (p.r_ph == RP_AWAY), RP_BACK, r_ph)
        r_ph = jnp.where(r_due & (p.r_ph == RP_POST), RP_READY, r_ph)
        r_k = jnp.where(r_out_arr | r_due, 0, jnp.where(r_walk, k1[1], p.r_k))
        r_ready = busy & (r_ph == RP_READY) & (p.r_ph != RP_READY)
        # The robot's stays in its SA zone, from its simulated position.
        leave = busy & in0 & ~in1
        enter = busy & ~in0 & in1
        r_sa_end = jnp.where(leave & ret, t_new, s.r_sa_end)
        r_pass_end = jnp.where(leave & ~ret, t_new, s.r_pass_end)
        r_sa_start = jnp.where(enter & ~ret, t_new, s.r_sa_start)
        r_pass_start = jnp.where(enter & ret, t_new, s.r_pass_start)
        r_sa_end = jnp.where(r_ready & ~ret, t_new, r_sa_end)
        r_pass_end = jnp.where(r_ready & ret, t_new, r_pass_end)

        speed = jnp.where(moving, speed, 0.0)
        phys = p._replace(
            tick=tick,
            qpos=qpos,
            qvel=qvel,
            h_ph=h_ph.astype(jnp.int32),
            h_k=h_k.astype(jnp.int32),
            h_timer=h_timer,
            h_robot_dist=h_robot_dist,
            r_ph=r_ph.astype(jnp.int32),
            r_k=r_k.astype(jnp.int32),
            r_timer=r_timer,
            min_clear=jnp.minimum(p.min_clear, self.clearance(qpos)),
            h_vmax=jnp.maximum(p.h_vmax, speed[0]),
            r_vmax=jnp.maximum(p.r_vmax, speed[1]),
            n_steps=p.n_steps + moving,
        )
        return s._replace(
            t=t_new,
            status=jnp.where(t_new > timeout_s, task.TIMEOUT, s.status).astype(jnp.int32),
            h_end=jnp.where(h_ph == HP_READY, t_new, s.h_end),
            r_end=jnp.where(r_ready, t_new, s.r_end),
            r_sa_start=r_sa_start,
            r_sa_end=r_sa_end,
            r_pass_start=r_pass_start,
            r_pass_end=r_pass_end,
            h_idle=s.h_idle + jnp.where(s.h_act == task.H_NONE, dt, 0.0),
            r_idle=s.r_idle + jnp.where((s.r_phase == R_IDLE) | (s.r_phase == R_WAIT_FIRST), dt, 0.0),
            h_red_wait=s.h_red_wait + jnp.where(p.h_ph == HP_AT_SA, dt, 0.0),
            h_travel=s.h_travel + moved[0],
            r_travel=s.r_travel + moved[1],
            phys=phys,
        )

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

    def robot_plan(self, act, spot, key):
        """(place, action time, dwell at the place, dwell at home) of a robot action, in seconds.

        Places: the kitting room's table by the spot's color, or the conveyor
        for a return; sim2022: the spot's workspace either way (no dwell at home).

        The dwell away from SA is the action time less the SA dwell and the
        simulated round trip from the stand point (``robot_trip_s``), so that
        the robot keeps the action times of ``robot.durations``. The stepped
        trip differs from that estimate by a few control periods (a trip
        starts up to 5 cm off its stand point, arrival falls on the grid);
        ``_physics`` lets the dwell at SA of a placement end at the nominal end
        of the action, so placements keep their times exactly.
        """
        d = self.times.robot_s(act, spot, key)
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
