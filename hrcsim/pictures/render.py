"""Pictures of one episode: the room seen from above, rendered by MuJoCo.

Every ``frame_period_s`` of sim time the room scene (``hrcsim/assets/room.xml``)
is posed and rendered offscreen by ``mujoco.Renderer``; Pillow draws the
caption; the frames are written as PNGs, an animated GIF and an H.264 MP4
(imageio with imageio-ffmpeg's own ffmpeg). Where the agents stand in a
frame (``Playback``):

- ``dynamics=mjx``: the MJX positions of the simulated episode, recorded per
  control period by a traced rollout of that episode (``pictures.trace``)
  and interpolated linearly between records for the frame's time;
- ``dynamics=event`` (no positions are simulated): a replay of the action log
  through the room, each agent driven in C MuJoCo (``mj_step``) along its
  room path by the trip controller of ``dynamics.mjx_trip``; its timings
  agree with the log to about a second, positions in between are this
  replay's.

Blocks on the spots, the block each agent carries and the red light follow
the log in both cases (the engine's spot states change at logged times).

A frame holds the whole room (left; human side on top, robot side below the
yellow tape), a close-up of the shared area (right, same orientation) and a
text panel. In the close-up every spot shows its pattern colour as a pale
tile; a block on it is drawn in full colour, and a wrong block is crossed out.

The offscreen GL backend is chosen before MuJoCo is imported
(``select_gl_backend``): ``$MUJOCO_GL`` if the user set it, else EGL, else
OSMesa, each probed in a child process because a backend that cannot load
breaks ``import mujoco`` itself.
"""

from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hrcsim.errors import UserError

GL_BACKENDS = ("egl", "osmesa")
# A real (tiny) render: some backends make a context yet cannot render with it.
_PROBE = ("import mujoco; m = mujoco.MjModel.from_xml_string('<mujoco/>'); r = mujoco.Renderer(m, 8, 8); "
          "r.render(); r.close()")

# Drawing sizes (m). The room's own blocks (6 cm) and light (8 cm) are a few
# pixels wide in a whole-room picture; the render model draws them larger.
BLOCK_HALF_M = 0.045  # block on a spot (spots are 0.15 m apart along a workspace)
TILE_HALF_M = 0.068  # pale tile in the spot's pattern colour, around the block
CARRIED_HALF_M = 0.11  # the block an agent carries, drawn above its head
CARRIED_Z_M = (1.85, 1.35)  # above the human's capsule / the robot's torso
LIGHT_RADIUS_M = 0.16
HUMAN_RGBA = (0.2, 0.2, 0.25, 1.0)  # dark, so that no block colour is mistaken for the human
TRAIL_RGB = ((60, 60, 150), (150, 150, 150))  # paths of the last TRAIL_S seconds: human, robot
TRAIL_S = 30.0
TRAIL_EVERY_S = 0.5  # spacing of the recorded positions
LIGHT_OFF_RGBA = (0.3, 0.08, 0.08, 1.0)
LIGHT_ON_RGBA = (1.0, 0.0, 0.0, 1.0)
TILE_WHITE = 0.5  # tile colour = TILE_WHITE * white + (1 - TILE_WHITE) * pattern colour
# Parts of the world each view shows (x0, x1, y0, y1), metres.
ROOM_VIEW = (-2.7, 6.2, -7.35, 9.35)
SA_VIEW = (-1.2, 1.45, -1.3, 1.3)
SA_VIEW_WIDTH = 0.75  # close-up width as a fraction of the room view's height
CAPTION_LINES = 11  # room for this many caption lines under the close-up
STEP_HOLD_S = 1e-6  # tolerance on logged times


class RenderError(UserError):
    """Rendering cannot run (no GL backend, bad input); the CLI prints it without a traceback."""


# --------------------------------------------------------------------------- GL backend


def _probe(backend: str) -> str | None:
    """None if MuJoCo can make a GL context with ``backend``, else the reason."""
    env = dict(os.environ, MUJOCO_GL=backend)
    if backend == "egl":
        env.pop("PYOPENGL_PLATFORM", None)
    try:
        p = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, timeout=120)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return str(exc)
    if p.returncode == 0:
        return None
    lines = [s for s in (p.stderr or "").strip().splitlines() if s.strip()]
    return lines[-1] if lines else f"exit code {p.returncode}"


def select_gl_backend() -> str:
    """Set ``MUJOCO_GL`` for offscreen rendering before MuJoCo is imported; return the backend.

    A value the user set is kept, after checking that it works.
    Raises ``RenderError`` naming each backend's failure when none works.
    """
    user = os.environ.get("MUJOCO_GL", "").strip()
    if "mujoco" in sys.modules:
        # Too late to choose: mujoco picked its backend at import.
        return user
    if user:
        why = _probe(user)
        if why is not None:
            raise RenderError(f"MUJOCO_GL={user} (set in the environment) cannot make an OpenGL context here: "
                              f"{why}. Unset it to let hrcsim try {' and '.join(GL_BACKENDS)}")
        return user
    reasons = []
    for b in GL_BACKENDS:
        why = _probe(b)
        if why is None:
            os.environ["MUJOCO_GL"] = b
            return b
        reasons.append(f"{b}: {why}")
    raise RenderError(
        "no offscreen OpenGL backend for MuJoCo's renderer ("
        + "; ".join(reasons)
        + "). Install Mesa's EGL (apt: libegl1 libgl1-mesa-dri) or OSMesa (apt: libosmesa6), "
        "or set MUJOCO_GL to a backend that works here"
    )


def _renderer(model, height: int, width: int):
    import mujoco

    try:
        return mujoco.Renderer(model, height, width)
    except Exception as exc:  # the GL layers raise assorted types
        backend = os.environ.get("MUJOCO_GL", "") or "(unset: mujoco's windowed default)"
        raise RenderError(f"MuJoCo's renderer cannot start with MUJOCO_GL={backend}: {exc}") from None


# --------------------------------------------------------------------------- the scene


def _mix(rgb, white: float) -> tuple:
    return tuple(white + (1.0 - white) * float(c) for c in rgb[:3])


@dataclass(frozen=True)
class View:
    """An orthographic top-down camera over a world rectangle, image up = +y, right = +x."""

    name: str
    x0: float
    x1: float
    y0: float
    y1: float
    height_px: int

    @property
    def width_px(self) -> int:
        return int(round(self.height_px * (self.x1 - self.x0) / (self.y1 - self.y0)))

    @property
    def px_per_m(self) -> float:
        return self.height_px / (self.y1 - self.y0)

    def project(self, xy) -> tuple[float, float]:
        """(row, col) of world (x, y) in this view's image."""
        x, y = float(xy[0]), float(xy[1])
        cx, cy = (self.x0 + self.x1) / 2, (self.y0 + self.y1) / 2
        s = self.px_per_m
        return self.height_px / 2 - (y - cy) * s, self.width_px / 2 + (x - cx) * s


def build_render_model(room, views: tuple[View, ...]):
    """The room scene with the render cameras added (same bodies, joints and qpos layout as ``room.model``)."""
    import mujoco

    from hrcsim.dynamics import room as room_lib

    spec = mujoco.MjSpec.from_file(str(room_lib.SCENE_PATH))
    for v in views:
        cam = spec.worldbody.add_camera()
        cam.name = v.name
        cam.pos = [(v.x0 + v.x1) / 2, (v.y0 + v.y1) / 2, 30.0]
        cam.proj = mujoco.mjtProjection.mjPROJ_ORTHOGRAPHIC
        cam.fovy = v.y1 - v.y0  # orthographic: the visible height in metres
    g = spec.visual.global_
    g.offwidth = max(int(g.offwidth), *(v.width_px for v in views))
    g.offheight = max(int(g.offheight), *(v.height_px for v in views))
    # Top-down light that keeps the block colours unsaturated: the sun-like light
    # plus the headlight sum to about 1 on surfaces facing up.
    spec.visual.headlight.diffuse = [0.15, 0.15, 0.15]
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.headlight.specular = [0.0, 0.0, 0.0]
    for light in spec.worldbody.lights:
        light.diffuse = [0.5, 0.5, 0.5]
        light.specular = [0.0, 0.0, 0.0]
    for mat in spec.materials:
        mat.specular = 0.0
    model = spec.compile()
    for f in ("nq", "nv", "nu", "nmocap"):
        if getattr(model, f) != getattr(room.model, f):
            raise RenderError(f"render model differs from the room model in {f}")
    return model


@dataclass
class Frame:
    """What one picture shows (everything in world terms; the renderer turns it into pixels)."""

    t: float
    qpos: np.ndarray  # (nq,) agent positions
    blocks: np.ndarray  # (20,) color index on each spot, -1 empty
    carried: np.ndarray  # (2,) color index each agent carries, -1 none
    light_on: bool
    lines: list = field(default_factory=list)  # caption text, one entry a line
    trail: np.ndarray | None = None  # (n, 2, 2) recent (human, robot) xy, oldest first, drawn as paths


class RoomRenderer:
    """Renders ``Frame``s of the room: whole room + shared-area close-up + caption."""

    def __init__(self, room, target_colors, height: int = 480):
        import mujoco

        self.room = room
        self.target = np.asarray(target_colors, np.int32)
        self.height = int(height)
        sa_h = int(round(self.height * SA_VIEW_WIDTH * (SA_VIEW[3] - SA_VIEW[2]) / (SA_VIEW[1] - SA_VIEW[0])))
        self.sa_view = View("render_sa", *SA_VIEW, sa_h)
        self.font = _font(max(10, self.height // 34))
        self.small = _font(max(9, self.height // 44))
        self.line_px = int(getattr(self.font, "size", 11) * 1.3)
        # The frame is ``height`` tall, or taller if the caption needs it; the room view fills it.
        self.frame_height = max(self.height, sa_h + CAPTION_LINES * self.line_px + 8)
        self.room_view = View("render_room", *ROOM_VIEW, self.frame_height)
        self.model = build_render_model(room, (self.room_view, self.sa_view))
        m = self.model
        self.data = mujoco.MjData(m)
        self.width = self.room_view.width_px + self.sa_view.width_px
        self.sa_origin = (0, self.room_view.width_px)  # (row, col) of the close-up in the frame
        self.room_origin = (0, 0)
        self._r_room = _renderer(m, self.room_view.height_px, self.room_view.width_px)
        self._r_sa = _renderer(m, self.sa_view.height_px, self.sa_view.width_px)
        for r in (self._r_room, self._r_sa):
            # Software GL: shadows, reflections, skybox and haze cost most of the time and
            # show nothing from straight above.
            for flag in ("mjRND_SHADOW", "mjRND_REFLECTION", "mjRND_SKYBOX", "mjRND_HAZE"):
                r.scene.flags[getattr(mujoco.mjtRndFlag, flag)] = False
        self.color_rgba = np.asarray(room.color_rgba, np.float32)
        body = [m.body(f"block_{i}").id for i in range(room.spots.shape[0])]
        body += [m.body("block_human").id, m.body("block_robot").id]
        self.mocap = np.asarray([m.body_mocapid[b] for b in body])
        self.block_geom = np.asarray([m.body_geomadr[b] for b in body])
        m.geom_size[self.block_geom[:-2]] = BLOCK_HALF_M
        m.geom_size[self.block_geom[-2:]] = CARRIED_HALF_M
        self.light = m.site("red_light").id
        m.site_size[self.light, 0] = LIGHT_RADIUS_M
        self.spot_site = np.asarray([m.site(f"spot_{i}").id for i in range(room.spots.shape[0])])
        for i, s in enumerate(self.spot_site):
            m.site_size[s, :2] = TILE_HALF_M
            m.site_rgba[s] = (*_mix(self.color_rgba[self.target[i]], TILE_WHITE), 1.0)
        m.geom_rgba[m.geom("h_body").id] = HUMAN_RGBA
        self.spot_xy = room.spots[:, :2].copy()
        self.spot_top_z = room.spots[:, 2] + 0.001 + BLOCK_HALF_M
        self.qpos_adr = room.qpos_adr

    def close(self) -> None:
        for r in (self._r_room, self._r_sa):
            r.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- pixels of world points in the composite frame
    def project_room(self, xy) -> tuple[int, int]:
        r, c = self.room_view.project(xy)
        return int(r) + self.room_origin[0], int(c) + self.room_origin[1]

    def project_sa(self, xy) -> tuple[int, int]:
        r, c = self.sa_view.project(xy)
        return int(r) + self.sa_origin[0], int(c) + self.sa_origin[1]

    def light_xy(self) -> np.ndarray:
        return self.model.site_pos[self.light, :2].copy()

    def _pose(self, f: Frame) -> None:
        import mujoco

        m, d = self.model, self.data
        d.qpos[:] = f.qpos
        for i, c in enumerate(f.blocks):
            g = self.block_geom[i]
            d.mocap_pos[self.mocap[i]] = (*self.spot_xy[i], self.spot_top_z[i])
            m.geom_rgba[g] = (*self.color_rgba[c][:3], 1.0) if c >= 0 else (0, 0, 0, 0)
        for a in range(2):
            k = len(f.blocks) + a
            xy = f.qpos[self.qpos_adr[a]]
            d.mocap_pos[self.mocap[k]] = (*xy, CARRIED_Z_M[a])
            c = f.carried[a]
            m.geom_rgba[self.block_geom[k]] = (*self.color_rgba[c][:3], 1.0) if c >= 0 else (0, 0, 0, 0)
        m.site_rgba[self.light] = LIGHT_ON_RGBA if f.light_on else LIGHT_OFF_RGBA
        mujoco.mj_forward(m, d)

    def render(self, f: Frame):
        """The composite picture (a Pillow RGB image)."""
        from PIL import Image, ImageDraw

        self._pose(f)
        self._r_room.update_scene(self.data, self.room_view.name)
        room_img = self._r_room.render()
        self._r_sa.update_scene(self.data, self.sa_view.name)
        sa_img = self._r_sa.render()
        img = Image.new("RGB", (self.width, self.frame_height), (250, 250, 250))
        img.paste(Image.fromarray(room_img), (self.room_origin[1], self.room_origin[0]))
        img.paste(Image.fromarray(sa_img), (self.sa_origin[1], self.sa_origin[0]))
        draw = ImageDraw.Draw(img)
        # The close-up's outline in the room view.
        (r0, c0), (r1, c1) = self.project_room((SA_VIEW[0], SA_VIEW[3])), self.project_room((SA_VIEW[1], SA_VIEW[2]))
        draw.rectangle([c0, r0, c1, r1], outline=(40, 40, 40))
        # Where each agent has just been, in the room view.
        if f.trail is not None and len(f.trail) > 1:
            for a, rgb in enumerate(TRAIL_RGB):
                pts = [self.project_room(p)[::-1] for p in f.trail[:, a]]
                draw.line(pts, fill=rgb, width=2)
        # Who is who, in the room view.
        for a, name in enumerate(("human", "robot")):
            r, c = self.project_room(f.qpos[self.qpos_adr[a]])
            off = int(0.45 * self.room_view.px_per_m) + 2
            draw.text((c + off, r - getattr(self.small, "size", 9) // 2), name, fill=(0, 0, 0), font=self.small)
        # Wrong blocks crossed out in the close-up.
        half = BLOCK_HALF_M * self.sa_view.px_per_m + 2
        for i, c in enumerate(f.blocks):
            if c >= 0 and c != self.target[i]:
                r, col = self.project_sa(self.spot_xy[i])
                draw.line([col - half, r - half, col + half, r + half], fill=(200, 0, 0), width=3)
                draw.line([col - half, r + half, col + half, r - half], fill=(200, 0, 0), width=3)
        top = self.sa_origin[0] + self.sa_view.height_px + 4
        x = self.sa_origin[1] + 6
        step = int(getattr(self.font, "size", 11) * 1.3)
        for line in f.lines:
            for part in _wrap(draw, line, self.font, self.sa_view.width_px - 12):
                draw.text((x, top), part, fill=(0, 0, 0), font=self.font)
                top += step
        return img


def _wrap(draw, text: str, font, width: int) -> list:
    """``text`` broken at spaces into lines no wider than ``width`` pixels (continuations indented)."""
    lines, cur = [], ""
    for word in text.split(" "):
        trial = f"{cur} {word}" if cur else word
        if cur and draw.textlength(trial, font=font) > width:
            lines.append(cur)
            cur = "   " + word
        else:
            cur = trial
    return lines + [cur]


def _font(size: int):
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1: a fixed bitmap font
        return ImageFont.load_default()


# --------------------------------------------------------------------------- the replay


@dataclass(frozen=True)
class Move:
    """From time ``t`` on, the agent walks the leg between its SA stand point and ``place``.

    ``outbound``: SA -> place; else place -> SA.
    """

    t: float
    place: str
    outbound: bool


@dataclass
class _Act:
    t_start: float
    t_end: float
    agent: int
    act: int
    spot: int
    color: int
    wrong: bool
    sa_start: float
    sa_end: float
    pass_start: float = float("nan")
    pass_end: float = float("nan")


def _acts(actions) -> list[_Act]:
    out = []
    for a in actions.itertuples():
        out.append(_Act(float(a.t_start), float(a.t_end), int(a.agent), int(a.act), int(a.spot), int(a.color),
                        bool(a.wrong), float(a.sa_start), float(a.sa_end),
                        float(getattr(a, "pass_start", np.nan)), float(getattr(a, "pass_end", np.nan))))
    return out


def red_light_intervals(acts: list[_Act]) -> list[tuple[float, float]]:
    """The logged red-light intervals: each robot action's shared-area stay and (mjx) its pass through the zone."""
    out = []
    for a in acts:
        if a.agent != 1:
            continue
        for s, e in ((a.sa_start, a.sa_end), (a.pass_start, a.pass_end)):
            if np.isfinite(s) and np.isfinite(e) and e > s:
                out.append((s, e))
    return sorted(out)


class Playback:
    """One episode's agent motion and the state of the shared area, frame by frame.

    The shared area (blocks on the spots, who carries what, the red light)
    always follows the logged ``actions``. The motion comes from one of two sources:

    - ``trace`` (an ``MjxTrace``, ``dynamics=mjx``): the MJX positions the
      batch simulation stepped, recorded per control period and interpolated
      between records for a frame's time; an agent turns back (and picks up
      the block it then carries) when its recorded phase does;
    - no trace (``dynamics=event``, which steps no positions): a replay of
      the log in C MuJoCo with the trip controller of ``dynamics.mjx_trip``
      (``_schedule``: half of the human's handling time at its table, the
      rest at the shared area).

    ``human_table`` / ``robot_table`` map a color name to a place of the room
    (``scenario.human_table`` / ``robot_table``); ``target`` is the pattern's
    color index per spot; ``human_speed`` the episode's walking speed (m/s);
    ``d_handle_m`` the scenario's handling distance.
    """

    def __init__(self, room, actions, target, human_table: dict, robot_table: dict, human_speed: float,
                 d_handle_m: float, robot_speed: float | None = None, red_light_zone_m: float | None = None,
                 trace=None):
        import jax
        import jax.numpy as jnp
        import mujoco

        from hrcsim.model import task
        from hrcsim.dynamics import mjx_trip
        from hrcsim.dynamics import room as room_lib

        self.task = task
        self.room = room
        self.model = room.model
        self.data = mujoco.MjData(self.model)
        self.data.qpos[:] = room.home_qpos
        mujoco.mj_forward(self.model, self.data)
        self.dt = float(self.model.opt.timestep)
        self.target = np.asarray(target, np.int32)
        self.acts = sorted(_acts(actions), key=lambda a: (a.t_start, a.t_end))
        self.speed = np.asarray([
            min(float(human_speed), float(room.ctrl_max[0])),
            min(float(room_lib.ROBOT_SPEED_MPS if robot_speed is None else robot_speed), float(room.ctrl_max[1])),
        ])
        self.zone = mjx_trip.RED_LIGHT_ZONE_M if red_light_zone_m is None else float(red_light_zone_m)
        params = [mjx_trip.trip_params(room, a) for a in (room_lib.HUMAN, room_lib.ROBOT)]
        colors = task.COLORS
        for name, table in (("scenario.human_table", human_table), ("scenario.robot_table", robot_table)):
            agent = room_lib.HUMAN if name.endswith("human_table") else room_lib.ROBOT
            for c in colors:
                if table.get(c) not in room_lib.PLACES[agent]:
                    raise RenderError(f"{name}.{c}={table.get(c)!r}: not a place of the room "
                                      f"({list(room_lib.PLACES[agent])})")
        self.human_table = {colors.index(c): t for c, t in human_table.items()}
        self.robot_table = {colors.index(c): t for c, t in robot_table.items()}
        self.d_handle = float(d_handle_m)
        self.trace = trace
        self.source = "MJX positions (dynamics=mjx)" if trace is not None else "log replay (dynamics=event)"
        if trace is not None:
            self.moves = [[], []]
            return

        # One jitted control of both agents per step: mjx_trip's controller on host arrays.
        def control(qpos, ctrl, wps, ns, tails, ks, caps):
            d = _HostData(qpos, ctrl)
            out_k = []
            for a in range(2):
                d, k = mjx_trip.control(d, wps[a], ns[a], tails[a], ks[a], caps[a], params[a])
                out_k.append(k)
            return d.ctrl, jnp.stack(out_k)

        self._control = jax.jit(control)
        self._tail = jax.jit(jax.vmap(mjx_trip.tail_lengths))
        self.legs = {}
        for a in (room_lib.HUMAN, room_lib.ROBOT):
            for place in room_lib.PLACES[a]:
                for outbound in (True, False):
                    self.legs[(a, place, outbound)] = room.leg(a, place, outbound)
        self.moves = self._schedule()

    # -- when each agent heads where
    def _leg_s(self, agent: int, place: str) -> float:
        """Time of one leg SA <-> place at the agent's speed, from the servo's transients (docs/mjx.md)."""
        tau = float(self.room.tau[agent])
        return self.room.path_length(agent, place) / self.speed[agent] + 1.5 * tau

    def _schedule(self) -> list[list[Move]]:
        tk = self.task
        moves: list[list[Move]] = [[], []]
        for a in self.acts:
            if a.t_end <= a.t_start + STEP_HOLD_S or a.spot < 0:
                continue
            if a.agent == 0 and a.act in (tk.H_DO, tk.H_DO_ASSIGNED, tk.H_RETURN):
                place = self.human_table[max(a.color, 0)]
                leg = self._leg_s(0, place)
                back = a.t_start + leg + 0.5 * self.d_handle / self.speed[0]
                back = min(back, a.t_end - leg)
                moves[0] += [Move(a.t_start, place, True), Move(max(back, a.t_start), place, False)]
            elif a.agent == 1 and a.act in (tk.R_DO, tk.R_DO_ASSIGNED, tk.R_RETURN):
                place = "conveyor" if a.act == tk.R_RETURN else self.robot_table[int(self.target[a.spot])]
                leg = self._leg_s(1, place)
                at_start = np.isfinite(a.sa_start) and a.sa_start <= a.t_start + STEP_HOLD_S
                if at_start:  # picks the block up at the shared area first, then goes
                    out, back = a.sa_end, a.t_end - leg
                else:  # goes, and is back at the shared area when its SA interval starts
                    out = a.t_start
                    back = (a.sa_start if np.isfinite(a.sa_start) else a.t_end) - leg
                moves[1] += [Move(out, place, True), Move(max(back, out), place, False)]
        for m in moves:
            m.sort(key=lambda mv: mv.t)
        return moves

    # -- what the shared area holds and who carries what at time t
    def _kind(self, a: _Act) -> str:
        task = self.task
        if a.spot < 0 or a.t_end <= a.t_start + STEP_HOLD_S:
            return ""
        if (a.agent == 0 and a.act in (task.H_DO, task.H_DO_ASSIGNED)) or (
                a.agent == 1 and a.act in (task.R_DO, task.R_DO_ASSIGNED)):
            return "place"
        if a.act == (task.H_RETURN if a.agent == 0 else task.R_RETURN):
            return "return"
        return ""

    def block_color(self, a: _Act) -> int:
        """Color of the block an action moves (the robot places only the pattern's color)."""
        if a.agent == 1 and self._kind(a) == "place":
            return int(self.target[a.spot])
        return a.color

    def state_at(self, t: float) -> tuple[np.ndarray, np.ndarray, list]:
        """(blocks on spots, carried colors, action in progress per agent) at sim time t, from the log.

        A block lands on its spot when the placing action ends (as in the
        engine); a placing agent carries it from when it turns back from its
        table; a returned block leaves its spot when it is picked up (the
        robot: at the end of its shared-area interval) and is carried until
        the agent turns back from the table or conveyor.
        """
        blocks = np.full(len(self.target), -1, np.int32)
        carried = np.full(2, -1, np.int32)
        doing: list = [None, None]
        for a in sorted(self.acts, key=lambda a: a.t_end):
            kind = self._kind(a)
            if a.t_end <= t + STEP_HOLD_S:
                if kind == "place":
                    blocks[a.spot] = self.block_color(a)
                elif kind == "return":
                    blocks[a.spot] = -1
        for a in self.acts:
            if not (a.t_start <= t + STEP_HOLD_S < a.t_end) or a.t_end <= a.t_start:
                continue
            doing[a.agent] = a
            kind = self._kind(a)
            turn = self._back_move_t(a)
            if kind == "place" and turn is not None and t >= turn:
                carried[a.agent] = self.block_color(a)
            elif kind == "return":
                pick = a.sa_end if (a.agent == 1 and np.isfinite(a.sa_end)) else a.t_start
                if t >= pick:
                    blocks[a.spot] = -1
                    if turn is None or t < turn:
                        carried[a.agent] = self.block_color(a)
        return blocks, carried, doing

    def _back_move_t(self, a: _Act) -> float | None:
        """When the agent of action ``a`` turns back toward the shared area."""
        if self.trace is not None:
            from hrcsim.dynamics import mjx as mjx_dyn

            back = mjx_dyn.HP_BACK if a.agent == 0 else mjx_dyn.RP_BACK
            return self.trace.first_phase(a.agent, back, a.t_start - STEP_HOLD_S, a.t_end + STEP_HOLD_S)
        for mv in self.moves[a.agent]:
            if not mv.outbound and a.t_start - STEP_HOLD_S <= mv.t <= a.t_end + STEP_HOLD_S:
                return mv.t
        return None

    # -- motion
    def run(self, times: np.ndarray):
        """From t = 0, step the room to each of ``times`` (ascending, seconds); yield (t, qpos, light_on).

        ``light_on``: t lies in a logged red-light interval (``red_light_intervals``).
        With a trace, qpos is the recorded MJX state at t (``MjxTrace.qpos_at``).
        """
        if self.trace is not None:
            yield from self._run_trace(times)
            return
        import mujoco

        m, d = self.model, self.data
        trail_every = max(1, int(round(TRAIL_EVERY_S / self.dt)))
        self.history_t, self.history_xy = [0.0], [self.room.home_qpos[self.room.qpos_adr].copy()]
        mujoco.mj_resetData(m, d)
        d.qpos[:] = self.room.home_qpos
        mujoco.mj_forward(m, d)
        lit = red_light_intervals(self.acts)
        idx = [0, 0]
        goal = [None, None]
        outbound = [False, False]
        ks = np.zeros(2, np.int32)
        wps, ns = self._targets(goal, outbound)
        tails = np.asarray(self._tail(wps, ns))
        step = 0
        for t_frame in times:
            n_target = int(round(t_frame / self.dt))
            while step < n_target:
                t = step * self.dt
                changed = False
                for a in range(2):
                    mv = self.moves[a]
                    while idx[a] < len(mv) and mv[idx[a]].t <= t + STEP_HOLD_S:
                        goal[a], outbound[a] = mv[idx[a]].place, mv[idx[a]].outbound
                        idx[a] += 1
                        ks[a] = 0
                        changed = True
                if changed:
                    wps, ns = self._targets(goal, outbound)
                    tails = np.asarray(self._tail(wps, ns))
                ctrl, k = self._control(d.qpos, d.ctrl, wps, ns, tails, ks, self.speed)
                d.ctrl[:] = np.asarray(ctrl)
                ks = np.asarray(k).copy()
                mujoco.mj_step(m, d)
                step += 1
                if step % trail_every == 0:
                    self.history_t.append(step * self.dt)
                    self.history_xy.append(d.qpos[self.room.qpos_adr].copy())
            t_now = step * self.dt
            light = any(s - STEP_HOLD_S <= t_now < e for s, e in lit)
            yield t_now, d.qpos.copy(), light

    def _run_trace(self, times: np.ndarray):
        lit = red_light_intervals(self.acts)
        adr = self.room.qpos_adr
        every = np.arange(0.0, (times[-1] if len(times) else 0.0) + STEP_HOLD_S, TRAIL_EVERY_S)
        self.history_t = list(every)
        self.history_xy = [self.trace.qpos_at(t)[adr] for t in every]
        for t in times:
            t = float(t)
            light = any(s - STEP_HOLD_S <= t < e for s, e in lit)
            yield t, self.trace.qpos_at(t), light

    def trail(self, t: float, span_s: float = TRAIL_S) -> np.ndarray:
        """(n, 2, 2) positions recorded by ``run`` in the last ``span_s`` seconds up to ``t``."""
        ts = np.asarray(self.history_t)
        keep = (ts >= t - span_s) & (ts <= t + STEP_HOLD_S)
        return np.asarray(self.history_xy)[keep]

    def _targets(self, goal, outbound):
        """(2, W, 2) waypoints and (2,) counts of each agent's current leg (None: hold at SA)."""
        from hrcsim.dynamics import room as room_lib

        wps, ns = [], []
        for a in range(2):
            if goal[a] is None:
                p = self.room.stand(a, room_lib.SA).astype(np.float32)
                wp, n = np.repeat(p[None], room_lib.MAX_WAYPOINTS, axis=0), 1
            else:
                wp, n = self.legs[(a, goal[a], outbound[a])]
            wps.append(wp)
            ns.append(n)
        return np.stack(wps), np.asarray(ns, np.int32)


class _HostData:
    """The two fields of ``mjx.Data`` the trip controller reads and writes, on host arrays."""

    def __init__(self, qpos, ctrl):
        self.qpos, self.ctrl = qpos, ctrl

    def replace(self, **kw):
        return _HostData(kw.get("qpos", self.qpos), kw.get("ctrl", self.ctrl))


# --------------------------------------------------------------------------- one episode to files


def frame_times(t_end: float, period_s: float, max_frames: int, dt: float) -> np.ndarray:
    """Sim times of the frames: every ``period_s`` (a whole number of steps) from 0 to ``t_end``.

    When that would exceed ``max_frames``, the period grows so that the frames
    still span the whole interval.
    """
    steps = max(1, int(np.ceil(max(period_s, t_end / max(max_frames - 1, 1)) / dt - 1e-9)))
    n_end = int(np.ceil(t_end / dt - 1e-9))
    idx = np.arange(0, n_end + 1, steps)
    if idx[-1] != n_end and len(idx) < max_frames:
        idx = np.append(idx, n_end)
    return idx[:max_frames] * dt


def describe(a: _Act | None, agent: int, target) -> str:
    """One line about what an agent is doing."""
    from hrcsim.model import task

    who = ("human", "robot")[agent]
    if a is None:
        return f"{who}: idle"
    c = task.COLORS[a.color] if a.color >= 0 else "?"
    wrong = " (WRONG colour)" if a.wrong else ""
    if agent == 0:
        text = {
            task.H_DO: f"H1 spot {a.spot}: fetches {c}{wrong}",
            task.H_DO_ASSIGNED: f"H4 spot {a.spot} (robot's R2): {c}",
            task.H_RETURN: f"H3 returns the {c} block of spot {a.spot}",
            task.H_ASSIGN: f"H2 gives spot {a.spot} to the robot, says {c}{wrong}",
            task.H_REJECT: f"H6 rejects the robot's R2 of spot {a.spot}",
        }.get(a.act, f"action {a.act}")
    else:
        c = task.COLORS[int(target[a.spot])] if a.act != task.R_RETURN else c
        text = {
            task.R_DO: f"R1 spot {a.spot}: fetches {c}",
            task.R_DO_ASSIGNED: f"R4 spot {a.spot} (human's H2): {c}",
            task.R_RETURN: f"R3 spot {a.spot}: takes the wrong {c} block to the conveyor",
        }.get(a.act, f"action {a.act}")
    return f"{who}: {text}"


def _caption(replay: Playback, t: float, t_end: float, qpos, blocks, carried, doing, light: bool,
             recent_s: float = 8.0) -> list:
    from hrcsim.model.state import AGENT_HUMAN, AGENT_ROBOT, R_ASSIGN, R_REJECT
    from hrcsim.model import task

    target = replay.target
    lines = [f"t = {t:.1f} s  (episode end {t_end:.0f} s)"]
    human = describe(doing[0], 0, target)
    if light and carried[0] >= 0 and np.linalg.norm(qpos[replay.room.qpos_adr[0]] - replay.room.stand(0, "SA")) < 0.3:
        human += ", waits at the red light"
    lines.append(human)
    lines.append(describe(doing[1], 1, target))
    told = [a for a in replay.acts if a.agent == AGENT_ROBOT and a.act in (R_ASSIGN, R_REJECT)
            and a.t_start <= t + STEP_HOLD_S < a.t_start + recent_s]
    if told:
        r2 = [str(a.spot) for a in told if a.act == R_ASSIGN]
        r6 = [str(a.spot) for a in told if a.act == R_REJECT]
        parts = [f"R2 spot {', '.join(r2)} to the human"] if r2 else []
        parts += [f"R6 rejects {', '.join(r6)}"] if r6 else []
        lines.append("robot said: " + "; ".join(parts))
    lines.append("red light: ON (robot at the shared area)" if light else "red light: off")
    correct = int(((blocks >= 0) & (blocks == target)).sum())
    wrong = int(((blocks >= 0) & (blocks != target)).sum())
    done = [a for a in replay.acts if a.t_start <= t + STEP_HOLD_S]
    n_r2 = sum(1 for a in done if a.agent == AGENT_ROBOT and a.act == R_ASSIGN)
    n_h2 = sum(1 for a in done if a.agent == AGENT_HUMAN and a.act == task.H_ASSIGN)
    lines.append(f"on the spots: {correct} correct, {wrong} wrong (of {len(target)})")
    n_err = sum(1 for a in done if a.agent == AGENT_HUMAN and a.wrong and a.t_end <= t + STEP_HOLD_S)
    lines.append(f"so far: human errors {n_err}, R2 {n_r2}, H2 {n_h2}")
    lines.append("close-up: pale tile = the pattern's colour, X = wrong block")
    lines.append(f"agents drawn from: {replay.source}")
    return lines


@dataclass
class Pictures:
    frames: list  # paths of frames/*.png
    gif: Path | None
    times: np.ndarray
    states: list  # Frame per picture (what it shows)
    backend: str
    mp4: Path | None = None
    source: str = ""  # where the agents' positions come from (``Playback.source``)


MP4_CODEC = "libx264"  # H.264 in yuv420p: plays in browsers and slide software
MP4_BLOCK = 2  # yuv420p needs even sides: frames are padded (never scaled) to a multiple of this


def even_size(width: int, height: int) -> tuple[int, int]:
    """(width, height) of a frame as it is stored in ``room.mp4``: padded up to multiples of ``MP4_BLOCK``."""
    return -(-width // MP4_BLOCK) * MP4_BLOCK, -(-height // MP4_BLOCK) * MP4_BLOCK


class Mp4Writer:
    """Frames appended one by one to an H.264 MP4 through imageio's ffmpeg plugin (imageio-ffmpeg's own ffmpeg)."""

    def __init__(self, path: Path, fps: float):
        import imageio.v2 as iio

        self.path = Path(path)
        self._w = iio.get_writer(self.path, format="FFMPEG", mode="I", fps=float(fps), codec=MP4_CODEC,
                                 pixelformat="yuv420p", macro_block_size=MP4_BLOCK)

    def append(self, img) -> None:
        import warnings

        a = np.asarray(img.convert("RGB"))
        w, h = even_size(a.shape[1], a.shape[0])
        if (w, h) != (a.shape[1], a.shape[0]):
            a = np.pad(a, ((0, h - a.shape[0]), (0, w - a.shape[1]), (0, 0)), mode="edge")
        with warnings.catch_warnings():
            # The first frame starts ffmpeg; JAX warns at any fork, but the child execs at once.
            warnings.filterwarnings("ignore", message=r"os\.fork\(\) was called", category=RuntimeWarning)
            self._w.append_data(a)

    def close(self) -> None:
        self._w.close()


def render_episode(actions, target, scenario_cfg, human_speed: float, rcfg, out: Path, backend: str = "",
                   robot_speed: float | None = None, red_light_zone_m: float | None = None,
                   trace=None, progress=None) -> Pictures:
    """Draw one episode into ``frames/*.png``, ``room.gif`` and ``room.mp4`` (``render.frames`` / ``render.gif``).

    ``trace``: the episode's recorded MJX positions (``trace.MjxTrace``, ``dynamics=mjx``); without
    one the motion is the log replayed through the room (``Playback``). ``progress``: None, or a
    callable called once with the number of frames, then with no argument after each frame.
    """
    from PIL import Image

    from hrcsim.dynamics import room as room_lib

    out = Path(out)
    room = room_lib.load()
    replay = Playback(room, actions, target, dict(scenario_cfg.human_table), dict(scenario_cfg.robot_table),
                      human_speed, scenario_cfg.d_handle_m, robot_speed, red_light_zone_m, trace=trace)
    t_last = max([a.t_end for a in replay.acts], default=0.0)
    t_end = t_last if rcfg.t_end_s is None else min(float(rcfg.t_end_s), t_last)
    times = frame_times(t_end, float(rcfg.frame_period_s), int(rcfg.max_frames), replay.dt)
    frame_dir = out / "frames"
    if rcfg.frames:
        frame_dir.mkdir(parents=True, exist_ok=True)
        for old in frame_dir.glob("frame_*.png"):
            old.unlink()
    paths, images, states = [], [], []
    mp4 = None
    if rcfg.gif:
        out.mkdir(parents=True, exist_ok=True)
        mp4 = Mp4Writer(out / "room.mp4", float(rcfg.fps))
    if progress is not None:
        progress(len(times))
    try:
        with RoomRenderer(room, target, int(rcfg.height)) as ren:
            for i, (t, qpos, light) in enumerate(replay.run(times)):
                blocks, carried, doing = replay.state_at(t)
                lines = _caption(replay, t, t_last, qpos, blocks, carried, doing, light)
                f = Frame(t, qpos, blocks, carried, light, lines, replay.trail(t))
                img = ren.render(f)
                states.append(f)
                if rcfg.frames:
                    p = frame_dir / f"frame_{i:04d}.png"
                    img.save(p)
                    paths.append(p)
                if rcfg.gif:
                    mp4.append(img)
                    # Palette images (what the GIF stores anyway) hold a third of the memory of RGB.
                    images.append(img.convert("P", palette=Image.Palette.ADAPTIVE))
                if progress is not None:
                    progress()
    finally:
        if mp4 is not None:
            mp4.close()
    gif = None
    if rcfg.gif and images:
        gif = out / "room.gif"
        images[0].save(gif, save_all=True, append_images=images[1:], duration=int(round(1000 / rcfg.fps)),
                       loop=0, optimize=True)
    return Pictures(paths, gif, times, states, backend or os.environ.get("MUJOCO_GL", ""),
                    mp4=mp4.path if mp4 is not None else None, source=replay.source)
