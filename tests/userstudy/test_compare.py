"""population=study: synthetic humans fitted to the real sessions, compared with them."""

from __future__ import annotations

import subprocess
import sys

import pandas as pd
import pytest

from hrcsim.userstudy import compare, data as study_data, fit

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
    # Every episode's action log, its rows numbered as the episodes are across the three patterns.
    act = pd.read_parquet(out / "actions.parquet")
    assert set(act.row) == set(ep.row) == set(range(12))
    assert (act.groupby("row").size() == ep.set_index("row").n_actions_logged).all()
    md = (out / "study_comparison.md").read_text()
    assert "simulated mean" in md and "real 95% CI" in md and "KS p" in md
    assert ("failing:" in p.stdout) == (not cmp.passes.all())


@pytest.mark.slow
def test_run_population_study_with_held_out_folds_writes_them(tmp_path):
    out = tmp_path / "study"
    p = subprocess.run(
        [sys.executable, "-m", "hrcsim.cli", "run", "population=study", "n_humans=2", "population.held_out_folds=2",
         "solver.processes=1", f"out={out}", "quiet=true"],
        capture_output=True, text=True, timeout=900,
    )
    assert p.returncode == 0, p.stderr
    held = pd.read_parquet(out / "study_heldout.parquet")
    assert sorted(set(held.fold)) == [0, 1] and len(held) == 2 * 3 * len(compare.COMPARED)
    assert f"held out: {int(held.passes.sum())} of {len(held)} checks pass" in p.stdout
    assert f"in place of the simulated humans: {int(held.train_passes.sum())} of {len(held)} pass" in p.stdout
    assert "held out: health: ok" in p.stdout
    md = (out / "study_heldout.md").read_text()
    assert "| fold | shift |" in md and "training sessions as the model" in md
    import json
    manifest = json.loads((out / "manifest.json").read_text())
    assert "study_heldout.parquet" in json.dumps(manifest)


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
    import numpy as np

    from hrcsim.app import configs

    frames = study_data.load_study(DEV)
    ids = np.array(sorted(set(frames.tasks["id"])))
    folds = np.arange(len(ids)) % 3
    obj = configs.prepare(configs.compose(["population=study", "planner=adaptive", "dynamics=event", "n_humans=6",
                                           "solver.processes=1", f"population.data={DEV}"]))
    # Two grid values of the shift keep the test short; each fold calibrates on its training sessions.
    held, eps = compare.held_out(obj, obj.planner, 3, shifts=compare.SHIFT_GRID[1:3])
    assert sorted(set(eps.fold)) == [0, 1, 2] and len(eps) == 3 * 3 * 6 and (eps.status == "done").all()
    assert sorted(set(held.fold)) == [0, 1, 2] and set(held["shift"]) <= set(compare.SHIFT_GRID[1:3])
    for k, g in held.groupby("fold"):
        n_test = frames.tasks[frames.tasks["id"].isin(ids[folds == k])].groupby("pattern").size()
        for pat, h in g.groupby("pattern"):
            assert (h.n_real == n_test[pat]).all() and (h.n_sim == 6).all()
        assert g.inside_ci.dtype == bool and g.ks_p.notna().sum() == 6
    # The fold's real sample is its own sessions, not all of dev: fold means differ from each other.
    means = held[held.metric == "makespan"].pivot(index="fold", columns="pattern", values="real_mean")
    assert means.nunique().min() == 3
    assert all(f.startswith("fold ") for f in compare.failures(held))
    # The ceiling: the training sessions' real means, checked against the fold as the simulation is.
    assert held.train_passes.dtype == bool and held.train_mean.notna().all()
    rates = fit.session_rates(frames)
    b0 = rates[rates["id"].isin(ids[folds != 0]) & (rates["pattern"] == "B")]["robot_assigned"].mean()
    row = held[(held.fold == 0) & (held.pattern == "B") & (held.metric == "n_assigned_to_human")]
    assert float(row.train_mean.iloc[0]) == pytest.approx(b0)
    assert "| fold | shift |" in compare.markdown(held)
