"""The ``hrcsim`` command as a user runs it: a real process, real Hydra, real Parquet."""

from __future__ import annotations

import subprocess
import sys

import pandas as pd
import pytest

REQUIRED = [
    "p_follow", "p_error", "planner", "seed", "status", "makespan",
    "n_human_errors", "n_assigned_to_human", "n_assigned_to_robot",
]


def hrcsim(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "hrcsim.cli", *args], capture_output=True, text=True, cwd=cwd, timeout=600
    )


def test_run_writes_parquet_and_prints_summary(tmp_path):
    out = tmp_path / "cell"
    p = hrcsim("run", "human.p_follow=0.3", "human.p_error=0.4", "planner=adaptive", "n_humans=3", "seed=0",
               f"out={out}", "quiet=true", "solver.processes=1", "dynamics=event")
    assert p.returncode == 0, p.stderr
    assert "n_human_errors" in p.stdout and "status: done=3" in p.stdout
    df = pd.read_parquet(out / "episodes.parquet")
    assert set(REQUIRED) <= set(df.columns)
    assert len(df) == 3 and (df.p_follow == 0.3).all() and (df.planner == "adaptive").all()
    tr = pd.read_parquet(out / "trajectories.parquet")
    assert set(tr.row) == {0, 1, 2}


def test_help_lists_config_groups():
    p = hrcsim("run", "--help")
    assert p.returncode == 0
    for group in ("scenario", "human", "planner", "dynamics", "solver"):
        assert f"{group}:" in p.stdout
    assert "nonadaptive_e035" in p.stdout


@pytest.mark.parametrize(
    "override, words",
    [
        ("human.p_folow=0.3", ["p_folow"]),
        ("human.p_error=1.4", ["human.p_error=1.4", "[0, 1]"]),
        ("scenario.pattern=Q", ["scenario.pattern='Q'", "'B'"]),
        ("n_humans=0", ["n_humans=0", ">= 1"]),
        ("planner=greedy", ["greedy"]),
        ("devices=two", ["devices='two'", "'all'"]),
        ("devices=3", ["devices='3'", "1 to 1"]),  # more devices than JAX sees (one CPU here)
    ],
)
def test_bad_input_fails_before_work_with_a_message(override, words, tmp_path):
    p = hrcsim("run", override, f"out={tmp_path}")
    assert p.returncode != 0
    msg = p.stdout + p.stderr
    assert "Traceback" not in msg
    for w in words:
        assert w in msg
    assert not (tmp_path / "episodes.parquet").exists()


def test_offline_prints_json():
    import json

    p = hrcsim("offline", "scenario.pattern=C", "human.speed=1.2")
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout.strip().splitlines()[-1])
    assert d["pattern"] == "C" and d["speed"] == 1.2
    assert d["robot"]["pink"] == 4 and sum(d["robot"].values()) == 4
    assert sum(d["human"].values()) == 16


def test_unknown_command():
    p = hrcsim("fly")
    assert p.returncode == 2 and "unknown command" in p.stderr


def test_render_writes_gantt_and_beliefs(tmp_path):
    p = hrcsim("render", "human.p_follow=0.3", "human.p_error=0.4", "episode_index=2", f"out={tmp_path}",
               "solver.processes=1", "render.frames=false", "render.gif=false")  # pictures: test_render.py
    assert p.returncode == 0, p.stderr
    for name in ("gantt.png", "beliefs.png", "actions.csv"):
        assert (tmp_path / name).stat().st_size > 0
    acts = pd.read_csv(tmp_path / "actions.csv")
    assert {"H1", "R1"} <= set(acts.action)


def test_render_with_more_devices_than_jax_sees_fails_with_a_message(tmp_path):
    p = hrcsim("render", "devices=3", "dynamics=event", f"out={tmp_path}", "render.frames=false", "render.gif=false")
    msg = p.stdout + p.stderr
    assert p.returncode == 2 and "Traceback" not in msg
    assert "devices='3'" in msg and "1 to 1" in msg
    assert not (tmp_path / "gantt.png").exists()
