"""Replay of the study sessions through hrcsim's estimator."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from hrcsim.userstudy import replay
from hrcsim.userstudy.oep import oep
from hrcsim.userstudy.data import default_study_dir, load_study
from hrcsim.model.task import F_ASSIGN, F_OTHER

STUDY = default_study_dir()
DEV = STUDY / "dev"
needs_dev = pytest.mark.skipif(not DEV.is_dir(), reason=f"study data not found at {DEV}")

# The study robot's constants, restated here so that the test does not read them from the module.
EPS = 1e-3
EMPTY_LEAD = 0.95
GRID_F = np.linspace(0, 1, 6)
GRID_E = np.linspace(0, 1, 11)
FLOAT32_TOL = 1e-5


def _hand_kernel_up() -> np.ndarray:
    """The study robot's skew-normal kernel, by the trapezoid rule on a 0.001 lattice."""
    edges = np.append(GRID_E, 2.0)
    t = np.zeros((11, 11))
    for i in range(11):
        loc = min(1.1, edges[i + 1])
        for j in range(11):
            x = np.arange(edges[j], edges[j + 1] + 0.001, 0.001)
            t[i, j] = np.trapezoid(stats.skewnorm.pdf(x, 0.1, loc=loc, scale=0.1), x)
    return t


def _toy_session() -> replay.Session:
    """Three human actions around one robot assignment.

    t=50   the human assigns a subtask to the robot   -> seen at row 1 (t=100)
    t=100  the robot assigns a subtask to the human (after its row-1 update)
    t=150  the human places a block of its own choice -> row 2 (assignments pending: leading)
    t=250  the human does the robot's assignment      -> row 3 (following)
    """
    return replay.Session(
        id=1, task=1, pattern="B", first_commit_date="2023-06-09", interview_code="L",
        est_t=np.array([0.0, 100.0, 200.0, 300.0]), est_t_norm=np.array([0.0, 1 / 3, 2 / 3, 1.0]),
        est_p_f=np.full(4, np.nan), est_p_e=np.full(4, np.nan), est_repeat=np.zeros(4, int),
        human_t=np.array([50.0, 150.0, 250.0]),
        human_type=["Assigned_to_Robot", "Human", "Assigned_to_Human"],
        human_dist=np.array([0.0, 7.0, 7.0]),
        robot_t=np.array([100.0]), robot_end=np.array([100.1]),
        robot_type=["Assigned_to_Human"], robot_color=["orange"],
        belief_t=np.zeros(0), belief_prob=np.zeros((0, 6)),
    )


def test_toy_session_matches_hand_computed_beliefs():
    s = _toy_session()
    steps = replay.build_steps(s)
    assert [(st.row, st.follow, st.error) for st in steps] == [
        (1, [F_ASSIGN], [False]),
        (2, [F_OTHER], [False]),
        (3, [2], []),  # following; completions of robot assignments are not judged for alpha_e
    ]
    rep = replay.replay_session(s)

    b_f = stats.binom.pmf(np.arange(6), 5, 0.7)
    expected_f = [b_f]
    b_f = b_f * np.maximum(EPS, (1 - GRID_F) * EMPTY_LEAD)  # empty window: an assignment
    expected_f.append(b_f / b_f.sum())
    b_f = expected_f[-1] * np.maximum(EPS, (1 - GRID_F) * (0 + 10 * 1) / (10 * 1))  # window [F1]
    expected_f.append(b_f / b_f.sum())
    # window [F1, F3]: no following in it, so every likelihood is floored and nothing moves.
    b_f = expected_f[-1] * np.maximum(EPS, GRID_F * 0 / (1 + 10 * 1))
    expected_f.append(b_f / b_f.sum())
    np.testing.assert_allclose(rep["b_f"], np.array(expected_f), atol=FLOAT32_TOL)
    np.testing.assert_allclose(rep["p_f"], np.array(expected_f) @ GRID_F, atol=FLOAT32_TOL)

    down = _hand_kernel_up()[::-1, ::-1]
    b_e = stats.binom.pmf(np.arange(11), 10, 0.1)
    e1 = b_e @ down  # empty history: flat likelihood, then the kernel
    e1 /= e1.sum()
    e2 = (e1 * np.maximum(EPS, 1 - GRID_E)) @ down  # one correct action in the window
    e2 /= e2.sum()
    p_e = [b_e @ GRID_E, e1 @ GRID_E, e2 @ GRID_E, e2 @ GRID_E]
    np.testing.assert_allclose(rep["p_e"], p_e, atol=FLOAT32_TOL)


def test_rules_are_checked():
    bad = dataclasses.replace(replay.DEFAULT_RULES, apply_at="never")
    with pytest.raises(ValueError, match="apply_at"):
        replay.build_steps(_toy_session(), bad)


def test_event_time_rule_gives_the_same_toy_observations():
    rules = dataclasses.replace(replay.DEFAULT_RULES, apply_at="event_time")
    steps = replay.build_steps(_toy_session(), rules)
    assert [st.follow for st in steps] == [[F_ASSIGN], [F_OTHER], [2]]


@pytest.fixture(scope="module")
def dev():
    return load_study(DEV)


@needs_dev
def test_logged_oep_is_reproduced_from_logged_p_f(dev):
    ref = pd.read_csv(STUDY / "reference_per_task_dev.csv")
    ref = ref[ref["split"] == "dev"]
    ours = {
        key: oep(g.sort_values("seq")["t_norm"], g.sort_values("seq")["p_f"])
        for key, g in dev.estimates.groupby(["id", "task"])
    }
    diff = [abs(ours[(r.id, r.task)] - r.oep) for r in ref.itertuples()]
    assert len(diff) == 69
    assert max(diff) < 1e-9


@needs_dev
def test_dev_replay_meets_targets(dev):
    df, traj = replay.replay_study(dev)
    assert len(df) == 69 and len(traj) == 69
    summary = replay.summarise(df)
    assert summary["median_mae_p_f"] <= 0.03
    assert summary["oep_corr"] >= 0.95
    # The reconstruction is exact for almost every session (docs/replay.md).
    assert summary["sessions_exact_p_f"] >= 60
    assert df["max_belief_f"].max() < 1e-4
    assert summary["ordering_logged"]


@needs_dev
def test_main_replay_writes_the_report(tmp_path):
    out = tmp_path / "out"
    summary = replay.main_replay([f"data={DEV}", f"out={out}", "effects=false"])
    assert summary["n_sessions"] == 69
    for name in ("replay.parquet", "replay.md", "replay_trajectories.parquet", "figures/replay_p_f.png"):
        assert (out / name).is_file(), name
    df = pd.read_parquet(out / "replay.parquet")
    needed = {"id", "task", "pattern", "mae_p_f", "max_p_f", "mae_p_e", "max_p_e",
              "oep_logged", "oep_replayed", "interview_code"}
    assert needed <= set(df.columns)
    text = (out / "replay.md").read_text()
    assert "median per-session MAE" in text and "L < CL < CF < F" in text


def test_main_replay_rejects_unknown_rule():
    with pytest.raises(ValueError, match="unknown replay rule"):
        replay.main_replay(["data=x", "out=y", "rules.nonsense=1"])
