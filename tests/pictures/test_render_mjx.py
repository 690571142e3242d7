"""Pictures of a ``dynamics=mjx`` episode show the MJX positions the simulation stepped.

The episode (a leading, error-prone human) is simulated three ways from the
same config: ``simulate`` (the batch run: its action log), the traced
rollout the renderer draws from (``pictures.trace``), and the engine's own
batch round function ``advance`` driven round by round, whose state at the
end of each round (the next robot decision, often with an agent on its way)
gives MJX-stepped positions at those times. Rendering is real MuJoCo with
the offscreen GL backend (skipped, with the reason, where none works).
"""

from __future__ import annotations

import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
import pytest
from PIL import Image

from conftest import compose_cfg
from hrcsim.dynamics import mjx as mjx_dyn
from hrcsim.dynamics import mjx_trip
from hrcsim.dynamics import room as room_lib
from hrcsim.model import scenario
from hrcsim.pictures import render, trace as trace_lib
from hrcsim.run import engine, population, simulate
from picture_checks import decode_mp4, gl  # noqa: F401 - gl is a fixture

OVERRIDES = ("dynamics=mjx", "solver.processes=1", "human.p_follow=0.3", "human.p_error=0.4", "seed=3")
T_END = 60.0
PERIOD = 2.0
HEIGHT = 240
LEGS_EACH = 3  # legs re-stepped per agent and direction
POS_TOL_M = 1e-5  # float32 over a few hundred steps


@pytest.fixture(scope="module")
def cfg():
    return compose_cfg(*OVERRIDES, f"render.t_end_s={T_END}", f"render.frame_period_s={PERIOD}",
                       f"render.height={HEIGHT}", "render.fps=5", "render.frames=false")


@pytest.fixture(scope="module")
def cell(cfg):
    return population.cell_from_config(cfg.human, cfg.planner)


@pytest.fixture(scope="module")
def batch_run(cfg, cell):
    table = population.EpisodeTable(cell=np.array([0]), index=np.array([0]), cells=(cell,))
    return simulate.simulate(cfg, [cell], table=table)


@pytest.fixture(scope="module")
def traced(cfg, cell):
    return trace_lib.trace_episode(cfg, cell, 0)


@pytest.fixture(scope="module")
def stepped(cfg, cell):
    """(t, qpos, qvel) of episode 0 at the end of every round, from the engine's batch ``advance``."""
    _, eng, pool = simulate.build(cfg)
    table = population.EpisodeTable(cell=np.array([0]), index=np.array([0]), cells=(cell,))
    ep = population.params(table, np.arange(1), int(cfg.seed))
    ep = ep._replace(dyn=jnp.asarray(eng.dyn.episode_data(np.asarray(ep.human.speed)), jnp.float32))
    s = eng.init(ep)
    out = []
    try:
        for _ in range(simulate.max_rounds(cfg)):
            s = eng.advance(ep, s)
            h = jax.device_get(s)
            out.append((float(h.t[0]), np.asarray(h.phys.qpos[0]), np.asarray(h.phys.qvel[0])))
            s = simulate.plan_pending(eng, pool, ep, s, 1)
            if s is None:
                break
    finally:
        pool.close()
    return out


def _playback(cfg, traced, speed):
    scen = scenario.build(cfg.scenario, cfg.robot, float(cfg.planner.assumed_human_speed))
    return render.Playback(room_lib.load(), traced.actions, scen.colors, dict(cfg.scenario.human_table),
                           dict(cfg.scenario.robot_table), speed, cfg.scenario.d_handle_m,
                           cfg.dynamics.robot_speed_mps, cfg.dynamics.red_light_zone_m, trace=traced)


@pytest.mark.slow
def test_the_traced_rollout_is_the_simulated_episode(batch_run, traced):
    pd.testing.assert_frame_equal(traced.actions.reset_index(drop=True), batch_run.actions.reset_index(drop=True))
    assert traced.t[0] == 0 and traced.t[-1] == pytest.approx(float(batch_run.episodes.t_end.iloc[0]))


def test_drawn_positions_equal_the_mjx_positions_at_sampled_times(cfg, batch_run, traced, stepped):
    """What the renderer poses the agents at (``Playback.run``) is the MJX state at each round's end."""
    play = _playback(cfg, traced, float(batch_run.episodes.speed.iloc[0]))
    times = np.array([t for t, _, _ in stepped])
    drawn = np.array([q for _, q, _ in play.run(times)])
    want = np.array([q for _, q, _ in stepped])
    assert len(times) >= 8 and times[-1] > 300
    np.testing.assert_array_equal(drawn, want.astype(drawn.dtype))
    # Not only the start: the human stands elsewhere than at home at some of them.
    home = play.room.home_stand(room_lib.HUMAN)
    assert (np.linalg.norm(want[:, play.room.qpos_adr[0]] - home, axis=-1) > 1.0).any()


def _legs(traced, dyn, acts, agent, walking_phase, first):
    """The first ``first`` legs of ``agent`` walked in ``walking_phase``: (place, start record, records)."""
    from hrcsim.model import task

    ph = traced.h_ph if agent == 0 else traced.r_ph
    moved = np.concatenate([[False], ph[:-1] == walking_phase])  # record i's operation started walking
    out = []
    for a in acts:
        if a.agent != agent or a.spot < 0 or a.act not in (
                (task.H_DO, task.H_DO_ASSIGNED, task.H_RETURN) if agent == 0
                else (task.R_DO, task.R_DO_ASSIGNED, task.R_RETURN)):
            continue
        idx = np.nonzero(moved & (traced.t > a.t_start) & (traced.t <= a.t_end + 1e-6))[0]
        if len(idx) == 0:
            continue
        run = idx[: int(np.argmax(np.diff(np.append(idx, -1)) != 1)) + 1]  # the first consecutive run
        # A leg that starts at a decision: its first step's record follows one of another phase.
        i = run[0] - 1
        xy = traced.qpos[:, np.asarray(dyn.qpos_adr)[agent]]
        if traced.t[i] > a.t_start and np.any(xy[i] != xy[i - 1]):
            run = np.concatenate([[i], run])
        if agent == 0:
            place = int(dyn.human_place_of(a.spot, a.color))
        elif a.act == task.R_RETURN:
            place = int(dyn.robot_return_place[a.spot])
        else:
            place = int(dyn.robot_place_spot[a.spot])
        out.append((place, run[0] - 1, run))
        if len(out) == first:
            break
    return out


@pytest.mark.slow
def test_traced_legs_are_the_legs_mjx_steps(cfg, batch_run, traced):
    """Each leg of the trace, re-stepped on its own with MJX (``mjx_trip.trip_trace``) from its start."""
    _, eng, _ = simulate.build(cfg)
    dyn = eng.dyn
    play = _playback(cfg, traced, float(batch_run.episodes.speed.iloc[0]))
    cap = [float(dyn.human_cap(float(batch_run.episodes.speed.iloc[0]))), float(dyn.robot_cap())]
    legs = []
    for agent in (room_lib.HUMAN, room_lib.ROBOT):
        for phase, leg in (((mjx_dyn.HP_OUT, mjx_dyn.OUTBOUND), (mjx_dyn.HP_BACK, mjx_dyn.BACK)) if agent == 0
                           else ((mjx_dyn.RP_OUT, mjx_dyn.OUTBOUND), (mjx_dyn.RP_BACK, mjx_dyn.BACK))):
            legs += [(agent, leg, *x) for x in _legs(traced, dyn, play.acts, agent, phase, LEGS_EACH)]
    assert len(legs) == 4 * LEGS_EACH
    n_max = int(np.ceil(max(len(r) for *_, r in legs) / 100.0)) * 100
    step = jax.jit(lambda data, wp, n, c, params: mjx_trip.trip_trace(dyn.mx, data, wp, n, c, params, n_max))
    for agent, leg, place, start, run in legs:
        assert np.allclose(np.diff(traced.t[run]), dyn.period, atol=1e-3)  # one control period each
        data = dyn.sim.with_positions(dyn._home, jnp.asarray(traced.qpos[start][dyn.qpos_adr], jnp.float32))
        _, _, pos = step(data, dyn.legs[agent, place, leg], dyn.n_legs[agent, place, leg], jnp.float32(cap[agent]),
                         dyn.params[agent])
        got = traced.qpos[run][:, dyn.qpos_adr[agent]]
        np.testing.assert_allclose(got, np.asarray(pos)[: len(run)], atol=POS_TOL_M)
        assert np.linalg.norm(got[-1] - np.asarray(dyn.legs[agent, place, leg][dyn.n_legs[agent, place, leg] - 1])) \
            < mjx_trip.ARRIVE_TOL_M  # it ends at the leg's stand point


def test_between_records_positions_are_interpolated(traced):
    i = int(np.nonzero(np.diff(traced.t) > 0)[0][len(traced.t) // 2])
    t0, t1 = traced.t[i], traced.t[i + 1]
    np.testing.assert_allclose(traced.qpos_at((t0 + t1) / 2), (traced.qpos[i] + traced.qpos[i + 1]) / 2, atol=1e-9)
    np.testing.assert_array_equal(traced.qpos_at(t1), traced.qpos[i + 1])
    np.testing.assert_array_equal(traced.qpos_at(1e9), traced.qpos[-1])


def test_carried_blocks_follow_the_recorded_phases(cfg, batch_run, traced):
    """A placing human carries its block from the recorded turn at its table (phase HP_BACK) on."""
    play = _playback(cfg, traced, float(batch_run.episodes.speed.iloc[0]))
    placing = [a for a in play.acts if a.agent == 0 and play._kind(a) == "place"]
    assert placing
    for a in placing[:5]:
        turn = play._back_move_t(a)
        assert turn is not None and a.t_start < turn < a.t_end
        i = int(np.searchsorted(traced.t, turn))
        assert traced.h_ph[i] == mjx_dyn.HP_BACK and traced.h_ph[i - 1] != mjx_dyn.HP_BACK
        assert play.state_at(turn - traced.period_s)[1][0] == -1
        assert play.state_at(turn)[1][0] == play.block_color(a)


def test_frames_and_mp4_of_the_mjx_episode(gl, cfg, batch_run, traced, stepped, tmp_path):
    scen = scenario.build(cfg.scenario, cfg.robot, float(cfg.planner.assumed_human_speed))
    pics = render.render_episode(traced.actions, scen.colors, cfg.scenario, float(batch_run.episodes.speed.iloc[0]),
                                 cfg.render, tmp_path, robot_speed=cfg.dynamics.robot_speed_mps,
                                 red_light_zone_m=cfg.dynamics.red_light_zone_m, trace=traced)
    assert pics.source.startswith("MJX positions")
    assert len(pics.times) == int(T_END / PERIOD) + 1
    for f in pics.states:
        np.testing.assert_array_equal(f.qpos, traced.qpos_at(f.t))
        assert f.lines[-1] == f"agents drawn from: {pics.source}"
    # Frames at a sampled time show the stepped positions.
    for t, q, _ in stepped:
        for f in pics.states:
            if abs(f.t - t) < 1e-6:
                np.testing.assert_array_equal(f.qpos, q.astype(f.qpos.dtype))
    with Image.open(pics.gif) as g:
        assert g.n_frames == len(pics.times)
        size = g.size
    n, mp4_size = decode_mp4(pics.mp4)
    assert n == len(pics.times)
    assert mp4_size == render.even_size(*size)


def _hrcsim(*args):
    return subprocess.run([sys.executable, "-m", "hrcsim.cli", *args], capture_output=True, text=True, timeout=600)


@pytest.mark.slow
def test_cli_draws_a_mjx_episode_from_its_trace(gl, tmp_path):
    p = _hrcsim("render", *OVERRIDES, "episode_index=0", f"out={tmp_path}", "render.t_end_s=20",
                "render.frame_period_s=4", f"render.height={HEIGHT}", "render.fps=5")
    assert p.returncode == 0, p.stderr
    assert "recorded the MJX positions of episode 0" in p.stdout
    assert "agents drawn from: MJX positions (dynamics=mjx)" in p.stdout
    frames = sorted((tmp_path / "frames").glob("frame_*.png"))
    assert len(frames) == 6
    with Image.open(frames[0]) as f0:
        size = f0.size
    assert decode_mp4(tmp_path / "room.mp4") == (6, render.even_size(*size))


@pytest.mark.parametrize("dynamics", ["mjx", "event"])
@pytest.mark.slow
def test_pictures_of_another_world_are_refused_and_its_charts_drawn(tmp_path, dynamics):
    p = _hrcsim("render", "scenario=sim2022", f"dynamics={dynamics}", f"out={tmp_path / 'pics'}")
    assert p.returncode == 2
    msg = p.stdout + p.stderr
    assert "scenario=sim2022: the room pictures draw the kitting room only" in msg and "Traceback" not in msg
    assert not (tmp_path / "pics" / "gantt.png").exists()
    if dynamics == "mjx":
        return  # the charts of an mjx episode are drawn as those of an event one (an MJX compile spared)
    p = _hrcsim("render", "scenario=sim2022", f"dynamics={dynamics}", "render.frames=false", "render.gif=false",
                f"out={tmp_path / 'charts'}")
    assert p.returncode == 0, p.stdout + p.stderr
    assert (tmp_path / "charts" / "gantt.png").exists() and not (tmp_path / "charts" / "frames").exists()
