"""benchmarks/ref2022*: what the harness puts around the 2022 code, on constructed inputs.

A whole 2022 episode needs a checkout of aslali/lead-follow-cobot-simulation (set HRCSIM_REF2022_CODE
to it); that test is skipped without one."""

from __future__ import annotations

import json
import os
import threading
import time
import types

import pulp
import pytest

from benchmarks import ref2022_episode as ep


def _task():
    """Three subtasks left of the 2022 Task: 1 and 2 both-agent, 2 already allocated to the human."""
    return types.SimpleNamespace(remained_task_both=[1, 2], remained_tasks=[1, 2, 7],
                                 tasks_allocated_to_human=[2], t_task_all={1: (10.0, 14.0), 2: (6.0, 8.0),
                                                                           7: (-1, 5.0)})


def _row(variant, cname):
    rec = ep._Recorder(variant, 1.0, ep._Clock(False))
    rec.task, rec.error_penalty = _task(), 100.0
    x = {i: pulp.LpVariable(f"x{i}", cat=pulp.LpBinary) for i in (1, 2)}
    z = pulp.LpVariable("9999", lowBound=0)
    adaptive = pulp.LpConstraint(e=z - pulp.lpSum(x.values()), sense=pulp.LpConstraintGE, rhs=0, name=cname)
    row = ep._nonadaptive_row(pulp, rec, adaptive, cname)
    return {v.name: c for v, c in row.items()}, row.constant


@pytest.mark.parametrize("variant, pe", [("nonadaptive_e0", 0.0), ("nonadaptive_e035", 0.35)])
def test_the_nonadaptive_rows_are_the_2022_block_with_the_planners_p_e(variant, pe):
    human, const = _row(variant, "constraint_1")
    assert human == {"9999": 1, "x1": -10.0, "x2": -6.0} and const == 0  # z >= sum x_i t_h
    robot, const = _row(variant, "constraint_2")
    # z >= sum (1 - x_i) (t_r (1 + [allocated to the human]) + p_e c_e)
    c1, c2 = 14.0 + pe * 100.0, 8.0 * 2 + pe * 100.0
    assert robot == pytest.approx({"9999": 1, "x1": c1, "x2": c2}) and const == pytest.approx(-(c1 + c2))


def test_e035_and_e0_differ_only_in_the_error_term():
    r0, r35 = _row("nonadaptive_e0", "constraint_2")[0], _row("nonadaptive_e035", "constraint_2")[0]
    assert {k: r35[k] - r0[k] for k in r0} == pytest.approx({"9999": 0, "x1": 35.0, "x2": 35.0})


def test_the_balance_rows_are_cut_and_a_changed_source_is_refused(tmp_path):
    body = ("        constraints = {\n            1: opt_model.addConstraint(\n                plp.LpConstraint(\n"
            "                    e=z, name=\"constraint_2\")),\n"
            "            3: opt_model.addConstraint(\n                plp.LpConstraint(\n"
            "                    e=plp.lpSum((1 - 2 * x_vars[i]) * task.d_task_all[i]) - 4000,\n"
            "                    sense=plp.LpConstraintLE, rhs=0, name=\"constraint_3\"\n                )\n"
            "            ),\n            4: opt_model.addConstraint(\n                plp.LpConstraint(\n"
            "                        e=plp.lpSum((1 - 2 * x_vars[i]) * task.d_task_all[i]) + 4000,\n"
            "                        sense=plp.LpConstraintGE, rhs=0, name=\"constraint_4\"\n"
            "                )\n            ),\n        }\n")
    cut, n = ep.BALANCE_ROWS.subn("", body)
    assert n == 1 and "constraint_3" not in cut and "constraint_4" not in cut and "constraint_2" in cut
    (tmp_path / "planner.py").write_text("x = 1\n")
    with pytest.raises(SystemExit, match="constraints 3-4 of the allocation not found"):
        ep._guarded_planner(str(tmp_path))


def test_the_frozen_clock_leaves_a_solve_out_and_holds_the_other_threads_steps():
    clock = ep._Clock(True)
    t0 = clock.perf_counter()
    clock.pause()
    stepped = threading.Event()
    walker = threading.Thread(target=lambda: (clock.sleep(0.0), stepped.set()))
    walker.start()
    time.sleep(0.2)
    assert not stepped.is_set()  # the human's step waits for the solve
    clock.resume()
    walker.join(1.0)
    assert stepped.is_set()
    assert clock.perf_counter() - t0 < 0.1  # the 0.2 s solve is not on the agents' clock
    wall = ep._Clock(False)
    w0 = wall.perf_counter()
    wall.pause()
    time.sleep(0.05)
    wall.resume()
    assert wall.perf_counter() - w0 >= 0.05  # the 2022 clock: the solve counts


@pytest.mark.skipif(not os.environ.get("HRCSIM_REF2022_CODE"), reason="no checkout of the 2022 code")
@pytest.mark.slow
def test_one_2022_episode_finishes_with_its_counts(tmp_path):
    out = tmp_path / "e.json"
    rc = os.system(f"python -m benchmarks.ref2022_episode --code {os.environ['HRCSIM_REF2022_CODE']} "
                   f"--p-follow 0.9 --p-error 0.1 --variant adaptive --seed 0 --solve-clock frozen --out {out}")
    assert rc == 0
    rec = json.loads(out.read_text())
    assert rec["status"] in ("done", "crash") and rec["n_solves"] == len(rec["solves"]) > 0
    if rec["status"] == "done":
        assert 0 <= rec["n_assigned_to_human"] <= 20 and rec["makespan"] > 0
