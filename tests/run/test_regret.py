"""planner=oracle and the regret against it (hrcsim.run.regret): the same humans, other plans."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from conftest import compose_cfg
from hrcsim.run import population, regret, simulate

N = 60  # humans a cell: enough for the interval of a paired mean difference


def _cells(cfg, names, levels):
    """Cells of the named planners (their packaged presets) at each (P_follow, P_error)."""
    planners = {n: compose_cfg("scenario=sim2022", f"planner={n}").planner for n in set(names)}
    return [dataclasses.replace(population.cell_from_config(cfg.human, planners[n]), p_follow=pf, p_error=pe)
            for pf, pe in levels for n in names]


@pytest.fixture(scope="module")
def runs():
    cfg = compose_cfg("scenario=sim2022", "solver.processes=1")
    levels = [(0.3, 0.8), (0.9, 0.1)]
    cells = _cells(cfg, ["oracle", "adaptive", "oracle"], levels)
    return simulate.simulate(cfg, cells, N).episodes, levels


def _cell(df, k):
    return df[df.cell == k].reset_index(drop=True)


@pytest.mark.slow
def test_the_oracle_plans_with_the_true_values(runs):
    df, _ = runs
    tr_cfg = compose_cfg("scenario=sim2022", "planner=oracle", "human.p_follow=0.3", "human.p_error=0.8")
    r = simulate.simulate(tr_cfg, [population.cell_from_config(tr_cfg.human, tr_cfg.planner)], 4)
    assert np.allclose(r.trajectories.p_f, 0.3) and np.allclose(r.trajectories.p_e, 0.8)
    # Its beliefs still learn: they are recorded, not used.
    assert not np.allclose(r.episodes.final_p_e, 0.8)


def test_the_oracle_has_no_regret_against_itself(runs):
    df, levels = runs
    for j in range(len(levels)):
        a, b = _cell(df, 3 * j), _cell(df, 3 * j + 2)  # two oracle cells of the same humans
        r = regret.paired(a, b)
        assert len(r) == N
        assert (r.drop(columns="episode").to_numpy() == 0).all()


def test_the_oracle_follows_a_human_who_changes():
    cfg = compose_cfg("scenario=sim2022", "planner=oracle", "human.p_follow=0.3", "human.p_error=0.4",
                      "human.drift.at_fraction=0.5", "human.drift.p_follow=0.9", "human.drift.p_error=0.1")
    r = simulate.simulate(cfg, [population.cell_from_config(cfg.human, cfg.planner)], 6)
    tr = r.trajectories.merge(r.episodes[["episode", "t_drift"]].rename(columns={"episode": "row"}), on="row")
    assert np.isfinite(r.episodes.t_drift).all()
    after = tr.t > tr.t_drift
    assert after.any() and (~after).any()
    assert np.allclose(tr.p_f[~after], 0.3) and np.allclose(tr.p_e[~after], 0.4)
    # The change happens at a human decision (t_drift); every plan after it uses the new values.
    assert np.allclose(tr.p_f[after], 0.9) and np.allclose(tr.p_e[after], 0.1)


def test_regret_refuses_episodes_of_other_humans(runs):
    df, _ = runs
    a, b = _cell(df, 0), _cell(df, 3)  # other levels: other humans
    with pytest.raises(ValueError, match="another human"):
        regret.paired(a, b)
    with pytest.raises(ValueError, match="in one table only"):
        regret.paired(a.iloc[:-1], _cell(df, 2))


def test_oracle_needs_its_name():
    from hrcsim import validate

    with pytest.raises(Exception, match="planner.oracle=True"):
        validate.check(compose_cfg("planner=adaptive", "planner.oracle=true"))


def test_a_gradual_drift_moves_the_humans_values_along_the_path():
    # The oracle plans with the human's current values, so its trajectory shows them decision by decision.
    cfg = compose_cfg("scenario=sim2022", "planner=oracle", "human.p_follow=0.3", "human.p_error=0.8",
                      "human.drift.at_fraction=0.2", "human.drift.to_fraction=0.8", "human.drift.p_follow=0.9",
                      "human.drift.p_error=0.2")
    r = simulate.simulate(cfg, [population.cell_from_config(cfg.human, cfg.planner)], 6)
    assert (r.episodes.drift_to == 0.8).all()
    for _, g in r.trajectories.groupby("row"):
        pf, pe = g.sort_values("t").p_f.to_numpy(), g.sort_values("t").p_e.to_numpy()
        assert pf[0] == pytest.approx(0.3) and pe[0] == pytest.approx(0.8)
        assert (np.diff(pf) >= -1e-6).all() and (np.diff(pe) <= 1e-6).all()  # monotone along the path
        assert ((pf > 0.3 + 1e-3) & (pf < 0.9 - 1e-3)).any()  # values between the ends occur
        # On the path p_follow and p_error move together: (p_f - 0.3) / 0.6 = (0.8 - p_e) / 0.6.
        np.testing.assert_allclose((pf - 0.3) / 0.6, (0.8 - pe) / 0.6, atol=1e-5)
