"""The MuJoCo scenes of the two worlds, host side (the kitting room, paper §IV-A, §8, §11.2).

``load()`` compiles ``hrcsim/assets/room.xml`` (the kitting room) once, and
``load_world("sim2022")`` compiles ``hrcsim/assets/sim2022.xml`` (the 2022
simulation world); either reads everything the
jitted trip simulation needs as numpy arrays: stand points, straight-line
paths per (agent, place), qpos/qvel/ctrl addresses of each agent, body radii,
velocity-servo time constants and the per-axis control bounds. Nothing here
imports JAX.

Two compiled models come from the one scene: ``model``, the full room for
pictures and for reading positions, and ``sim_model``, the same scene with
everything the dynamics never touch deleted (world geoms, sites, cameras,
lights, the mocap blocks). Both have the same qpos/qvel/ctrl layout and give
identical trajectories; stepping ``sim_model`` is cheaper (docs/mjx.md).

A scene names, per agent, one home stand point (``home``: the kitting room's
shared area ``SA``, the 2022 world's table ``T``) and the places it drives to
from there (``places``): every path is home -> place -> home.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

ASSETS = Path(__file__).resolve().parent.parent / "assets"
SCENE_PATH = ASSETS / "room.xml"
SIM2022_SCENE_PATH = ASSETS / "sim2022.xml"

HUMAN = 0
ROBOT = 1
AGENTS = ("human", "robot")
AGENT_PREFIX = ("h", "r")  # site/joint/actuator name prefix per agent
AGENT_BODY_GEOM = ("h_body", "r_base")  # the geom whose radius is the agent's footprint
# Places each agent walks to from its shared-area stand point.
PLACES = (("HT1", "HT2"), ("RT1", "RT2", "conveyor"))
SA = "SA"
HOME_KEY = "home"  # keyframe with both agents at their home stand points
# The 2022 simulation world (the 2022 geometry, visualhci.py:247-319, main.py:44-45): home is each agent's table T, the places are the four
# workspaces (a spot's workspace is spot // 5, for placing and for returning a wrong block alike).
SIM2022_HOME = "T"
SIM2022_PLACES = (("W1", "W2", "W3", "W4"), ("W1", "W2", "W3", "W4"))
# Scene, agents' places and home stand of each world (``scenario.name``).
WORLDS = {
    "kitting": (SCENE_PATH, PLACES, SA),
    "sim2022": (SIM2022_SCENE_PATH, SIM2022_PLACES, SIM2022_HOME),
}
N_SPOTS = 20
COLOR_MATERIALS = ("green", "orange", "pink", "blue")  # order of hrcsim.model.task.COLORS
MAX_WAYPOINTS = 4  # padded length of a leg's waypoint array (straight legs use 1)

# The kitting room (paper §IV-A) round trips per block (m), which the default layout must give.
ROOM_ROUND_TRIP_M = {
    (HUMAN, "HT1"): 7.0,
    (HUMAN, "HT2"): 17.0,
    (ROBOT, "RT1"): 4.0,
    (ROBOT, "RT2"): 12.0,
    (ROBOT, "conveyor"): 4.0,  # a returned block costs the near-table trip (as in dynamics.event)
}

# Default speed caps (m/s). Human: the kitting room (paper §IV-A) nominal walking speed (per synthetic
# human in practice). Robot: the study planner's robot times differ by
# 75 - 55 = 20 s between far and near tables whose round trips differ by
# 12 - 4 = 8 m, i.e. 0.4 m/s of base travel (the measured times, 158 - 140 s,
# give 0.44 m/s); transients cancel in that difference.
HUMAN_SPEED_MPS = 1.2
ROBOT_SPEED_MPS = 0.4
DEFAULT_SPEED_MPS = (HUMAN_SPEED_MPS, ROBOT_SPEED_MPS)


def _site_xy(model: mujoco.MjModel, data: mujoco.MjData, name: str) -> np.ndarray:
    return data.site_xpos[model.site(name).id, :2].copy()


@dataclass(frozen=True)
class Room:
    """Static description of the compiled room; built once by ``load``."""

    model: mujoco.MjModel  # the full scene
    sim_model: mujoco.MjModel  # agents only: what mjx steps
    home_qpos: np.ndarray  # (nq,) both agents at their home stand points
    stands: dict  # (agent, place) -> (2,) world xy, place in places[agent] + (home,)
    qpos_adr: np.ndarray  # (2, 2) int32 [agent, axis]
    qvel_adr: np.ndarray  # (2, 2) int32
    ctrl_adr: np.ndarray  # (2, 2) int32
    radius: np.ndarray  # (2,) footprint radius per agent (m)
    tau: np.ndarray  # (2,) velocity-servo time constant mass / kv per agent (s)
    ctrl_max: np.ndarray  # (2,) per-axis control bound per agent (m/s)
    spots: np.ndarray  # (20, 3) spot site positions
    color_rgba: np.ndarray  # (4, 4) block colors, order of hrcsim.model.task.COLORS
    places: tuple = PLACES  # per agent: the place names it drives to from home
    home: str = SA  # the name of both agents' home stand (paths start and end there)

    @property
    def timestep(self) -> float:
        return float(self.sim_model.opt.timestep)

    def stand(self, agent: int, place: str) -> np.ndarray:
        """(2,) xy of an agent's stand point at a place (its home, e.g. ``"SA"``, or a place)."""
        return self.stands[(agent, place)]

    def home_stand(self, agent: int) -> np.ndarray:
        """(2,) xy of the agent's home stand point (SA in the kitting room, T in sim2022)."""
        return self.stands[(agent, self.home)]

    def path(self, agent: int, place: str) -> np.ndarray:
        """(k, 2) polyline from the agent's home stand point to its stand point at ``place``."""
        # Straight lines in both scenes (the kitting room keeps them clear of tables).
        return np.stack([self.home_stand(agent), self.stand(agent, place)])

    def path_length(self, agent: int, place: str) -> float:
        p = self.path(agent, place)
        return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())

    def round_trip_m(self, agent: int, place: str) -> float:
        """home -> place -> home along the path the agent takes."""
        return 2.0 * self.path_length(agent, place)

    def leg(self, agent: int, place: str, outbound: bool) -> tuple[np.ndarray, int]:
        """Padded (MAX_WAYPOINTS, 2) waypoints of one leg and their count.

        The leg starts where the agent stands (not a waypoint): outbound goes
        home -> place, back goes place -> home. Padding repeats the last point.
        """
        p = self.path(agent, place)
        wp = p[1:] if outbound else p[::-1][1:]
        n = len(wp)
        if n > MAX_WAYPOINTS:
            raise ValueError(f"path {AGENTS[agent]}->{place} has {n} waypoints > MAX_WAYPOINTS={MAX_WAYPOINTS}")
        pad = np.repeat(wp[-1:], MAX_WAYPOINTS - n, axis=0)
        return np.concatenate([wp, pad]).astype(np.float32), n

    def legs(self, agent: int, place: str) -> tuple[np.ndarray, np.ndarray]:
        """(2, MAX_WAYPOINTS, 2) waypoints and (2,) counts of the round trip home -> place -> home."""
        out, n_out = self.leg(agent, place, True)
        back, n_back = self.leg(agent, place, False)
        return np.stack([out, back]), np.asarray([n_out, n_back], np.int32)


def _addresses(model: mujoco.MjModel, prefix: str) -> tuple[list, list, list]:
    qpos, qvel, ctrl = [], [], []
    for axis in ("x", "y"):
        j = model.joint(f"{prefix}_{axis}")
        qpos.append(int(model.jnt_qposadr[j.id]))
        qvel.append(int(model.jnt_dofadr[j.id]))
        ctrl.append(int(model.actuator(f"{prefix}_v{axis}").id))
    return qpos, qvel, ctrl


def _strip(spec: mujoco.MjSpec) -> mujoco.MjModel:
    """Compile ``spec`` without the elements that play no part in the agents' motion."""
    world = spec.worldbody
    for el in [*world.geoms, *world.sites, *world.cameras, *world.lights]:
        spec.delete(el)
    for body in list(world.bodies):
        if body.mocap:
            spec.delete(body)
    return spec.compile()


def load(path: str | Path = SCENE_PATH, places: tuple = PLACES, home: str = SA) -> Room:
    """Compile the scene and read its static arrays.

    ``places``: per agent, the names of the places it drives to; ``home``: the
    name of the stand both agents start from and return to. The scene must
    have a site ``{h,r}_stand_{name}`` for each, and the keyframe ``home``.
    """
    model = mujoco.MjModel.from_xml_path(str(path))
    sim_model = _strip(mujoco.MjSpec.from_file(str(path)))
    for field in ("nq", "nv", "nu", "na"):
        if getattr(sim_model, field) != getattr(model, field):
            raise ValueError(f"stripping the scene changed {field}")
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key(HOME_KEY).id)
    home_qpos = data.qpos.copy()
    mujoco.mj_forward(model, data)

    stands = {}
    for agent, prefix in enumerate(AGENT_PREFIX):
        for place in (home,) + tuple(places[agent]):
            stands[(agent, place)] = _site_xy(model, data, f"{prefix}_stand_{place}")

    adr = [_addresses(model, p) for p in AGENT_PREFIX]
    qpos_adr, qvel_adr, ctrl_adr = (np.asarray([a[k] for a in adr], np.int32) for k in range(3))

    radius = np.asarray([model.geom(g).size[0] for g in AGENT_BODY_GEOM])
    tau, ctrl_max = [], []
    for agent in (HUMAN, ROBOT):
        body = model.body(AGENTS[agent]).id
        act = ctrl_adr[agent, 0]
        # Velocity actuator: gain kv on ctrl, bias -kv on qvel.
        tau.append(model.body_subtreemass[body] / model.actuator_gainprm[act, 0])
        ctrl_max.append(np.abs(model.actuator_ctrlrange[ctrl_adr[agent]]).min())
    spots = np.stack([data.site_xpos[model.site(f"spot_{i}").id] for i in range(N_SPOTS)])
    color_rgba = np.stack([model.mat(c).rgba for c in COLOR_MATERIALS])
    return Room(
        model=model,
        sim_model=sim_model,
        home_qpos=home_qpos,
        stands=stands,
        qpos_adr=qpos_adr,
        qvel_adr=qvel_adr,
        ctrl_adr=ctrl_adr,
        radius=radius,
        tau=np.asarray(tau),
        ctrl_max=np.asarray(ctrl_max),
        spots=spots,
        color_rgba=color_rgba,
        places=tuple(tuple(p) for p in places),
        home=home,
    )


def load_world(world: str = "kitting") -> Room:
    """The compiled scene of a world (``scenario.name``): ``kitting`` or ``sim2022``."""
    if world not in WORLDS:
        raise ValueError(f"scenario.name={world!r}: no MuJoCo scene; allowed: {sorted(WORLDS)}")
    path, places, home = WORLDS[world]
    return load(path, places, home)


def table_footprints(room: Room) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Name -> (centre xy, half sizes xy) of every table-like box (tables, conveyor)."""
    m = room.model
    names = ("SA", "HT1", "HT2", "RT1", "RT2", "conveyor")
    return {n: (m.geom(n).pos[:2].copy(), m.geom(n).size[:2].copy()) for n in names}
