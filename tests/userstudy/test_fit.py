"""The population fitted to the study sessions."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hrcsim.userstudy.data import default_study_dir, load_study
from hrcsim.userstudy.fit import fit_population, g_assign, real_summary, sample_humans, session_humans, session_rates

STUDY = default_study_dir()
DEV = STUDY / "dev"
needs_dev = pytest.mark.skipif(not DEV.is_dir(), reason=f"study data not found at {DEV}")


@pytest.fixture(scope="module")
def dev():
    return load_study(DEV)


@needs_dev
def test_real_summary_means_match_the_reference(dev):
    ref = json.loads((STUDY / "reference_dev.json").read_text())["dev"]["patterns"]
    summ = real_summary(dev).set_index("pattern")
    for pat in ("B", "C", "D"):
        r = ref[pat]
        assert summ.loc[pat, "n_sessions"] == r["n_tasks"]
        assert summ.loc[pat, "robot_assigned_mean"] == pytest.approx(r["robot_assigned_mean"], abs=1e-12)
        assert summ.loc[pat, "robot_assigned_median"] == pytest.approx(r["robot_assigned_median"])
        assert summ.loc[pat, "human_assigned_mean"] == pytest.approx(r["human_assigned_mean"], abs=1e-12)
        assert summ.loc[pat, "human_errors_mean"] == pytest.approx(r["errors_total"] / r["n_tasks"], abs=1e-12)
        assert summ.loc[pat, "oep_mean"] == pytest.approx(r["oep_mean"], abs=1e-9)


@needs_dev
def test_session_rates_are_in_range(dev):
    rates = session_rates(dev)
    assert len(rates) == 69
    for col in ("p_follow", "assign_rate", "p_error", "follow_fraction"):
        vals = rates[col].dropna()
        assert ((vals >= 0) & (vals <= 1)).all(), col
    assert (rates["speed"].dropna() > 0).all()
    assert (rates["human_followed"] <= rates["robot_assigned"]).all()


@needs_dev
def test_sampling_is_seeded_and_bounded(dev):
    fit = fit_population(dev)
    assert set(fit["patterns"]) == {"B", "C", "D"}
    a = sample_humans(fit, "C", 500, seed=3)
    b = sample_humans(fit, "C", 500, seed=3)
    c = sample_humans(fit, "C", 500, seed=4)
    for key in ("p_follow", "p_error", "speed"):
        np.testing.assert_array_equal(a[key], b[key])
        assert a[key].shape == (500,)
        assert np.all(np.isfinite(a[key]))
    assert not np.array_equal(a["p_follow"], c["p_follow"])
    assert np.all((a["p_follow"] >= 0) & (a["p_follow"] <= 1))
    assert np.all((a["p_error"] >= 0) & (a["p_error"] <= 1))
    # Resampling keeps the pattern's mean within a few standard errors.
    m, sd = fit["patterns"]["C"]["mean"]["p_follow"], fit["patterns"]["C"]["sd"]["p_follow"]
    assert abs(a["p_follow"].mean() - m) < 4 * sd / np.sqrt(500) + 0.02
    with pytest.raises(KeyError):
        sample_humans(fit, "A", 1, seed=0)


def test_g_is_the_spec_polynomial():
    assert g_assign(0.0) == pytest.approx(0.9982)
    assert g_assign(1.0) == pytest.approx(0.3636 - 1.356 + 0.9982)


@needs_dev
def test_own_moves_split_into_first_empty_and_queued(dev):
    rates = session_rates(dev)
    assert (rates["own_first"] <= 1).all()
    np.testing.assert_array_equal(rates["own_first"] + rates["own_empty"] + rates["own_queued"], rates["own_moves"])
    for k, n in (("assign_first", "own_first"), ("assign_empty", "own_empty"), ("assign_queued", "own_queued")):
        assert (rates[k] <= rates[n]).all()
    # The queue is reconstructed from the logs: most first moves are assignments (docs/study.md).
    assert rates["assign_first"].sum() / rates["own_first"].sum() > 0.8


@needs_dev
def test_session_humans_are_shrunk_toward_their_pattern(dev):
    rates = session_rates(dev)
    humans = session_humans(rates)
    for p in ("p_follow", "p_assign_first", "p_assign_empty", "p_assign_queued", "p_error"):
        assert humans[p].between(0, 1).all(), p
    # A session with no trials gets its pattern's pooled rate; one with trials lies between its own and it.
    r = rates.copy()
    r.loc[0, ["assign_queued", "own_queued"]] = 0
    h = session_humans(r)
    sub = r[r.pattern == r.pattern[0]]
    pooled = sub["assign_queued"].sum() / sub["own_queued"].sum()
    assert h.loc[0, "p_assign_queued"] == pytest.approx(pooled)
    i = int(np.flatnonzero((r["own_queued"] > 0).to_numpy())[0])
    own = r.loc[i, "assign_queued"] / r.loc[i, "own_queued"]
    pooled_i = r[r.pattern == r.pattern[i]]
    pooled_i = pooled_i["assign_queued"].sum() / pooled_i["own_queued"].sum()
    assert min(own, pooled_i) - 1e-12 <= h.loc[i, "p_assign_queued"] <= max(own, pooled_i) + 1e-12


@needs_dev
def test_fit_on_some_participants_uses_only_theirs(dev):
    ids = sorted(set(dev.tasks["id"]))
    train = ids[::3]
    fit = fit_population(dev, ids=train)
    seen = {i for p in fit["patterns"].values() for i in p["sessions"]["id"]}
    assert seen and seen <= set(train)
    full = fit_population(dev)
    assert sum(p["n_sessions"] for p in full["patterns"].values()) == 69


@needs_dev
def test_assign_time_is_the_measured_gap_in_fit_and_config(dev):
    from omegaconf import OmegaConf

    from hrcsim.config import conf_dir
    from hrcsim.userstudy import fit

    gap = fit.assign_gap_s(dev)
    assert fit.ASSIGN_TIME_S == pytest.approx(gap, abs=0.05)
    study = OmegaConf.load(f"{conf_dir()}/population/study.yaml")
    assert study.human.assign_time_s == pytest.approx(fit.ASSIGN_TIME_S)


def test_logit_shift_moves_rates_monotonically_and_keeps_the_ends():
    from hrcsim.userstudy.fit import shift_logit

    p = np.array([0.0, 0.1, 0.5, 0.9, 1.0])
    np.testing.assert_array_equal(shift_logit(p, 0.0), p)
    up = shift_logit(p, 1.0)
    assert up[0] == 0.0 and up[-1] == 1.0
    assert (up[1:-1] > p[1:-1]).all() and up[2] == pytest.approx(1 / (1 + np.exp(-1.0)))
    np.testing.assert_allclose(shift_logit(up, -1.0), p, atol=1e-12)


@needs_dev
def test_shifted_fit_raises_every_assignment_rate(dev):
    rates = session_rates(dev)
    base, up = session_humans(rates), session_humans(rates, assign_shift=1.0)
    for p in ("p_assign_first", "p_assign_empty", "p_assign_queued"):
        assert (up[p] >= base[p]).all() and (up[p] > base[p]).any()
    np.testing.assert_array_equal(up["p_follow"], base["p_follow"])


@needs_dev
def test_start_delay_is_the_first_decision_after_the_sessions_start(dev):
    """start_delay_s: the human's first decision (its first event less its action time), from the start."""
    from hrcsim.userstudy import compare, fit

    r = session_rates(dev)
    first = dev.human_actions.sort_values("seq").groupby(["id", "task"]).head(1).set_index(["id", "task"])
    start = dev.tasks.set_index(["id", "task"]).t_experiment_start
    r = r.set_index(["id", "task"])
    first_event = first.t - start.loc[first.index]
    delay = r.loc[first.index, "start_delay_s"]
    assert (delay >= 0).all() and (delay <= first_event + 1e-9).all()
    assigned = first.type.isin(fit.OWN_ASSIGN)
    np.testing.assert_allclose(delay[assigned], np.maximum(0.0, first_event[assigned] - fit.ASSIGN_TIME_S))
    # population.start_delay puts each session's delay on its simulated humans, else 0.
    from hrcsim.config import PlannerConfig

    f = fit_population(dev)
    on = compare.cells_for(f, "B", 4, PlannerConfig(), start_delay=True)
    off = compare.cells_for(f, "B", 4, PlannerConfig())
    np.testing.assert_allclose([c.start_s for c in on], f["patterns"]["B"]["sessions"]["start_delay_s"][:4])
    assert all(c.start_s == 0.0 for c in off)


@needs_dev
def test_think_time_is_the_median_time_beyond_the_walk_before_own_placements(dev):
    """think_s: per session, the median over its own placements (not its first event) of the gap from the
    human's previous event less the walk at the session's speed, floored at 0; cells_for puts it on the
    simulated humans only with think_time."""
    from hrcsim.config import PlannerConfig
    from hrcsim.userstudy import compare, fit

    r = session_rates(dev).set_index(["id", "task"])
    assert r.think_s.notna().all() and (r.think_s >= 0).all()
    for (pid, task), h in list(dev.human_actions.groupby(["id", "task"]))[:10]:
        h = h.sort_values("seq")
        speed = r.loc[(pid, task), "speed"]
        excess = [b.t - a.t - (b.travel_distance + fit.D_HANDLE_M) / speed
                  for a, b in zip(h.itertuples(), h.iloc[1:].itertuples()) if b.type in ("Human", "Return")]
        assert r.loc[(pid, task), "think_s"] == pytest.approx(max(float(np.median(excess)), 0.0))
    # A faster walker leaves more of each gap to thinking.
    h = dev.human_actions[(dev.human_actions.id == pid) & (dev.human_actions.task == task)].sort_values("seq")
    args = (h.t.to_numpy(float), list(h.type), h.travel_distance.to_numpy(float))
    assert fit.session_think(*args, 2 * speed) >= fit.session_think(*args, speed)
    assert np.isnan(fit.session_think(*args, float("nan")))
    f = fit_population(dev)
    on = compare.cells_for(f, "C", 5, PlannerConfig(), think_time=True)
    np.testing.assert_allclose([c.think_s for c in on], f["patterns"]["C"]["sessions"]["think_s"][:5])
    assert all(c.think_s == 0.0 for c in compare.cells_for(f, "C", 5, PlannerConfig()))


@needs_dev
def test_study_robot_times_are_the_logged_means(dev):
    from omegaconf import OmegaConf

    from hrcsim.config import conf_dir
    from hrcsim.userstudy import fit

    means = fit.robot_action_means(dev)
    r = dev.robot_actions
    near = r[r.type.isin(fit.ROBOT_PLACE) & (r.travel_distance == 4.0)].action_time
    assert means["RT1"] == pytest.approx(near.mean()) and means["RT1"] > near.median()
    study = OmegaConf.load(f"{conf_dir()}/population/study.yaml")
    for k, v in means.items():
        assert study.robot.measured_s[k] == pytest.approx(v, abs=0.05), k
