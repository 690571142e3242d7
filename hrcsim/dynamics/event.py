"""Event dynamics: action times in closed form, jumping from one event to the next.

Actions last the scenario's times (``times.ActionTimes``: nominal, or noisy
with ``dynamics.duration_noise`` > 0); nothing moves in between, and an
episode's round loop is a ``while_loop`` of the engine's decide and event
steps.

``dynamics.kinematics`` says how the agents move between those times:

* ``room`` (default): as the MJX room's servo-driven agents do, in closed
  form (``kinematics``): each human walk adds the two legs' start-up and
  approach transient to its time (the planner is still told the nominal
  time), and the red light is on while the busy robot would be within
  ``dynamics.red_light_zone_m`` of its SA stand point: driving off at the
  start of an action, its SA dwell, and arriving back. This is what keeps the
  event and mjx tables consistent (docs/model.md).
* ``nominal``: the planner's nominal times exactly, the light on only during
  the robot's SA dwell.

In the 2022 simulation world (``scenario.name=sim2022``) the robot's home is
its table and the human's is its own table beside it: the human cannot get
back to its table while the busy robot is near its own (the table
exclusion, the 2022 geometry (visualhci.py:247-319, main.py:44-45)). The same red-light intervals carry that rule: the
robot is near its table for ``scenario.robot_zone_s`` at the start and at
the end of each trip (no dwell there), with nominal times otherwise.

With ``robot.plan_time_s`` > 0 (the 2022 geometry, visualhci.py:247-319, main.py:44-45, event only) the robot plans in
simulated time: it stands at home that long before each action.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from hrcsim.dynamics import base, kinematics
from hrcsim.dynamics import room as room_lib
from hrcsim.dynamics.times import ActionTimes
from hrcsim.model import task
from hrcsim.model import state as state_lib
from hrcsim.model.state import R_BUSY

LAG = 0  # column of ``episode_data`` with the walking transient of a round trip


class EventState(NamedTuple):
    """The event backend's part of an episode's state."""

    h_at_light: jax.Array  # bool: the human is back at SA, waiting for the red light to go off


class EventDynamics(base.Dynamics):
    name = "event"

    def __init__(self, scenario, human_cfg, robot_cfg, dynamics_cfg):
        self.times = ActionTimes(scenario, human_cfg, dynamics_cfg)
        self.human_trip_sc = self.times.human_trip_sc
        self.robot_trip_spot = jnp.asarray(scenario.robot_trip_spot_m, jnp.float32)
        self.robot_return_trip = jnp.asarray(scenario.robot_return_trip_m, jnp.float32)
        self.sa_dwell = float(robot_cfg.sa_dwell_s)
        self.plan_time = float(robot_cfg.plan_time_s)
        self.kinematics = str(dynamics_cfg.kinematics)
        if self.kinematics not in kinematics.MODES:
            raise ValueError(f"dynamics.kinematics={self.kinematics!r}: allowed: {list(kinematics.MODES)}")
        # Seconds the busy robot is in its red-light zone when driving off / arriving (room kinematics).
        self.zone_leave_s = self.zone_approach_s = 0.0
        self.human_tau = self.human_cap_mps = 0.0
        self.table_zone = None
        if scenario.robot_zone_s is not None:  # sim2022: the table exclusion, nominal motion
            self.table_zone = jnp.asarray(scenario.robot_zone_s, jnp.float32)
            self.sa_dwell = 0.0
            self.kinematics = "nominal"  # The 2022 world has no servo transients
        elif self.kinematics == "room":
            room = room_lib.load()
            self.human_tau = float(room.tau[room_lib.HUMAN])
            self.human_cap_mps = float(room.ctrl_max[room_lib.HUMAN])
            tau_r = float(room.tau[room_lib.ROBOT])
            v_r = min(float(dynamics_cfg.robot_speed_mps), float(room.ctrl_max[room_lib.ROBOT]))
            zone = float(dynamics_cfg.red_light_zone_m)
            self.zone_leave_s = kinematics.zone_leave_s(zone, v_r, tau_r)
            self.zone_approach_s = kinematics.zone_approach_s(zone, v_r, tau_r)

    # ------------------------------------------------------------- host side
    def episode_data(self, speed: np.ndarray) -> np.ndarray:
        """(B, 1): the walking transient of one round trip at the human's speed (two legs; 0 under
        nominal kinematics). The walks themselves come from the scenario's per-spot trips."""
        v = np.asarray(speed, np.float32)
        lag = np.zeros_like(v)
        if self.kinematics == "room":
            lag = 2.0 * kinematics.leg_lag(np.minimum(v, self.human_cap_mps), self.human_tau).astype(np.float32)
        return lag[:, None]

    def measures(self, phys: EventState) -> base.Measures:
        """Nothing is stepped: NaN measures, no physics steps."""
        shape = np.shape(phys.h_at_light)
        nan = np.full(shape, np.nan)
        return base.Measures(nan, nan, nan, nan, np.zeros(shape, np.int32))

    # ------------------------------------------------- timing of one action
    def human_duration(self, dyn, speed, act, spot, color, key):
        """Nominal seconds of a human action (``ActionTimes.human_s``)."""
        return self.times.human_s(speed, act, spot, color, key)

    def human_lag(self, dyn, act):
        """Seconds a human action lasts beyond ``human_duration`` (the walking transient)."""
        walks = task.human_walks(act)
        return jnp.where(walks, dyn[LAG], 0.0)

    def robot_timing(self, act, spot, key):
        """(duration, start, end of the red light around the manipulation at SA, start, end of the
        other pass through the zone in the action; inf if none), offsets from the action's start."""
        s = jnp.maximum(spot, 0)
        d = self.times.robot_s(act, spot, key)
        ret = act == task.R_RETURN
        if self.table_zone is not None:
            # Near its table when leaving and when coming back: the human cannot reach its own then.
            z = jnp.minimum(self.table_zone[s], 0.5 * d)
            return d, d - z, d, jnp.float32(0.0), z
        dwell = jnp.minimum(self.sa_dwell, d)
        # The manipulation at SA: placing at the end, returning at the start; the light is on
        # from entering the zone to the end of a placement, from the start to leaving it for a return.
        sa_start = jnp.where(ret, 0.0, jnp.maximum(d - dwell - self.zone_approach_s, 0.0))
        sa_end = jnp.where(ret, jnp.minimum(dwell + self.zone_leave_s, d), d)
        # The other pass through the zone: driving off (placing), arriving back (returning).
        if self.kinematics == "room":
            pass_start = jnp.where(ret, jnp.maximum(d - self.zone_approach_s, sa_end), 0.0)
            pass_end = jnp.where(ret, d, jnp.minimum(self.zone_leave_s, sa_start))
        else:
            pass_start = pass_end = jnp.float32(jnp.inf)
        return d, sa_start, sa_end, pass_start, pass_end

    def human_travel(self, act, spot, color):
        """Metres the human walks for an action."""
        physical = task.human_walks(act)
        return jnp.where(physical, self.human_trip_sc[jnp.maximum(spot, 0), jnp.maximum(color, 0)], 0.0)

    def robot_travel(self, act, spot):
        """Metres the robot base travels for an action."""
        s = jnp.maximum(spot, 0)
        trip = jnp.where(act == task.R_RETURN, self.robot_return_trip[s], self.robot_trip_spot[s])
        return jnp.where(act == task.R_NONE, 0.0, trip)

    # ------------------------------------------------------ the interface
    def init_state(self) -> EventState:
        return EventState(h_at_light=jnp.bool_(False))

    def human_starts(self, ep, s, act, spot, color, key):
        dur = self.human_duration(ep.dyn, ep.human.speed, act, spot, color, key)
        start = base.HumanStart(
            told_s=dur,
            end=s.t + dur + self.human_lag(ep.dyn, act),
            travel_m=self.human_travel(act, spot, color),
        )
        return s.phys, start

    def human_yields(self, s, th, tr):
        if self.kinematics != "room":
            return jnp.bool_(False)
        # The light goes off as the robot ends an action at SA; a human waiting for it gives
        # way: the robot's next action (driving off through the zone) starts first.
        return (th == tr) & s.phys.h_at_light

    def red_light(self, s, t):
        in_sa = (s.r_sa_start <= t) & (t < s.r_sa_end)
        on = (s.r_phase == R_BUSY) & (in_sa | ((s.r_pass_start <= t) & (t < s.r_pass_end)))
        return on, jnp.where(in_sa, s.r_sa_end, s.r_pass_end)

    def after_event(self, s, ev):
        at_light = jnp.where(ev.human_held, True, jnp.where(ev.human_done, False, s.phys.h_at_light))
        return EventState(h_at_light=at_light)

    def robot_starts(self, ep, s, act, spot, key):
        dur, sa0, sa1, pass0, pass1 = self.robot_timing(act, spot, key)
        if self.plan_time > 0:
            # Planning in simulated time: the robot stands at home first; a red-light interval
            # that starts with the action starts with the planning.
            d = jnp.float32(self.plan_time)
            dur = dur + d
            sa0, pass0 = (jnp.where(x == 0, 0.0, x + d) for x in (sa0, pass0))
            sa1, pass1 = sa1 + d, pass1 + d
        start = base.RobotStart(
            end=s.t + dur,
            sa_start=s.t + sa0,
            sa_end=s.t + sa1,
            pass_start=s.t + pass0,
            pass_end=s.t + pass1,
            travel_m=self.robot_travel(act, spot),
        )
        return s.phys, start

    def round_loop(self, steps, ep, s):
        """Per episode, a ``while_loop`` of the engine's steps: a decision when the human decides, else the next event."""
        def one(ep, s):
            def step(s):
                return jax.lax.cond(state_lib.human_decides(s), steps.decide, steps.event, ep, s)

            return jax.lax.while_loop(state_lib.running, step, s)

        return jax.vmap(one)(ep, s)
