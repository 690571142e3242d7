"""The live benchmarks (benchmarks/README.md): each quick run writes valid JSON; the paper's MILPs agree with CP-SAT."""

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

from benchmarks import common, milp_baseline, overhead, run  # noqa: E402
from hrcsim.model import task  # noqa: E402
from hrcsim.planning import planner  # noqa: E402


def _bench(*args: str, timeout: int = 180) -> subprocess.CompletedProcess:
    """``python -m benchmarks ARGS`` from the repository root, as a user runs it."""
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.run([sys.executable, "-m", "benchmarks", *args], cwd=REPO, env=env, capture_output=True,
                          text=True, timeout=timeout)


def test_the_entry_point_lists_every_benchmark_and_refuses_an_unknown_one():
    from benchmarks import __main__ as entry

    p = _bench()
    assert p.returncode == 0
    for name in entry.BENCHMARKS:
        assert f"  {name} " in p.stdout
    p = _bench("speedups")
    assert p.returncode == 2 and "unknown benchmark 'speedups'" in p.stderr
    # every module it names has a main(argv)
    import importlib

    assert all(callable(importlib.import_module(mod).main) for mod, _ in entry.BENCHMARKS.values())


@pytest.mark.slow
def test_quick_run_writes_json_with_the_expected_keys(tmp_path):
    """The CI run of ``make bench``'s benchmark, with a second variant that must change no record."""
    out = tmp_path / "quick.json"
    p = _bench("run", "--quick", "--variant", "", "--variant", "solver.schedule_memo=false", "--out", str(out))
    assert p.returncode == 0, p.stderr[-2000:]
    doc = json.loads(out.read_text())
    assert doc["schema"] == run.SCHEMA
    for k in ("cpu_count", "jax_devices", "jax_backend", "load_avg"):
        assert k in doc["machine"]
    assert doc["config"]["dynamics"] == "event"
    r, other = doc["results"]
    assert set(run.RESULT_KEYS) <= set(r) and set(run.RESULT_KEYS) <= set(other)
    assert r["variant"] == "event" and r["dynamics"] == "event" and "vs_first" not in r
    assert other["variant"] == "event + solver.schedule_memo=false" and other["overrides"][-1] == "solver.schedule_memo=false"
    assert other["vs_first"]["same_records"] and other["vs_first"]["planning_paired_ratio"] > 0
    assert other["decisions"] == r["decisions"]
    assert r["n_episodes"] == 27 and r["repeats"] == 1
    assert r["episodes_per_s"] > 0 and r["decisions"] > 0 and r["solved"] > 0
    assert 0.0 <= r["cache_hit_rate"] <= 1.0
    assert r["solved"] + r["cache_hits"] == r["decisions"]
    assert 0 < r["solve_ms_p50"] <= r["solve_ms_p99"]
    assert sum(r[k] for k in run.SPLIT) == pytest.approx(r["wall_s"], rel=1e-6)
    assert sum(r["episode_statuses"].values()) == 27
    assert "episodes/s" in p.stdout or "ep/s" in p.stdout


def test_the_cell_population_is_the_cell_its_overrides_name():
    cfg = common.compose("dynamics=event", *common.cell_overrides("cell", "0.3,0.8,nonadaptive_e035"))
    (cell,), n = common.population(cfg, "cell", 5)
    assert (cell.p_follow, cell.p_error, cell.planner, n) == (0.3, 0.8, "nonadaptive_e035", 5)
    assert not cell.adaptive and common.cell_overrides("study") == []
    cells, n = common.population(common.compose("dynamics=event"), "study", 100)
    assert len(cells) == 27 and n == 3 and {c.planner for c in cells} == {"adaptive", "nonadaptive_e0", "nonadaptive_e035"}


def test_memory_reads_the_peak_rss_of_the_child_and_measures_hrcsim_run(tmp_path):
    from benchmarks import memory

    kb, wall = memory.peak_rss([sys.executable, "-c", "x = bytearray(300 * 2**20); x[::4096] = b'1' * len(x[::4096])"])
    assert kb > 300 * 1024 and wall > 0
    cmd = memory.command(6, tmp_path, ["batch_size=2"])
    assert cmd[1:] == ["-m", "hrcsim.cli", "run", "n_humans=6", "dynamics=event", f"out={tmp_path}", "quiet=true",
                       "batch_size=2"]


@pytest.mark.slow
def test_overhead_quick_splits_the_planner_time_in_process_and_in_the_workers(tmp_path):
    """Recorded decisions and one real run with two workers: every solve() is timed, and the parts add up."""
    out = tmp_path / "ov.json"
    assert overhead.main(["--quick", "--limit", "12", "--set", "solver.processes=2",
                          "--set", "solver.min_batch_for_pool=1", "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["schema"] == overhead.SCHEMA
    assert set(doc["recorded"]) == set(doc["pool"]) == {"proto", "reference"}  # both build paths, side by side
    for r in doc["recorded"].values():
        assert r["decisions"] == 12 and r["models"] >= 12
        assert r["overhead_ratio"] > 1 and sum(r["split"].values()) == pytest.approx(1.0)
        assert min(r["split"].values()) > 0
    assert doc["recorded"]["proto"]["models"] == doc["recorded"]["reference"]["models"]  # the same models
    for p in doc["pool"].values():
        assert p["processes"] == 2 and p["episodes"] == 27 and p["solved"] > 0
        assert p["models_in_workers"] > 0 and p["models"] >= p["solved"]  # the workers timed their own solves
        assert p["planner_over_solve"] > 1  # the planner's time holds its solves
        assert sum(p["split"].values()) == pytest.approx(1.0)
        assert p["totals"]["dispatch_s"] <= p["planning_s"]
        assert min(p["profile_ms_per_solved"].values()) >= 0
    assert doc["pool"]["proto"]["solved"] == doc["pool"]["reference"]["solved"]
    # nothing stays patched
    from ortools.sat.python import cp_model

    from hrcsim.planning import pool

    from hrcsim.planning import proto

    assert "__init__" not in vars(planner._Model) and cp_model.CpSolver.solve.__module__ == cp_model.__name__
    assert proto.solve.__module__ == proto.__name__ and proto.schedule_proto.__qualname__ == "schedule_proto"
    assert pool._worker_init.__module__ == pool.__name__ and pool._worker_solve.__module__ == pool.__name__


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
    ds = common.load_decisions(overhead.SAMPLE_DECISIONS).decisions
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


def test_xcheck_reads_sweep_folders_and_counts_equal_cells_as_agreeing(tmp_path):
    from benchmarks import xcheck

    a, _ = _runs(0.0)
    for sweep in ("a", "b"):
        for (pl, pf), g in a.groupby(["planner", "p_follow"]):
            (tmp_path / sweep / f"pf{pf}_{pl}").mkdir(parents=True)
            g.to_parquet(tmp_path / sweep / f"pf{pf}_{pl}" / "episodes.parquet")
    df, is_sweep = xcheck.load(tmp_path / "a")
    assert is_sweep and df.cell.nunique() == 4 and len(df) == len(a)
    assert xcheck.main([str(tmp_path / "a"), str(tmp_path / "b"), "--metrics", "m", "--out", str(tmp_path / "x.json")]) == 0
    doc = json.loads((tmp_path / "x.json").read_text())
    assert doc["cells_by"] == ["cell"] and doc["metrics"]["m"]["z_below_1.96"] == 4  # identical: z = 0, not NaN


def test_gpu_env_skips_a_pack_of_another_python_and_records_the_versions(tmp_path):
    """benchmarks/gpu_env.sh unpacks .whl/site.tar.xz (CPython 3.12 builds) only for a 3.12 python:
    on this python (the CI's 3.11) a pack in the tree must be left alone, and device.txt still
    names the versions that the GPU scripts' runs used."""
    if sys.version_info[:2] == (3, 12):
        pytest.skip("the pack's own python: gpu_env.sh would unpack it")
    tree = tmp_path / "tree"
    (tree / "benchmarks").mkdir(parents=True)
    (tree / "benchmarks" / "gpu_env.sh").write_text((REPO / "benchmarks" / "gpu_env.sh").read_text())
    (tree / "hrcsim").symlink_to(REPO / "hrcsim")
    (tree / ".whl").mkdir()
    (tree / ".whl" / "site.tar.xz").write_bytes(b"not an archive")  # unpacking it would fail
    site = tmp_path / "site_marker"
    out = tmp_path / "out"
    script = f'source benchmarks/gpu_env.sh && echo "PYTHONPATH=$PYTHONPATH" > {site}'
    env = {**os.environ, "PY": sys.executable, "OUT": str(out), "SITE": str(tmp_path / "pack")}
    r = subprocess.run(["bash", "-c", script], cwd=tree, env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    device = (out / "device.txt").read_text()
    assert "cores" in device and "jax " in device and "ortools " in device, device
    assert str(tree) in site.read_text()  # the tree itself is on the path for python -m hrcsim.cli
    assert not (tmp_path / "pack" / ".unpacked").exists()


def test_merged_models_keep_each_part_optimal_and_a_hint_of_the_optimum_returns_it():
    """``solve_candidates``: a merged model's optimum is the sum of its parts' (disjoint copies), of both kinds."""
    from dataclasses import replace

    from benchmarks import solve_candidates as sc

    cfg = common.compose("dynamics=event", "scenario=sim2022")
    rules = planner.rules_from_config(cfg.planner, cfg.scenario.release_on_selection)
    ds = [replace(d, rules=rules) for d in common.load_decisions(overhead.SAMPLE_DECISIONS).decisions[:8]]
    caught = sc.catch_models(ds, cfg.solver)
    for kind in ("allocation", "schedule"):
        group = [c for c in caught if c["kind"] == kind][:2]
        assert len(group) == 2
        merged = sc.merge([c["model"] for c in group])
        assert len(merged.variables) == sum(len(c["model"].variables) for c in group)
        _, r = sc.fastest(merged, group[0]["params"], 1)
        assert int(r.status) == sc.OPTIMAL
        assert r.objective_value == pytest.approx(sum(c["objective"] for c in group))
        c = group[0]
        _, r = sc.fastest(sc.hinted(c["model"], list(range(len(c["model"].variables))), c["solution"]), c["params"], 1)
        assert list(r.solution) == c["solution"]
