"""simulate.build: one engine per process for the cells of a sweep."""

from __future__ import annotations

import pytest

from conftest import compose_cfg
from hrcsim.planning import pool
from hrcsim.run import population, simulate


def _cfg(*overrides):
    return compose_cfg("dynamics=event", "solver.processes=1", "n_humans=6", *overrides)


def test_cells_that_differ_in_per_episode_data_share_an_engine():
    simulate._ENGINES.clear()
    a = simulate.build(_cfg("human.p_follow=0.3", "human.p_error=0.8"))[1]
    b = simulate.build(_cfg("human.p_follow=0.9", "human.p_error=0.1", "human.speed=0.7", "planner=nonadaptive_e0"))[1]
    assert a is b
    assert simulate.build(_cfg("human.p_reject=0.2"))[1] is not a  # a constant of the human model
    assert simulate.build(_cfg("dynamics.kinematics=nominal"))[1] is not a
    assert simulate.build(_cfg("robot.sa_dwell_s=5"))[1] is not a
    assert len(simulate._ENGINES) <= simulate.ENGINES_KEPT


def test_a_reused_engine_gives_the_records_of_a_fresh_one():
    cfg = _cfg("human.p_follow=0.6", "human.p_error=0.4")
    cell = population.cell_from_config(cfg.human, cfg.planner)
    simulate._ENGINES.clear()
    pool.clear_shared_plans()
    fresh = simulate.simulate(cfg, [cell], 6).episodes
    other = _cfg("human.p_follow=0.9", "human.p_error=0.8")
    simulate.simulate(other, [population.cell_from_config(other.human, other.planner)], 6)
    again = simulate.simulate(cfg, [cell], 6).episodes
    cols = [c for c in fresh.columns if c != "cache_hits"]
    assert fresh[cols].equals(again[cols])


@pytest.mark.slow
def test_only_the_first_run_of_an_engine_at_a_batch_shape_reports_compilation():
    cfg = _cfg("human.p_follow=0.6", "human.p_error=0.4", "batch_size=3")
    cell = population.cell_from_config(cfg.human, cfg.planner)
    simulate._ENGINES.clear()
    first = simulate.simulate(cfg, [cell], 6).timing  # two batches of 3: the second is not compilation
    again = simulate.simulate(cfg, [cell], 6).timing  # the same engine and shape, already compiled
    assert first.compile_s > 0 and first.stepping_s > 0
    assert again.compile_s == 0.0 and again.stepping_s > 0
    other = simulate.simulate(_cfg("batch_size=2"), [cell], 2).timing  # a new batch shape compiles anew
    assert other.compile_s > 0


def test_a_changing_human_is_recorded_with_when_and_to_what_it_changed():
    """human.drift in the episode table: its fraction and values, and the time the change happened (NaN
    columns for a constant human)."""
    import numpy as np

    cfg = compose_cfg("solver.processes=1", "human.p_follow=0.3", "human.drift.at_fraction=0.5",
                      "human.drift.p_follow=0.9")
    cells = [population.cell_from_config(cfg.human, cfg.planner)]
    r = simulate.simulate(cfg, cells, 4)
    ep = r.episodes
    assert (ep.drift_at == 0.5).all() and (ep.p_follow_after == 0.9).all() and ep.p_error_after.isna().all()
    assert ((ep.t_drift > 0) & (ep.t_drift < ep.t_end)).all()
    plain = simulate.simulate(compose_cfg("solver.processes=1"), [population.cell_from_config(
        compose_cfg().human, compose_cfg().planner)], 2).episodes
    assert plain[["drift_at", "p_follow_after", "p_error_after", "t_drift"]].isna().all().all()
    assert np.isnan(plain.t_drift).all()
