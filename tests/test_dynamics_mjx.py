"""The mjx dynamics backend: trip times from the MJX room, plugged into the engine."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import compose_cfg
from hrcsim import dynamics, population, scenario, simulate, task


@pytest.fixture(scope="module")
def backend():
    cfg = compose_cfg("dynamics=mjx")
    scen = scenario.build(cfg.scenario, cfg.robot)
    return cfg, scen, dynamics.make(cfg.dynamics, scen, cfg.human, cfg.robot)


def test_human_trips_come_from_the_simulation(backend):
    cfg, scen, dyn = backend
    speeds = np.array([1.2, 0.7, 1.2, 1.5], np.float32)
    d = dyn.episode_data(speeds)
    exact = scen.human_trip_m[None, :] / speeds[:, None]
    assert d.shape == (4, task.N_COLORS)
    # Physical acceleration and braking: slower than distance/speed, by about a second at most.
    assert (d > exact).all() and (d < exact + 1.5).all()
    assert np.array_equal(d[0], d[2])  # one trip per distinct speed
    assert (d[1] > d[0]).all() and (d[3] < d[0]).all()


def test_robot_red_light_interval_is_inside_the_action(backend):
    import jax
    import jax.numpy as jnp

    _, _, dyn = backend
    key = jax.random.PRNGKey(0)
    for act in (task.R_DO, task.R_RETURN):
        for spot in range(task.N_SPOTS):
            d, s0, s1 = (float(x) for x in dyn.robot_timing(jnp.int32(act), jnp.int32(spot), key))
            assert 0 <= s0 < s1 <= d
            assert s1 - s0 >= dyn.sa_dwell  # the dwell at SA plus the time inside the zone


@pytest.mark.slow
def test_mjx_episodes_complete_and_respect_the_red_light():
    cfg = compose_cfg("dynamics=mjx", "solver.processes=1", "human.p_follow=0.6", "human.p_error=0.4")
    r = simulate.simulate(cfg, [population.cell_from_config(cfg.human, cfg.planner)], 8)
    assert (r.episodes.status == "done").all() and (r.episodes.dynamics == "mjx").all()
    acts = r.actions
    placing = {task.H_DO, task.H_DO_ASSIGNED, task.H_RETURN}
    for _, a in acts.groupby("row"):
        robot = a[(a.agent == 1) & a.sa_start.notna()]
        human_sa = a[(a.agent == 0) & a.act.isin(placing)].t_end.to_numpy()
        for s0, s1 in zip(robot.sa_start, robot.sa_end):
            assert not ((human_sa > s0 + 1e-4) & (human_sa < s1 - 1e-4)).any()
