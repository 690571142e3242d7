"""One episode of the 2022 simulator (``aslali/lead-follow-cobot-simulation``), headless, in this process.

    python -m benchmarks.ref2022_episode --code DIR --p-follow 0.6 --p-error 0.4 --variant adaptive
        --seed 3 [--rfast 15] [--time-limit-scale 1] [--wall-cap-s 600] --out EPISODE.json

``benchmarks/ref2022.py`` starts one such process per episode (the 2022 modules keep state in module
globals, pickles in the working folder and two threads that never stop on a crash). The 2022 code is
imported from DIR as it is; what this runner puts around it, and nothing else:

* its window: ``tkinter`` is replaced by a module whose Tk and Canvas accept every call and draw nothing
  (with ``fast_run`` on, ``visualhci.py`` keeps every position in plain lists and never reads the canvas);
* its solver: ``pulp.GUROBI_CMD`` (planner.py:189, 337, 339) becomes HiGHS through PuLP, one thread, with
  the same time limits and relative gap and, where the 2022 code asks for a warm start, the variables'
  initial values handed to HiGHS as a partial MIP start; ``gurobipy`` (imported, never used) is an empty
  module; integer variables' values are rounded within HiGHS's integrality tolerance (the 2022 code feeds
  them back as initial values, which PuLP checks against the bounds: 1.000000000000012 > 1 raises);
  every solve's wall time and whether it hit the time limit are recorded;
* the allocation's constraints 3-4 (planner.py:177-188) are cut from planner.py's source before it is
  imported (``_guarded_planner``; the checkout must hold them exactly, or the run stops): they bound
  ``(1 - 2 x_i) d_i`` by +-4000 px for one ``i``, the loop variable left over from planner.py:157 (the
  last remaining subtask), so they are vacuous (d_i <= 2,600 px), or raise ``KeyError`` when that subtask
  is a correction or a robot-only one, which has no allocation variable (planner.py:179);
* the non-adaptive planners (``--variant``): the allocation's two cost rows (planner.py:158-171) are
  rebuilt as the 2022 code's non-adaptive block (planner.py:186-197, commented out there):
  ``x_i t_h``, ``(1 - x_i) (t_r (1 + x^human_i) + p_e c_e)``, with p_e = 0 for ``nonadaptive_e0`` and
  0.35 for ``nonadaptive_e035`` (the two planners as the paper describes them; hrcsim's
  ``planner.fixed_allocation: reference_pe``). The block as written multiplies its error term by 0, so
  both planners are then ``nonadaptive_e0`` (hrcsim's ``reference``); everything else is the adaptive
  code path;
* with ``--solve-clock frozen`` the agents' clock stops while a MILP is solved (the human's steps wait,
  Measure's clock leaves the solve out), so planning takes no simulated time, as in hrcsim
  (``robot.plan_time_s: 0``); the default ``wall`` is the 2022 code's own clock, on which every wall
  second of solving is ``rfast`` simulated seconds of the human waiting (the figures then depend on the
  solver's speed: a run states its machine and every solve's wall time);
* ``numpy.trapz`` (removed in NumPy 2) is ``numpy.trapezoid``; matplotlib draws off screen.

The episode's record (hrcsim's column names where a column means the same) goes to ``--out`` as JSON,
with ``status``: ``done``, ``crash`` (a thread raised; its exception is recorded) or ``timeout`` (the
wall cap passed; the lines its live threads were at are recorded). Its solves go with it (``solves``: problem, wall s, HiGHS status, time-limit hit).
"""
from __future__ import annotations

import argparse
import json
import os
import random
import re
import sys
import tempfile
import threading
import time
import traceback
import types

SOLVE_CLOCKS = ("wall", "frozen")
VARIANTS = ("adaptive", "nonadaptive_e0", "nonadaptive_e035")
FIXED_P_ERROR = {"nonadaptive_e0": 0.0, "nonadaptive_e035": 0.35}  # the paper, Sec. V-A
# main.py's world: the agents' speeds (px/s), the step, fast mode.
HUMAN_SPEED, ROBOT_SPEED, TIME_STEP, FAST_RUN, RFAST = 200, 150, 0.064, True, 15
ALLOCATION, SCHEDULE = "MIP_Model", "sequencingOptim"  # the 2022 code's problem names
# planner.py:177-188, the allocation's constraints 3-4, as the checkout must hold them.
BALANCE_ROWS = re.compile(r"\n {12}3: opt_model\.addConstraint\(\n.*?name=\"constraint_4\"\n {16}\)\n {12}\),",
                          re.S)
POLL_S = 0.05
# An episode still running after this much wall time is a hang (the longest finished ones take about 40 s:
# 600 simulated s at rfast 15); its threads' lines are recorded.
WALL_CAP_S = 180.0
# Once the robot's loop has ended with every subtask done, the human's walk back to the table may never end:
# human.py:49-56 waits while the robot is near the table, and the robot parks there for good. The episode
# is done (``final_hang`` True, its makespan the last logged action's end) if the human is not back by then.
FINAL_GRACE_S = 10.0
INT_TOL = 1e-6  # HiGHS's integrality tolerance: an integer variable's value this close to an integer is one


def _stub_window() -> None:
    """A ``tkinter`` that accepts every call: Tk and Canvas with no-op methods, ids counted up."""
    tk = types.ModuleType("tkinter")

    class _Any:
        _next = [0]

        def __init__(self, *a, **k):
            pass

        def __getattr__(self, name):
            def call(*a, **k):
                self._next[0] += 1
                return self._next[0]
            return call

    tk.Tk = tk.Canvas = _Any
    tk.__all__ = ["Tk", "Canvas"]
    sys.modules["tkinter"] = tk
    sys.modules["gurobipy"] = types.ModuleType("gurobipy")


class _Clock:
    """The 2022 modules' ``time``: the real one, or one that stops while a solve runs (``frozen``)."""

    def __init__(self, frozen: bool):
        self.frozen = frozen
        self.paused = 0.0
        self.since = None
        self.cv = threading.Condition()

    def __getattr__(self, name):
        return getattr(time, name)

    def perf_counter(self):
        with self.cv:
            now = time.perf_counter()
            return now - self.paused - (now - self.since if self.since is not None else 0.0)

    def sleep(self, dt):
        with self.cv:
            while self.since is not None:
                self.cv.wait()
        time.sleep(dt)

    def pause(self):
        if self.frozen:
            with self.cv:
                self.since = time.perf_counter()

    def resume(self):
        if self.frozen:
            with self.cv:
                self.paused += time.perf_counter() - self.since
                self.since = None
                self.cv.notify_all()


class _Recorder:
    """Every solve of the episode, and the non-adaptive variant's allocation rows."""

    def __init__(self, variant: str, time_limit_scale: float, clock: _Clock):
        self.variant = variant
        self.clock = clock
        self.scale = time_limit_scale
        self.solves = []
        self.task = None
        self.error_penalty = None


def _patch_solver(plp, rec: _Recorder) -> None:
    import highspy

    class WarmHiGHS(plp.HiGHS):
        """HiGHS with the 2022 code's Gurobi options; a warm start as a partial MIP start."""

        def __init__(self, warm: bool, **kw):
            super().__init__(**kw)
            self.warm = warm

        def callSolver(self, lp):
            if self.warm:
                known = [(v.index, float(v.varValue)) for v in lp.variables() if v.varValue is not None]
                if known:
                    idx, val = zip(*known)
                    lp.solverModel.setSolution(len(idx), list(idx), list(val))
            lp.solverModel.run()

        def findSolutionValues(self, lp):
            status = super().findSolutionValues(lp)
            for v in lp.variables():  # integral values as integers (the 2022 code feeds them back as bounds-checked starts)
                if v.cat == plp.LpInteger and v.varValue is not None and abs(v.varValue - round(v.varValue)) <= INT_TOL:
                    v.varValue = float(round(v.varValue))
            return status

    def gurobi_cmd(timeLimit=None, msg=False, warmStart=False, gapRel=None, **_):
        limit = None if timeLimit is None else float(timeLimit) * rec.scale
        return WarmHiGHS(warm=bool(warmStart), msg=False, timeLimit=limit, gapRel=gapRel, threads=1)

    plp.GUROBI_CMD = gurobi_cmd
    solve = plp.LpProblem.solve

    def timed_solve(self, solver=None, **kw):
        rec.clock.pause()
        t0 = time.perf_counter()
        try:
            status = solve(self, solver, **kw)
        finally:
            wall = time.perf_counter() - t0
            rec.clock.resume()
        model = getattr(self, "solverModel", None)
        hit = bool(model is not None and model.getModelStatus() == highspy.HighsModelStatus.kTimeLimit)
        rec.solves.append({"problem": "allocation" if self.name == ALLOCATION else "schedule",
                           "wall_s": wall, "status": int(status), "time_limit_hit": hit})
        return status

    plp.LpProblem.solve = timed_solve
    add = plp.LpProblem.addConstraint

    def add_constraint(self, constraint, name=None):
        cname = name or getattr(constraint, "name", None)
        if self.name == ALLOCATION and rec.variant != "adaptive" and cname in ("constraint_1", "constraint_2"):
            constraint = _nonadaptive_row(plp, rec, constraint, cname)
        return add(self, constraint, name)

    plp.LpProblem.addConstraint = add_constraint


def _nonadaptive_row(plp, rec: _Recorder, constraint, cname: str):
    """The 2022 non-adaptive block's row for ``cname``, over the same variables as the adaptive one."""
    task, pe = rec.task, FIXED_P_ERROR[rec.variant]
    z = next(v for v in constraint.keys() if v.name == "9999")
    x = {int(v.name[1:]): v for v in constraint.keys() if v.name.startswith("x")}
    if cname == "constraint_1":
        cost = plp.lpSum(x[i] * task.t_task_all[i][0] for i in task.remained_task_both)
    else:
        on_human = {i for i in task.remained_tasks if i in task.tasks_allocated_to_human}
        cost = plp.lpSum((1 - x[i]) * (task.t_task_all[i][1] * (1 + (i in on_human)) + pe * rec.error_penalty)
                         for i in task.remained_task_both)
    return plp.LpConstraint(e=z - cost, sense=plp.LpConstraintGE, rhs=0, name=cname)


def _guarded_planner(code: str):
    """planner.py of ``code`` imported as ``planner`` without its constraints 3-4."""
    path = os.path.join(code, "planner.py")
    with open(path) as f:
        src = f.read()
    cut, n = BALANCE_ROWS.subn("", src)
    if n != 1:
        raise SystemExit(f"{path}: constraints 3-4 of the allocation not found as expected ({n} matches)")
    mod = types.ModuleType("planner")
    mod.__file__ = path
    sys.modules["planner"] = mod
    exec(compile(cut, path, "exec"), mod.__dict__)
    return mod


def _finished(task) -> bool:
    """Every subtask placed and every correction made (the 2022 agents' own loop condition)."""
    return len(task.remained_task_both) + len(task.remained_task_robot_only) == 0


def _where(frame, code: str) -> str:
    """The innermost line of the 2022 code that ``frame``'s stack is in (where a hung thread loops)."""
    root = os.path.abspath(code)
    for fs in reversed(traceback.extract_stack(frame) if frame is not None else []):
        if os.path.abspath(fs.filename).startswith(root):
            return f"{os.path.basename(fs.filename)}:{fs.lineno}"
    return "?"


def _counts(measure) -> dict:
    """The episode's counts and times from the 2022 code's Measure (its action logs, scaled to sim time)."""
    h = measure.action_times_human  # (start, duration, idle, type, action number)
    r = measure.action_times_robot  # (start, action start, planning, action, plan + action, type, number)
    htype = [a[3] for a in h]
    rtype = [a[5] for a in r]
    ends = [a[0] + a[1] for a in h] + [a[0] + a[4] for a in r]
    return {
        "n_wrong_placements": htype.count("error1"),
        "n_wrong_assignments": htype.count("error2"),
        "n_human_errors": htype.count("error1") + htype.count("error2"),
        "n_assigned_to_human": rtype.count("allocate"),
        "n_assigned_to_robot": htype.count("allocate"),
        "n_followed": htype.count("tray1"),
        "n_human_takes_assigned": htype.count("tray2"),
        "n_human_by_robot": rtype.count("tray2"),
        "n_robot_returns": rtype.count("error1") + rtype.count("error2"),
        "makespan": max(ends) if ends else float("nan"),
        "human_idle_s": float(sum(a[2] for a in h)),
        "robot_planning_s": float(sum(a[2] for a in r)),
        "n_robot_actions": len(r),
    }


def run_episode(code: str, p_follow: float, p_error: float, variant: str, seed: int, rfast: float = RFAST,
                time_limit_scale: float = 1.0, wall_cap_s: float = WALL_CAP_S,
                solve_clock: str = "wall") -> dict:
    """Run one 2022 episode from the checkout ``code``; its record (see the module docstring)."""
    if variant not in VARIANTS:
        raise ValueError(f"variant {variant!r}: allowed {', '.join(VARIANTS)}")
    if solve_clock not in SOLVE_CLOCKS:
        raise ValueError(f"solve_clock {solve_clock!r}: allowed {', '.join(SOLVE_CLOCKS)}")
    code = os.path.abspath(code)
    import matplotlib
    matplotlib.use("Agg")
    import numpy as np
    if not hasattr(np, "trapz"):
        np.trapz = np.trapezoid
    import pulp as plp

    _stub_window()
    clock = _Clock(solve_clock == "frozen")
    rec = _Recorder(variant, time_limit_scale, clock)
    _patch_solver(plp, rec)
    sys.path.insert(0, os.path.abspath(code))
    os.chdir(tempfile.mkdtemp(prefix="ref2022_"))  # no selection.pkl / schedule.pkl: a cold start
    random.seed(seed)
    np.random.seed(seed)
    import human as human_mod
    import measure as measure_mod
    planner_mod = _guarded_planner(os.path.abspath(code))
    import robot as robot_mod
    import tasks as tasks_mod
    import visualhci
    import matplotlib.pyplot as plt

    human_mod.time = robot_mod.time = measure_mod.time = clock
    select = planner_mod.Planner.task_selection

    def task_selection(self, task, hpenalty, rpenalty, error_penalty, prev_sol, save=False):
        rec.task, rec.error_penalty = task, error_penalty
        return select(self, task, hpenalty, rpenalty, error_penalty, prev_sol, save)

    planner_mod.Planner.task_selection = task_selection
    failures = []
    threading.excepthook = lambda a: failures.append(
        f"{a.thread.name}: {a.exc_type.__name__}: {a.exc_value} "
        f"@ {traceback.extract_tb(a.exc_traceback)[-1].filename.rsplit('/', 1)[-1]}:"
        f"{traceback.extract_tb(a.exc_traceback)[-1].lineno}")

    chains = [(w, [w * 5 + k for k in range(5)]) for w in range(4)]
    precedence = {i: ([] if k == 0 else [i - 1]) for w, ids in chains for k, i in enumerate(ids)}
    colors = "yrgb"  # each chain's first four spots, then the next chain's colour (main.py's pattern)
    todo = {i: (w + 1, k + 1, colors[w] if k < 4 else colors[(w + 1) % 4])
            for w, ids in chains for k, i in enumerate(ids)}
    task = tasks_mod.Task(task_only_human=[], task_only_robot=[], task_both=list(range(20)),
                          task_to_do=todo, task_precedence_dict=precedence)
    palette = dict(zip("gybr", ["#00a933", "#ffff00", "#2a6099", "#ff0000"]))
    env = visualhci.SHSCPackaging({(t[0], t[1]): palette[t[2]] for t in todo.values()}, fast_run=FAST_RUN)
    meas = measure_mod.Measure(case_name="ref2022", fast_run=FAST_RUN, rfast=rfast)
    hum = human_mod.Human(speed=HUMAN_SPEED, task=task, p_conformity=p_follow, p_error=p_error, sim_env=env,
                          time_step=TIME_STEP, measure=meas, fast_run=FAST_RUN, rfast=rfast)
    rob = robot_mod.Robot(speed=ROBOT_SPEED, task=task, human=hum, sim_env=env, time_step=TIME_STEP,
                          measure=meas, fast_run=FAST_RUN, rfast=rfast)
    plt.close("all")
    rob.daemon = hum.daemon = True
    wall0 = time.perf_counter()
    meas.init_time = meas.start_time()
    rob.start()
    hum.start()
    status, hang = "done", False
    while rob.is_alive() or hum.is_alive():
        if not rob.is_alive() and not failures and _finished(task):
            hum.join(FINAL_GRACE_S)  # the human walks back to the table, unless the parked robot blocks it
            hang = hum.is_alive()
            break
        if failures:
            status = "crash"
            break
        if time.perf_counter() - wall0 > wall_cap_s:
            status = "timeout"
            break
        time.sleep(POLL_S)
    if failures:
        status = "crash"
    elif status == "timeout":
        failures = [f"{t.name} at {_where(sys._current_frames().get(t.ident), code)}" for t in (rob, hum)
                    if t.is_alive()]
    out = {"p_follow": p_follow, "p_error": p_error, "planner": variant, "seed": seed, "status": status,
           "failure": "; ".join(failures), "final_hang": hang, "solve_clock": solve_clock, "rfast": rfast, "time_limit_scale": time_limit_scale,
           "wall_s": time.perf_counter() - wall0, "final_p_f": float(rob.planner.p_human_allocation),
           "final_p_e": float(rob.planner.p_human_error), **_counts(meas)}
    if status != "done":
        out["makespan"] = float("nan")
    walls = [s["wall_s"] for s in rec.solves]
    out.update({"n_solves": len(walls), "solve_wall_s": float(sum(walls)),
                "solve_wall_median_s": float(np.median(walls)) if walls else float("nan"),
                "solve_wall_max_s": float(max(walls)) if walls else float("nan"),
                "n_time_limit_hits": sum(s["time_limit_hit"] for s in rec.solves), "solves": rec.solves})
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--code", required=True, help="a checkout of aslali/lead-follow-cobot-simulation (its files)")
    ap.add_argument("--p-follow", type=float, required=True)
    ap.add_argument("--p-error", type=float, required=True)
    ap.add_argument("--variant", choices=VARIANTS, required=True)
    ap.add_argument("--seed", type=int, required=True)
    ap.add_argument("--rfast", type=float, default=RFAST, help="the 2022 fast mode's speed-up (main.py: 15)")
    ap.add_argument("--time-limit-scale", type=float, default=1.0, help="times the 2022 solver time limits")
    ap.add_argument("--wall-cap-s", type=float, default=WALL_CAP_S)
    ap.add_argument("--solve-clock", choices=SOLVE_CLOCKS, default="wall")
    ap.add_argument("--out", required=True)
    a = ap.parse_args(argv)
    out = os.path.abspath(a.out)
    rec = run_episode(a.code, a.p_follow, a.p_error, a.variant, a.seed, a.rfast, a.time_limit_scale, a.wall_cap_s,
                      a.solve_clock)
    with open(out, "w") as f:
        json.dump(rec, f)
    sys.stdout.flush()
    os._exit(0)  # the 2022 threads may still spin after a crash or a timeout


if __name__ == "__main__":
    sys.exit(main())
