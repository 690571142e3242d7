"""The benchmark suite: the quick run writes valid JSON; the paper's MILPs agree with CP-SAT."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

pulp = pytest.importorskip("pulp")  # the `bench` extra

from benchmarks import common, milp_baseline, run  # noqa: E402
from hrcsim.planning import planner
from hrcsim.model import task  # noqa: E402


def test_quick_run_writes_json_with_the_expected_keys(tmp_path):
    out = tmp_path / "quick.json"
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    p = subprocess.run(
        [sys.executable, "-m", "benchmarks.run", "--quick", "--out", str(out)],
        cwd=REPO, env=env, capture_output=True, text=True, timeout=120,
    )
    assert p.returncode == 0, p.stderr[-2000:]
    doc = json.loads(out.read_text())
    assert doc["schema"] == run.SCHEMA
    for k in ("cpu_count", "jax_devices", "jax_backend", "load_avg"):
        assert k in doc["machine"]
    assert doc["config"]["dynamics"] == "event"
    (r,) = doc["results"]
    assert set(run.RESULT_KEYS) <= set(r)
    assert r["n_episodes"] == 27 and r["repeats"] == 1
    assert r["episodes_per_s"] > 0 and r["decisions"] > 0 and r["solved"] > 0
    assert 0.0 <= r["cache_hit_rate"] <= 1.0
    assert r["solved"] + r["cache_hits"] == r["decisions"]
    assert 0 < r["solve_ms_p50"] <= r["solve_ms_p99"]
    assert sum(r[k] for k in run.SPLIT) == pytest.approx(r["wall_s"], rel=1e-6)
    assert sum(r["episode_statuses"].values()) == 27
    assert "episodes/s" in p.stdout or "ep/s" in p.stdout


def _generated(n: int, seed: int = 0) -> list[planner.Decision]:
    """Small late-episode decisions: few spots left, wrong blocks, pending assignments, a busy human, a missing color."""
    cfg = common.compose()
    from hrcsim.planning import pool
    from hrcsim.model import scenario

    scen = scenario.build(cfg.scenario, cfg.robot)
    p = pool.DecisionPool(cfg.solver, cfg.planner, scen)
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        state = np.full(task.N_SPOTS, task.PLACED_CORRECT)
        busy = np.zeros(task.N_SPOTS, np.int32)
        for ws in rng.choice(task.N_WORKSPACES, 2, replace=False):  # two workspaces not finished
            first = ws * 5 + rng.integers(3, 5)
            state[first:ws * 5 + 5] = task.INITIAL
            state[first] = rng.choice([task.INITIAL, task.MISPLACED, task.ASSIGNED_HUMAN, task.ASSIGNED_ROBOT_CORRECT])
        remaining = 0.0
        if k % 3 == 1:  # the human is placing the first open spot
            i = int(np.flatnonzero(state != task.PLACED_CORRECT)[0])
            state[i] = task.INITIAL
            busy[i] = task.BUSY_HUMAN
            remaining = float(rng.uniform(1, 20))
        robot_can = np.ones(task.N_SPOTS, bool)
        if k % 4 == 3:  # the robot has run out of one color
            robot_can[np.flatnonzero(state != task.PLACED_CORRECT)[-1]] = False
        out.append(planner.Decision(
            state=state, busy=busy, human_remaining=remaining, t_h=p.t_h, t_r=p.t_r,
            robot_can=robot_can, human_can=np.ones(task.N_SPOTS, bool),
            p_f=float(rng.uniform()), p_e=float(rng.uniform()), c_f=p.c_f, c_v=p.c_v, c_e=p.c_e,
        ))
    return out


def _small_recorded(k: int) -> list[planner.Decision]:
    ds = common.load_decisions(milp_baseline.SAMPLE_DECISIONS).decisions
    size = np.array([planner.prepare(d, 100).in_i.sum() for d in ds])
    ok = np.flatnonzero((size >= 2) & (size <= 7))
    return [ds[i] for i in ok[np.argsort(size[ok], kind="stable")][:k]]


def test_milp_baseline_agrees_with_cpsat_on_small_instances(tmp_path):
    ds = _small_recorded(5) + _generated(6)
    assert len(ds) == 11
    cfg = common.compose()
    r = milp_baseline.compare(ds, cfg.solver, time_limit_s=30)
    g = r["agreement"]
    assert g["steps"] >= len(ds)
    assert g["z_differ"] == 0 and g["z_not_proven"] == 0 and g["z_equal"] == g["steps"]
    assert g["makespan_differ"] == 0 and g["feasibility_differ"] == 0 and g["makespan_equal"] == g["steps"]
    assert g["z_max_abs_diff_s"] <= 0.5 * task.N_SPOTS / int(cfg.solver.cost_scale)
    # the decision files round-trip without pickle
    path = common.save_decisions(tmp_path / "d.npz", ds, {"n": len(ds)}, {"k": np.arange(len(ds))})
    back = common.load_decisions(path)
    assert back.meta == {"n": len(ds)} and list(back.extra["k"]) == list(range(len(ds)))
    assert all(planner.cache_key(a, 100) == planner.cache_key(b, 100) for a, b in zip(ds, back.decisions))


def _runs(shift: float, seed: int = 0):
    import pandas as pd

    rng = np.random.default_rng(seed)
    rows = []
    for planner_name in ("adaptive", "nonadaptive_e0"):
        for pf in (0.3, 0.9):
            x = rng.normal(5.0, 1.0, 400)
            rows.append(pd.DataFrame({"planner": planner_name, "p_follow": pf, "p_error": 0.4, "m": x}))
    a = pd.concat(rows, ignore_index=True)
    b = a.assign(m=a.m + shift)
    return a, b


def test_xcheck_counts_agreeing_and_disagreeing_cells():
    from benchmarks import xcheck

    a, b = _runs(0.0)
    same = xcheck.compare(a, b, metrics=("m",))["m"]
    assert same["cells"] == 4 and same["ci_overlap"] == 4 and same["z_below_1.96"] == 4 and same["mean_diff"] == 0
    a, b = _runs(1.0)  # 1 sd apart with 400 per cell: far outside both CIs
    far = xcheck.compare(a, b, metrics=("m",))["m"]
    assert far["ci_overlap"] == 0 and far["z_below_1.96"] == 0
    assert far["min_diff"] == pytest.approx(1.0) and far["max_diff"] == pytest.approx(1.0)


def test_xcheck_refuses_runs_of_different_cells():
    from benchmarks import xcheck

    a, b = _runs(0.0)
    with pytest.raises(SystemExit, match="different cells"):
        xcheck.compare(a, b[b.p_follow == 0.3], metrics=("m",))


def test_cell_ab_runs_and_the_schedule_memo_changes_no_record(tmp_path):
    from benchmarks import cell_ab

    out = cell_ab.main(["--cell", "0.6,0.8,adaptive", "--n", "4", "--repeats", "2", "--set", "dynamics=event",
                        "--set", "solver.processes=1", "--variant", "", "--variant", "solver.schedule_memo=false",
                        "--out", str(tmp_path / "ab.json")])
    v = out["variants"]
    assert set(v) == {"as configured", "solver.schedule_memo=false"}
    assert v["solver.schedule_memo=false"]["same_records_as_ref"]
    assert all(len(x["runs"]) == 2 and x["planning_s"] > 0 for x in v.values())
    assert json.loads((tmp_path / "ab.json").read_text())["n"] == 4


def test_red_light_wait_summary_divides_by_the_robots_blocks():
    import pandas as pd

    from benchmarks import red_light_wait

    ep = pd.DataFrame({"human_red_wait_s": [10.0, 20.0, 30.0], "n_robot_green": [1, 0, 2], "n_robot_blue": [1, 0, 1],
                       "n_robot_rejects": [9, 9, 9], "makespan": [1.0, 2.0, 3.0], "n_assigned_to_human": [0, 1, 2], "n_human_errors": [0, 0, 1],
                       "status": ["done", "done", "timeout"]})
    s = red_light_wait._summary(ep)
    # per block: 10/2, 20/max(0,1), 30/3; the reject count is not a block
    assert s["wait_per_robot_block_s"]["mean"] == pytest.approx((5 + 20 + 10) / 3)
    assert s["human_red_wait_s"]["ci95"] == pytest.approx(1.96 * 10 / 3 ** 0.5)
    assert s["n"] == 3 and s["statuses"] == {"done": 2, "timeout": 1}


def test_red_light_wait_runs_and_writes_json(tmp_path):
    from benchmarks import red_light_wait

    doc = red_light_wait.main(["--n", "3", "--periods", "", "--set", "solver.processes=1",
                               "--out", str(tmp_path / "w.json")])
    assert list(doc["runs"]) == ["event room"]
    assert doc["runs"]["event room"]["statuses"] == {"done": 3}
    assert json.loads((tmp_path / "w.json").read_text())["cell"] == "0.6,0.4,adaptive"


def test_near_ties_count_human_visits_just_ahead_of_the_light():
    import pandas as pd

    from benchmarks import red_light_wait
    from hrcsim.run import engine
    from hrcsim.model import task

    nan = float("nan")
    h, r = engine.AGENT_HUMAN, engine.AGENT_ROBOT
    a = pd.DataFrame({
        "row":      [0, 0, 0, 0, 1, 1],
        "agent":    [r, h, h, h, r, h],
        "act":      [1, task.H_DO, task.H_ASSIGN, task.H_RETURN, 3, task.H_DO_ASSIGNED],
        "t_end":    [50.0, 9.95, 9.99, 30.0, 20.0, 4.96],
        "sa_start": [10.0, nan, nan, nan, nan, nan],
        "pass_start": [0.0, nan, nan, nan, 5.0, nan],
    })
    # row 0: the visit ending 0.05 s before the light at 10 s counts; the assignment (no visit)
    # and the visit 20 s after the last light-on do not. Row 1: 0.04 s before a return's pass.
    assert red_light_wait.near_ties(a) == 2
    assert red_light_wait.near_ties(a, within=0.045) == 1
