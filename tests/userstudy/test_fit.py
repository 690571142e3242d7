"""The population fitted to the study sessions."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hrcsim.userstudy.data import default_study_dir, load_study
from hrcsim.userstudy.fit import fit_population, g_assign, real_summary, sample_humans, session_rates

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
