"""Pictures of one episode: real MuJoCo rendering of a replayed episode, and ``hrcsim render``.

One ``hrcsim render`` process (event dynamics, one episode, the first 80 s,
small frames) feeds every test; the in-process tests replay its action log
through the room and render with the GL backend ``render.select_gl_backend``
chose. They skip, with the reason, only when no offscreen GL context can be
made on this machine.
"""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
from PIL import Image

from picture_checks import decode_mp4, gl  # noqa: F401 - gl is a fixture
from hrcsim import config
from hrcsim.pictures import render
from hrcsim.model import scenario, task

T_END = 80.0
HEIGHT = 240  # frames the CLI writes
HEIGHT_CHECK = 400  # frames checked pixel by pixel in-process (a block is 10 px wide)


def hrcsim(*args, env=None):
    return subprocess.run([sys.executable, "-m", "hrcsim.cli", *args], capture_output=True, text=True, timeout=600,
                          env=env)


@pytest.fixture(scope="module")
def episode(gl, tmp_path_factory):
    """One rendered episode: (out folder, CLI result)."""
    out = tmp_path_factory.mktemp("render")
    p = hrcsim("render", "dynamics=event", "human.p_follow=0.3", "human.p_error=0.8", "episode_index=0",
               f"out={out}", "solver.processes=1", f"render.t_end_s={T_END}", "render.frame_period_s=4",
               f"render.height={HEIGHT}", "render.fps=5")
    assert p.returncode == 0, p.stderr
    return out, p


@pytest.fixture(scope="module")
def scen():
    return scenario.build(config.ScenarioConfig(), config.RobotConfig())


@pytest.fixture(scope="module")
def replay(episode, scen):
    from hrcsim.dynamics import room as room_lib

    acts = pd.read_csv(episode[0] / "actions.csv")
    sc = config.ScenarioConfig()
    return render.Playback(room_lib.load(), acts, scen.colors, sc.human_table, sc.robot_table, 1.2, sc.d_handle_m)


@pytest.fixture(scope="module")
def renderer(replay, scen):
    with render.RoomRenderer(replay.room, scen.colors, HEIGHT_CHECK) as r:
        yield r


@pytest.fixture(scope="module")
def trace(replay):
    """(t, qpos, light) every 0.5 s of the replay up to T_END."""
    times = np.arange(0.0, T_END + 1e-9, 0.5)
    return list(replay.run(times))


def _patch(img, rc, half=2):
    a = np.asarray(img, np.float64)
    r, c = rc
    return a[r - half:r + half + 1, c - half:c + half + 1].reshape(-1, 3).mean(axis=0)


def _rgb(rgba):
    return np.asarray(rgba[:3], np.float64) * 255


@pytest.mark.slow
def test_cli_writes_every_file(episode):
    out, p = episode
    for name in ("gantt.png", "beliefs.png", "actions.csv", "episodes.parquet", "room.gif"):
        assert (out / name).stat().st_size > 0, name
    frames = sorted((out / "frames").glob("frame_*.png"))
    assert len(frames) == int(T_END / 4) + 1  # 0, 4, ..., 80 s
    assert "MUJOCO_GL=" in p.stdout
    with Image.open(out / "room.gif") as g:
        assert g.n_frames >= 2
    with Image.open(frames[0]) as f0:
        assert f0.size[1] >= HEIGHT
        size = f0.size
    assert "agents drawn from: log replay (dynamics=event)" in p.stdout
    n, mp4_size = decode_mp4(out / "room.mp4")
    assert n == len(frames)
    assert mp4_size == render.even_size(*size)


def test_a_frame_is_not_constant(episode):
    with Image.open(sorted((episode[0] / "frames").glob("frame_*.png"))[-1]) as im:
        a = np.asarray(im.convert("RGB"))
    assert a.std() > 20
    assert len(np.unique(a.reshape(-1, 3), axis=0)) > 50


def test_agents_follow_the_log(replay, trace):
    """During a logged trip the agent reaches its table; at the shared-area interval the robot is home."""
    from hrcsim.dynamics import room as room_lib

    times = np.asarray([t for t, _, _ in trace])

    def xy(agent, t):
        return trace[int(np.argmin(np.abs(times - t)))][1][replay.room.qpos_adr[agent]]

    checked = 0
    for a in replay.acts:
        if a.t_end > T_END or replay._kind(a) == "":
            continue
        if a.agent == 0:
            place = replay.human_table[a.color]
        else:
            place = "conveyor" if a.act == task.R_RETURN else replay.robot_table[int(replay.target[a.spot])]
        stand = replay.room.stand(a.agent, place)
        ts = times[(times >= a.t_start) & (times <= a.t_end)]
        dist = min(np.linalg.norm(xy(a.agent, t) - stand) for t in ts)
        assert dist < 0.3, (a, place, dist)
        home = replay.room.stand(a.agent, room_lib.SA)
        assert np.linalg.norm(xy(a.agent, a.t_end) - home) < 0.3  # back at the shared area by the logged end
        if a.agent == 1 and np.isfinite(a.sa_start):
            assert np.linalg.norm(xy(1, (a.sa_start + a.sa_end) / 2) - home) < 0.3
        checked += 1
    assert checked >= 3


def test_red_light_is_lit_only_while_the_robot_is_in_its_zone(replay, trace, renderer):
    from hrcsim.dynamics import room as room_lib

    home = replay.room.stand(1, room_lib.SA)
    adr = replay.room.qpos_adr[1]
    on = [(t, q) for t, q, light in trace if light]
    off = [(t, q) for t, q, light in trace if not light and np.linalg.norm(q[adr] - home) > 1.5]
    assert on and off
    for t, q, light in trace:
        if light:
            assert np.linalg.norm(q[adr] - home) < replay.zone
    pics = []
    for t, q in (on[0], off[0]):
        blocks, carried, _ = replay.state_at(t)
        pics.append(renderer.render(render.Frame(t, q, blocks, carried, t == on[0][0])))
    lit, dark = (_patch(p, renderer.project_sa(renderer.light_xy())) for p in pics)
    assert lit[0] > dark[0] + 80  # red channel
    assert lit[0] > 2 * lit[1]
    lit_room, dark_room = (_patch(p, renderer.project_room(renderer.light_xy()), 1) for p in pics)
    assert lit_room[0] > dark_room[0] + 50


def test_placed_block_colour_appears_at_its_spot(replay, renderer, scen):
    placed = [a for a in replay.acts if replay._kind(a) == "place" and a.t_end <= T_END and not a.wrong]
    a = placed[0]
    blocks, carried, _ = replay.state_at(a.t_end + 0.5)
    assert blocks[a.spot] == replay.block_color(a)
    before, _, _ = replay.state_at(a.t_end - 0.5)
    assert before[a.spot] == -1
    q = replay.room.home_qpos
    r, c = renderer.project_sa(renderer.spot_xy[a.spot])
    rc = (r, c + int(round(0.75 * render.BLOCK_HALF_M * renderer.sa_view.px_per_m)))
    with_block = _patch(renderer.render(render.Frame(0, q, blocks, carried, False)), rc, 0)
    without = _patch(renderer.render(render.Frame(0, q, before, carried, False)), rc, 0)
    assert np.abs(with_block - without).max() > 40
    colors = [_rgb(c) for c in renderer.color_rgba]
    nearest = int(np.argmin([np.linalg.norm(with_block - c) for c in colors]))
    assert nearest == blocks[a.spot]


@pytest.mark.parametrize("spot", [0, 13])
def test_a_wrong_block_shows_its_own_colour_and_is_crossed_out(renderer, scen, spot):
    q = renderer.room.home_qpos
    wrong = (int(scen.colors[spot]) + 1) % task.N_COLORS
    blocks = np.full(task.N_SPOTS, -1, np.int32)
    blocks[spot] = wrong
    img = renderer.render(render.Frame(0, q, blocks, np.full(2, -1), False))
    r, c = renderer.project_sa(renderer.spot_xy[spot])
    colors = [_rgb(x) for x in renderer.color_rgba]
    # Beside the cross (which runs along the diagonals) the block's own colour shows.
    off = int(round(0.75 * render.BLOCK_HALF_M * renderer.sa_view.px_per_m))
    side = _patch(img, (r, c + off), 0)
    assert int(np.argmin([np.linalg.norm(side - x) for x in colors])) == wrong
    centre = _patch(img, (r, c), 0)
    assert centre[0] > 150 and centre[1] < 60 and centre[2] < 60  # the red cross


def test_frame_times_cover_the_episode_within_the_cap():
    t = render.frame_times(100.0, 2.0, 400, 0.05)
    assert t[0] == 0 and t[-1] == pytest.approx(100.0) and np.allclose(np.diff(t), 2.0)
    t = render.frame_times(1000.0, 0.5, 101, 0.05)
    assert len(t) == 101 and t[-1] == pytest.approx(1000.0)
    t = render.frame_times(10.0, 0.01, 1000, 0.05)
    assert np.allclose(np.diff(t), 0.05)  # never finer than a model step


@pytest.mark.parametrize(
    "override, words",
    [
        ("render.height=10", ["render.height=10", ">= 120 and <= 2160"]),
        ("render.frame_period_s=0", ["render.frame_period_s=0", "> 0"]),
        ("render.max_frames=0", ["render.max_frames=0", ">= 1"]),
        ("render.fps=500", ["render.fps=500", "(0, 100]"]),
        ("episode_index=-1", ["episode_index=-1", ">= 0"]),
    ],
)
@pytest.mark.slow
def test_bad_render_values_fail_with_a_message(override, words, tmp_path):
    p = hrcsim("render", override, f"out={tmp_path}")
    assert p.returncode == 2
    msg = p.stdout + p.stderr
    assert "Traceback" not in msg
    for w in words:
        assert w in msg
    assert not (tmp_path / "gantt.png").exists()


@pytest.mark.slow
def test_a_gl_backend_that_cannot_render_is_a_clear_error(tmp_path):
    """A windowed backend without a display: one message naming it, exit 2, before any simulation."""
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["MUJOCO_GL"] = "glfw"
    p = hrcsim("render", f"out={tmp_path}", env=env)
    assert p.returncode == 2
    msg = p.stdout + p.stderr
    assert "MUJOCO_GL=glfw" in msg and "Traceback" not in msg
    assert not (tmp_path / "gantt.png").exists()


def test_trail_is_the_last_half_minute_of_the_replayed_path(replay, trace):
    t, q, _ = trace[-1]
    tr = replay.trail(t)
    assert len(tr) == int(render.TRAIL_S / render.TRAIL_EVERY_S) + 1
    assert np.allclose(tr[-1], q[replay.room.qpos_adr])  # it ends where the agents are
    assert np.allclose(replay.trail(0.0), replay.room.home_qpos[replay.room.qpos_adr][None])
