"""Event dynamics: action times in closed form, jumping from one event to the next.

Human physical actions last (round trip + handling distance) / speed; tablet
actions last their configured times; robot actions last the scenario's
executed robot times. With ``dynamics.duration_noise`` > 0 every duration is
scaled by a random factor (mean 1, that relative sd, floored at
``MIN_NOISE_FACTOR``).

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
exclusion, SPEC §11.2). The same red-light intervals carry that rule: the
robot is near its table for ``scenario.robot_zone_s`` at the start and at
the end of each trip (no dwell there), with nominal times otherwise.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from hrcsim.model import task
from hrcsim.dynamics import kinematics
from hrcsim.dynamics import room as room_lib

MIN_NOISE_FACTOR = 0.1  # keeps a noisy duration positive
LAG = 0  # column of ``episode_data`` with the walking transient of a round trip


class EventDynamics:
    name = "event"
    physical = False  # the engine jumps from event to event (no stepped agents)

    def __init__(self, scenario, human_cfg, robot_cfg, dynamics_cfg, room=None):
        """``room``: the compiled room (``room.load()``), loaded here for room kinematics if not given."""
        self.human_trip_sc = jnp.asarray(scenario.human_trip_sc, jnp.float32)
        self.d_handle = float(scenario.d_handle_m)
        self.colors = jnp.asarray(scenario.colors)
        self.robot_exec = jnp.asarray(scenario.robot_exec_spot, jnp.float32)
        self.robot_return = jnp.asarray(scenario.robot_return_exec_s, jnp.float32)
        self.robot_trip_spot = jnp.asarray(scenario.robot_trip_spot_m, jnp.float32)
        self.robot_return_trip = jnp.asarray(scenario.robot_return_trip_m, jnp.float32)
        factor = scenario.human_exec_factor
        self.human_factor = None if factor is None else jnp.asarray(factor, jnp.float32)
        self.assign_time = float(human_cfg.assign_time_s)
        self.reject_time = float(human_cfg.reject_time_s)
        self.sa_dwell = float(robot_cfg.sa_dwell_s)
        self.noise = float(dynamics_cfg.duration_noise)
        self.kinematics = str(getattr(dynamics_cfg, "kinematics", "room"))
        if self.kinematics not in kinematics.MODES:
            raise ValueError(f"dynamics.kinematics={self.kinematics!r}: allowed: {list(kinematics.MODES)}")
        # Seconds the busy robot is in its red-light zone when driving off / arriving (room kinematics).
        self.zone_leave_s = self.zone_approach_s = 0.0
        self.human_tau = self.human_cap_mps = 0.0
        self.table_zone = None
        if scenario.robot_zone_s is not None and not self.physical:  # sim2022: the table exclusion, nominal motion
            self.table_zone = jnp.asarray(scenario.robot_zone_s, jnp.float32)
            self.sa_dwell = 0.0
            self.kinematics = "nominal"  # the 2022 world has no servo transients
        elif self.kinematics == "room":
            room = room_lib.load() if room is None else room
            self.human_tau = float(room.tau[room_lib.HUMAN])
            self.human_cap_mps = float(room.ctrl_max[room_lib.HUMAN])
            tau_r = float(room.tau[room_lib.ROBOT])
            v_r = min(float(dynamics_cfg.robot_speed_mps), float(room.ctrl_max[room_lib.ROBOT]))
            zone = float(dynamics_cfg.red_light_zone_m)
            self.zone_leave_s = kinematics.zone_leave_s(zone, v_r, tau_r)
            self.zone_approach_s = kinematics.zone_approach_s(zone, v_r, tau_r)

    def _noisy(self, d, key):
        if self.noise == 0.0:
            return d
        f = 1.0 + self.noise * jax.random.normal(key)
        return d * jnp.maximum(f, MIN_NOISE_FACTOR)

    def episode_data(self, speed: np.ndarray) -> np.ndarray:
        """(B, 1): the walking transient of one round trip at the human's speed (two legs; 0 under
        nominal kinematics). The walks themselves come from the scenario's per-spot trips."""
        v = np.asarray(speed, np.float32)
        lag = np.zeros_like(v)
        if self.kinematics == "room":
            lag = 2.0 * kinematics.leg_lag(np.minimum(v, self.human_cap_mps), self.human_tau).astype(np.float32)
        return lag[:, None]

    def human_duration(self, dyn, speed, act, spot, color, key):
        c = jnp.maximum(color, 0)
        walk = self.human_trip_sc[jnp.maximum(spot, 0), c] / speed + self.d_handle / speed
        if self.human_factor is not None:  # sim2022 as_run: the 2022 code's leg times
            walk = walk * self.human_factor[jnp.maximum(spot, 0)]
        d = jnp.select(
            [act == task.H_ASSIGN, act == task.H_REJECT],
            [jnp.float32(self.assign_time), jnp.float32(self.reject_time)],
            walk,
        )
        return self._noisy(d, key)

    def human_lag(self, dyn, act):
        """Seconds a human action lasts beyond ``human_duration`` (the walking transient)."""
        walks = task.human_walks(act)
        return jnp.where(walks, dyn[LAG], 0.0)

    def robot_timing(self, act, spot, key):
        s = jnp.maximum(spot, 0)
        d = jnp.where(act == task.R_RETURN, self.robot_return[s], self.robot_exec[s])
        d = self._noisy(d, key)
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
        physical = task.human_walks(act)
        return jnp.where(physical, self.human_trip_sc[jnp.maximum(spot, 0), jnp.maximum(color, 0)], 0.0)

    def robot_travel(self, act, spot):
        s = jnp.maximum(spot, 0)
        trip = jnp.where(act == task.R_RETURN, self.robot_return_trip[s], self.robot_trip_spot[s])
        return jnp.where(act == task.R_NONE, 0.0, trip)
