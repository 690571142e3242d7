"""MuJoCo dynamics: travel times and the red light from the MJX room scene.

The room (``hrcsim/assets/room.xml``) has the human and the robot base on
planar joints with velocity actuators capped at their speeds. Before a batch
starts, the human's round trips to HT1 and HT2 are simulated in MJX at every
distinct human speed of the batch (one vmapped call), and the robot's trips
to RT1, RT2 and the conveyor once per run. Inside the jitted rounds an
action then lasts its simulated travel plus the nominal handling (human:
d_handle / speed; robot: the rest of its configured action time, picking and
placing), and the red light is on while the simulated robot is inside its
shared-area zone.

Simplification, stated: the paths are fixed and every trip starts at a stand
point, so a trip's duration depends only on the agent, the place and the
speed. hrcsim therefore simulates each distinct trip once instead of
stepping MJX inside the event loop; the two agents' work areas do not
overlap in the default layout (clearance >= 1.2 m by construction).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from hrcsim import task
from hrcsim.dynamics import room as room_lib
from hrcsim.dynamics.event import EventDynamics

HUMAN_TABLE_INDEX = {"HT1": 0, "HT2": 1}
ROBOT_PLACE_INDEX = {"RT1": 0, "RT2": 1, "conveyor": 2}


class MjxDynamics(EventDynamics):
    name = "mjx"

    def __init__(self, scenario, human_cfg, robot_cfg, dynamics_cfg):
        super().__init__(scenario, human_cfg, robot_cfg, dynamics_cfg)
        from hrcsim.dynamics.mjx_trip import TripSim

        self.sim = TripSim()
        home = self.sim.home()
        self._home = home
        robot = jax.jit(
            lambda place: self.sim.round_trip(home, jnp.int32(room_lib.ROBOT), place, jnp.float32(room_lib.ROBOT_SPEED_MPS))
        )
        trips = [jax.device_get(robot(jnp.int32(p))) for p in range(len(ROBOT_PLACE_INDEX))]
        self.robot_trip_s = np.array([float(t.duration_s) for t in trips])
        # Time inside the SA zone at the start (leaving) and at the end (approaching) of a trip.
        self.robot_leave_s = np.array([float(t.leave_s) for t in trips])
        self.robot_approach_s = np.array([float(t.duration_s - t.enter_s) for t in trips])
        self.robot_trip_m = np.array([float(t.path_length) for t in trips])
        far = np.asarray(scenario.robot_far)
        place = np.where(far, ROBOT_PLACE_INDEX["RT2"], ROBOT_PLACE_INDEX["RT1"])  # by color
        self.color_place = jnp.asarray(place)
        self.human_table = np.where(np.asarray(scenario.human_far), HUMAN_TABLE_INDEX["HT2"], HUMAN_TABLE_INDEX["HT1"])
        self._human_trips = jax.jit(
            jax.vmap(
                lambda table, speed: self.sim.round_trip(home, jnp.int32(room_lib.HUMAN), table, speed).duration_s
            )
        )

    def episode_data(self, speed):
        """(B, 4) simulated human round-trip seconds per block color (one MJX trip per distinct speed)."""
        speed = np.asarray(speed, np.float32)
        uniq, inv = np.unique(speed, return_inverse=True)
        n_tables = len(HUMAN_TABLE_INDEX)
        tables = np.tile(np.arange(n_tables), len(uniq)).astype(np.int32)
        speeds = np.repeat(uniq, n_tables)
        d = np.asarray(jax.device_get(self._human_trips(jnp.asarray(tables), jnp.asarray(speeds))))
        by_table = d.reshape(len(uniq), n_tables)
        return by_table[inv][:, self.human_table]

    def robot_timing(self, act, spot, key):
        d, _, _ = super().robot_timing(act, spot, key)
        s = jnp.maximum(spot, 0)
        ret = act == task.R_RETURN
        place = jnp.where(ret, ROBOT_PLACE_INDEX["conveyor"], self.color_place[self.colors[s]])
        leave = jnp.asarray(self.robot_leave_s, jnp.float32)[place]
        approach = jnp.asarray(self.robot_approach_s, jnp.float32)[place]
        dwell = jnp.minimum(self.sa_dwell, d)
        # Returning: remove the block at SA, then leave the zone; placing: enter the zone, then place.
        sa_start = jnp.where(ret, 0.0, jnp.maximum(d - dwell - approach, 0.0))
        sa_end = jnp.where(ret, jnp.minimum(dwell + leave, d), d)
        return d, sa_start, sa_end

    def robot_travel(self, act, spot):
        s = jnp.maximum(spot, 0)
        place = jnp.where(act == task.R_RETURN, ROBOT_PLACE_INDEX["conveyor"], self.color_place[self.colors[s]])
        return jnp.where(act == task.R_NONE, 0.0, jnp.asarray(self.robot_trip_m, jnp.float32)[place])
