"""population=study: synthetic humans fitted to the real sessions, compared with them."""

from __future__ import annotations

import subprocess
import sys

import pandas as pd
import pytest

from hrcsim.userstudy import data as study_data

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
    assert set(cmp.metric) == {"n_assigned_to_human", "n_assigned_to_robot", "n_human_errors", "oep"}
    # The real side comes from the logs: robot assignments per pattern (reference means).
    real = cmp[cmp.metric == "n_assigned_to_human"].set_index("pattern").real_mean
    assert real["B"] == pytest.approx(6.478, abs=1e-3) and real["C"] == pytest.approx(5.348, abs=1e-3)
    ep = pd.read_parquet(out / "episodes.parquet")
    assert len(ep) == 12 and set(ep.pattern) == {"B", "C", "D"}
    assert ep.speed.nunique() > 1 and ep.p_assign.notna().all()
    assert (ep.status == "done").all()
    assert "simulated mean" in (out / "study_comparison.md").read_text()
