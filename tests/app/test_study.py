"""hrcsim study writes a sweep's folder: one verified cell folder per cell, which hrcsim report reads."""

from __future__ import annotations

import pytest

import json
import subprocess
import sys

import pandas as pd

from hrcsim.run import manifest

GRID = ["study.p_follow=[0.3]", "study.p_error=[0.1,0.8]", "study.planners=[adaptive,nonadaptive_e0]"]
FAST = ["n_humans=3", "dynamics=event", "solver.processes=1", "quiet=true"]


def hrcsim(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "hrcsim.cli", *args], capture_output=True, text=True,
                          timeout=600, cwd=cwd)


@pytest.mark.slow
def test_study_writes_cell_folders_that_report_reads_and_that_equal_run(tmp_path):
    out = tmp_path / "study"
    p = hrcsim("study", *GRID, *FAST, f"out={out}")
    assert p.returncode == 0, p.stdout + p.stderr
    names = sorted(d.name for d in out.iterdir() if d.is_dir())
    assert names == ["pf0.3_pe0.1_adaptive", "pf0.3_pe0.1_nonadaptive_e0",
                     "pf0.3_pe0.8_adaptive", "pf0.3_pe0.8_nonadaptive_e0"]  # no batch folder left
    for name in names:
        d = out / name
        m = json.loads((d / "manifest.json").read_text())
        assert manifest.verify(d, m["config_hash"]).ok
        ep = pd.read_parquet(d / "episodes.parquet")
        assert len(ep) == 3 and (ep.planner == name.split("_", 2)[2]).all()
        tr = pd.read_parquet(d / "trajectories.parquet")
        assert set(tr.row) == {0, 1, 2}  # rows of this cell's episode table

    # one cell of the study is the cell hrcsim run computes on its own
    run = tmp_path / "run"
    p = hrcsim("run", "human.p_follow=0.3", "human.p_error=0.8", "planner=nonadaptive_e0", *FAST, f"out={run}")
    assert p.returncode == 0, p.stderr
    cell = out / "pf0.3_pe0.8_nonadaptive_e0"
    for table in ("episodes", "trajectories", "actions"):
        a, b = pd.read_parquet(run / f"{table}.parquet"), pd.read_parquet(cell / f"{table}.parquet")
        # the cell's index in its batch, and the plan-cache hits (the batch shares one cache) differ
        cols = [c for c in a.columns if c not in ("cell", "cache_hits")]
        pd.testing.assert_frame_equal(a[cols], b[cols])

    p = hrcsim("report", str(out))
    assert p.returncode == 0, p.stdout + p.stderr
    assert "4 cells from" in p.stdout and "left out" not in p.stderr
    assert (out / "table3.md").exists() and (out / "figures" / "color_split.png").exists()


@pytest.mark.slow
def test_study_cells_record_the_preset_and_overrides_they_ran_with(tmp_path):
    """A study cell's manifest holds the planner the batch ran (the scenario preset's and the
    command line's planner keys), so hrcsim run of that cell with the same keys finds it done."""
    out = tmp_path / "study"
    keys = ["scenario=sim2022", "planner.cf_factor=20"]
    p = hrcsim("study", "study.p_follow=[0.3]", "study.p_error=[0.8]", "study.planners=[adaptive,nonadaptive_e0]",
               *keys, *FAST, f"out={out}")
    assert p.returncode == 0, p.stdout + p.stderr
    for name, adaptive in (("pf0.3_pe0.8_adaptive", True), ("pf0.3_pe0.8_nonadaptive_e0", False)):
        planner = json.loads((out / name / "manifest.json").read_text())["config"]["planner"]
        assert planner["cf_factor"] == 20 and planner["adaptive"] is adaptive
        assert planner["robot_switch"] == "tr_pf" and planner["fixed_allocation"] == "reference_pe"  # sim2022's
    p = hrcsim("run", "human.p_follow=0.3", "human.p_error=0.8", "planner=nonadaptive_e0", *keys, *FAST,
               f"out={out / 'pf0.3_pe0.8_nonadaptive_e0'}")
    assert p.returncode == 0 and "skipped" in p.stdout, p.stdout + p.stderr  # the same config, the same hash


@pytest.mark.slow
def test_study_into_a_sweep_folder_of_another_config_is_refused(tmp_path):
    """Cell folders of another config (a sweep's) are never replaced without --force."""
    out = tmp_path / "sweep"
    f = tmp_path / "s.yaml"
    f.write_text("params:\n  human.p_error: [0.1]\n  planner: [adaptive]\n")
    p = hrcsim("sweep", str(f), "human.p_follow=0.3", "n_humans=2", *FAST[1:], f"out={out}")
    assert p.returncode == 0, p.stdout + p.stderr
    cell = out / "pf0.3_pe0.1_adaptive"
    before = (cell / "manifest.json").read_bytes()
    p = hrcsim("study", *GRID, *FAST, f"out={out}")  # n_humans=3: another config in that cell's folder
    assert p.returncode == 2 and "1 of 4 cell folders hold the results of another config" in p.stderr, p.stderr
    assert "n_humans: 2 -> 3" in p.stderr and (cell / "manifest.json").read_bytes() == before
    p = hrcsim("study", *GRID, *FAST, f"out={out}", "--force")
    assert p.returncode == 0, p.stdout + p.stderr
    assert json.loads((cell / "manifest.json").read_text())["n_humans"] == 3
