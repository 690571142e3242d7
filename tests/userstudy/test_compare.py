"""population=study: synthetic humans fitted to the real sessions, compared with them."""

from __future__ import annotations

import subprocess
import sys

import pandas as pd
import pytest

from hrcsim.userstudy import compare, data as study_data

DEV = study_data.default_study_dir() / "dev"
pytestmark = pytest.mark.skipif(not DEV.is_dir(), reason="study data not beside the repository")


def test_run_population_study_writes_the_comparison(tmp_path):
    out = tmp_path / "study"
    p = subprocess.run(
        [sys.executable, "-m", "hrcsim.cli", "run", "population=study", "planner=adaptive", "n_humans=4",
         "solver.processes=1", f"out={out}", "quiet=true", "dynamics=event"],
        capture_output=True, text=True, timeout=600,
    )
    assert p.returncode == 0, p.stderr
    cmp = pd.read_parquet(out / "study_comparison.parquet")
    assert set(cmp.pattern) == {"B", "C", "D"}
    assert set(cmp.metric) == {"n_assigned_to_human", "n_assigned_to_robot", "n_human_errors", "oep", "makespan"}
    # The check columns: the real mean's 95% CI holds the real mean; KS only for the two counts.
    assert (cmp.real_ci_lo <= cmp.real_mean).all() and (cmp.real_mean <= cmp.real_ci_hi).all()
    assert cmp.ks_p.notna().sum() == 6 and set(cmp[cmp.ks_p.notna()].metric) == set(compare.KS_TESTED)
    assert (cmp.passes == (cmp.inside_ci & ~(cmp.ks_p <= compare.KS_ALPHA))).all()
    # The real side comes from the logs: robot assignments per pattern (reference means).
    real = cmp[cmp.metric == "n_assigned_to_human"].set_index("pattern").real_mean
    assert real["B"] == pytest.approx(6.478, abs=1e-3) and real["C"] == pytest.approx(5.348, abs=1e-3)
    ep = pd.read_parquet(out / "episodes.parquet")
    assert len(ep) == 12 and set(ep.pattern) == {"B", "C", "D"}
    assert ep.speed.nunique() > 1 and ep.p_assign.notna().all()
    assert (ep.status == "done").all()
    md = (out / "study_comparison.md").read_text()
    assert "simulated mean" in md and "real 95% CI" in md and "KS p" in md
    assert ("failing:" in p.stdout) == (not cmp.passes.all())


def test_failures_name_the_statistic_and_the_reason():
    cmp = pd.DataFrame([
        dict(pattern="B", metric="n_assigned_to_robot", sim_mean=2.0, real_ci_lo=3.7, real_ci_hi=5.9,
             inside_ci=False, ks_p=0.001),
        dict(pattern="B", metric="oep", sim_mean=0.3, real_ci_lo=0.28, real_ci_hi=0.37, inside_ci=True,
             ks_p=float("nan")),
    ])
    out = compare.failures(cmp)
    assert len(out) == 1 and out[0].startswith("B n_assigned_to_robot") and "KS p = 0.001" in out[0]


@pytest.mark.slow
def test_held_out_folds_fit_on_the_others_and_check_on_their_own():
    """A 3-fold split of the dev participants: humans fitted on two folds, compared with the third."""
    import dataclasses

    import numpy as np

    from hrcsim.app import configs

    frames = study_data.load_study(DEV)
    ids = np.array(sorted(set(frames.tasks["id"])))
    folds = np.arange(len(ids)) % 3
    obj = configs.prepare(configs.compose(["population=study", "planner=adaptive", "dynamics=event", "n_humans=6",
                                           "solver.processes=1", f"population.data={DEV}"]))
    for k in range(3):
        train, test = ids[folds != k], ids[folds == k]
        # The shift is calibrated on the training sessions only (two grid values keep the test short).
        shift, scores = compare.calibrate_shift(obj, obj.planner, fit_ids=train, shifts=compare.SHIFT_GRID[1:3])
        assert set(scores) == set(compare.SHIFT_GRID[1:3]) and scores[shift] == max(scores.values())
        fold = dataclasses.replace(obj, population=dataclasses.replace(obj.population, assign_logit_shift=shift))
        _, _, cmp = compare.run(fold, fold.planner, fit_ids=train, check_ids=test)
        n_test = frames.tasks[frames.tasks["id"].isin(test)].groupby("pattern").size()
        for pat, g in cmp.groupby("pattern"):
            assert (g.n_real == n_test[pat]).all()
            assert (g.n_sim == 6).all()
        assert cmp.inside_ci.dtype == bool and cmp.ks_p.notna().sum() == 6
