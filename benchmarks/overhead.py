"""The planner's cost per solved decision against CP-SAT's own solve() time: the overhead ratio, and its split.

    python -m benchmarks overhead [--part recorded,pool] [--decisions benchmarks/data/decisions.npz]
                                  [--limit 1000] [--humans 8] [--population study|cell] [--cprofile 0]
                                  [--set KEY=VALUE ...] [--out benchmarks/results/overhead.json] [--quick]

    overhead ratio = planning wall time per solved decision / CP-SAT solve() time per solved decision

Two measurements, each splitting the planner's time into model build (from a
model's construction to its ``CpSolver.solve`` call: variables, constraints,
objective, solver parameters), search (inside ``CpSolver.solve``) and rest
(``prepare``, reading the solution back, the acting rule, schedule-memo keys):

* ``recorded``: ``--limit`` decisions drawn (seeded) from a file of
  ``python -m benchmarks record``, each planned once by a fresh
  ``hrcsim.planning.planner.Planner`` in this process (no plan cache; the
  schedule memo as configured). The ratio is total ``Planner.plan`` time over
  total solve() time; the median of the per-decision ratios is given too.
* ``pool``: one real run (``hrcsim.run.simulate``, event dynamics unless
  ``--set dynamics=...``, the study population with ``--humans`` per cell, or
  one cell) through the real ``DecisionPool``: plan cache, shared store and
  worker processes as configured (``--set solver.processes=1`` plans in this
  process). Planning wall (``RunResult.timing.planning_s``: building the
  decisions, cache keys, the dispatch to the workers and back, the planner)
  per solved decision, against solve() per solved decision summed over all
  processes; the workers are timed from inside (a timed initializer and
  chunk function stand in for the pool's own for the length of the run).
  With k workers planning in parallel the wall ratio is lower than the one
  of a single process by up to k: ``planner_over_solve`` (the planner's own
  time, summed over processes, over solve()) does not depend on k.

Nothing under hrcsim/ changes: the timers patch ``CpSolver.solve``, the
planner's model class and the pool's worker functions in this process (and
in the workers it starts) only. ``--cprofile N`` adds the N functions of most
own time in a cProfile of the recorded part (a second, profiled pass).
"""

from __future__ import annotations

import argparse
import contextlib
import cProfile
import io
import os
import pstats
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from benchmarks import common

DATA = Path(__file__).resolve().parent / "data"
DEFAULT_DECISIONS = DATA / "decisions.npz"
SAMPLE_DECISIONS = DATA / "sample_decisions.npz"
SCHEMA = "hrcsim-bench-overhead/1"


# --------------------------------------------------------------------------- timers


@dataclass
class Clock:
    """CP-SAT time of this process while ``timed()`` is in force."""

    solve_s: float = 0.0  # inside CpSolver.solve
    build_s: float = 0.0  # model construction to its solve() call
    models: int = 0
    mark: float | None = None

    def read(self) -> dict:
        return {"solve_s": self.solve_s, "build_s": self.build_s, "models": self.models}


CLOCK = Clock()


@contextlib.contextmanager
def timed(clock: Clock = CLOCK):
    """Time every CP-SAT solve() and the building of every planner model, into ``clock``.

    Both build paths (``solver.build``): the modelling layer's (from ``planner._Model()`` to
    ``CpSolver.solve``) and the proto path's (from ``proto.allocation_proto`` / ``schedule_proto``
    to ``proto.solve``, which stands for ``CpSolver.solve``: parameters, ``SolveWrapper``, search).
    """
    from ortools.sat.python import cp_model

    from hrcsim.planning import planner as pm
    from hrcsim.planning import proto

    import threading

    marks: dict[int, float] = {}  # per thread: planning threads (solver.threads) build and solve side by side
    model, solver = pm._Model, cp_model.CpSolver
    own_init = "__init__" in vars(model)
    orig_init, orig_solve = model.__init__, solver.solve
    orig_pa, orig_ps, orig_psolve = proto.allocation_proto, proto.schedule_proto, proto.solve

    def init(self, *a, **k):
        marks[threading.get_ident()] = time.perf_counter()
        orig_init(self, *a, **k)

    def marked(build):
        def f(*a, **k):
            marks[threading.get_ident()] = time.perf_counter()
            return build(*a, **k)
        return f

    def timed_solve(run):
        def f(*a, **k):
            t0 = time.perf_counter()
            mark = marks.pop(threading.get_ident(), None)
            if mark is not None:
                clock.build_s += t0 - mark
            try:
                return run(*a, **k)
            finally:
                clock.solve_s += time.perf_counter() - t0
                clock.models += 1
        return f

    model.__init__, solver.solve = init, timed_solve(orig_solve)
    proto.allocation_proto, proto.schedule_proto = marked(orig_pa), marked(orig_ps)
    proto.solve = timed_solve(orig_psolve)
    try:
        yield clock
    finally:
        solver.solve = orig_solve
        proto.allocation_proto, proto.schedule_proto, proto.solve = orig_pa, orig_ps, orig_psolve
        if own_init:
            model.__init__ = orig_init
        else:
            del model.__init__


def _delta(a: dict, b: dict) -> dict:
    return {k: b[k] - a[k] for k in a}


# Worker side: spawned workers import this module; the pool pickles these two by reference.

WORKERS = {"solve_s": 0.0, "build_s": 0.0, "models": 0}  # main process: what came back from the workers


_IN_WORKER = []  # the worker's timer context, held for the worker's life


def _timed_worker_init(solver_cfg):
    from hrcsim.planning import pool as pool_mod

    _IN_WORKER.append(timed())
    _IN_WORKER[-1].__enter__()
    pool_mod._worker_init(solver_cfg)


class _Timed(list):
    """A worker's plans and its CP-SAT times; unpickled in the main process as the plain list."""

    clock: dict = {}

    def __reduce__(self):
        return _arrived, (list(self), self.clock)


def _arrived(plans, clock):
    for k, v in clock.items():
        WORKERS[k] += v
    return plans


def _timed_worker_solve(ds, crash_marker=None):
    from hrcsim.planning import pool as pool_mod

    before = CLOCK.read()
    out = _Timed(pool_mod._worker_solve(ds, crash_marker))
    out.clock = _delta(before, CLOCK.read())
    return out


@contextlib.contextmanager
def timed_pool():
    """The pool's workers time themselves; the main process times its own solves and the dispatch."""
    from hrcsim.planning import pool as pool_mod

    saved = pool_mod._worker_init, pool_mod._worker_solve, pool_mod.DecisionPool._solve
    dispatch = {"s": 0.0}

    def _solve(self, ds):
        t0 = time.perf_counter()
        try:
            return saved[2](self, ds)
        finally:
            dispatch["s"] += time.perf_counter() - t0

    for k in WORKERS:
        WORKERS[k] = 0
    pool_mod.shutdown_executors()  # no worker started without the timer
    pool_mod._worker_init, pool_mod._worker_solve, pool_mod.DecisionPool._solve = (
        _timed_worker_init, _timed_worker_solve, _solve)
    try:
        with timed() as clock:
            yield clock, dispatch
    finally:
        pool_mod.shutdown_executors()  # nor one kept for later runs
        pool_mod._worker_init, pool_mod._worker_solve, pool_mod.DecisionPool._solve = saved


# --------------------------------------------------------------------------- the two measurements


def _split(planner_s: float, t: dict) -> dict:
    rest = planner_s - t["build_s"] - t["solve_s"]
    return {"build": t["build_s"] / planner_s, "search": t["solve_s"] / planner_s, "rest": rest / planner_s} \
        if planner_s > 0 else {}


def recorded(ds, solver_cfg, cprofile_top: int = 0, builds=("proto",)) -> dict:
    """Each decision once through a fresh in-process Planner per build path (no plan cache).

    With several ``builds`` the paths take turns decision by decision (the order rotating), so
    a loaded machine slows them alike; each gets its own result under its name.
    """
    from hrcsim.planning import planner as pm

    planners = {b: pm.Planner(replace(solver_cfg, cache=False, build=b)) for b in builds}
    rows = {b: {"wall": [], "solve": [], "build": [], "models": []} for b in builds}
    with timed() as clock:
        for n, d in enumerate(ds):
            order = builds[n % len(builds):] + builds[: n % len(builds)]
            for b in order:
                c0 = clock.read()
                t0 = time.perf_counter()
                planners[b].plan(d)
                rows[b]["wall"].append(time.perf_counter() - t0)
                c = _delta(c0, clock.read())
                rows[b]["solve"].append(c["solve_s"])
                rows[b]["build"].append(c["build_s"])
                rows[b]["models"].append(c["models"])
    out = {}
    for b in builds:
        wall, solve, build = (np.asarray(rows[b][x], float) for x in ("wall", "solve", "build"))
        tot = {"planner_s": float(wall.sum()), "solve_s": float(solve.sum()), "build_s": float(build.sum()),
               "models": int(np.sum(rows[b]["models"]))}
        solved = solve > 0
        out[b] = {
            "decisions": len(ds),
            "models": tot["models"],
            "schedule_memo_hits": int(planners[b].schedule_hits),
            "planner_ms_per_decision": {"p50": 1e3 * common.pct(wall, 50), "mean": 1e3 * float(wall.mean())},
            "solve_ms_per_decision": {"p50": 1e3 * common.pct(solve, 50), "mean": 1e3 * float(solve.mean())},
            "build_ms_per_model": 1e3 * tot["build_s"] / max(1, tot["models"]),
            "solve_ms_per_model": 1e3 * tot["solve_s"] / max(1, tot["models"]),
            "overhead_ratio": tot["planner_s"] / tot["solve_s"] if tot["solve_s"] else float("nan"),
            "overhead_ratio_median_per_decision": float(np.median(wall[solved] / solve[solved])) if solved.any() else float("nan"),
            "split": _split(tot["planner_s"], tot),
            "totals": tot,
        }
    if cprofile_top:
        for b in builds:
            q = pm.Planner(replace(solver_cfg, cache=False, build=b))
            pr = cProfile.Profile()
            pr.enable()
            for d in ds:
                q.plan(d)
            pr.disable()
            st = pstats.Stats(pr, stream=io.StringIO())
            top = sorted(st.stats.items(), key=lambda kv: kv[1][2], reverse=True)[:cprofile_top]
            out[b]["cprofile_top_tottime"] = [
                {"function": f"{Path(f).name}:{ln}({fn})", "calls": nc, "tottime_s": tt, "cumtime_s": ct}
                for (f, ln, fn), (_, nc, tt, ct, _) in top]
    return out


def through_pool(cfg, cells, per_cell, build: str = "proto") -> dict:
    """One instrumented run with timed solves in the main process and in every worker."""
    from hrcsim.run import simulate

    cfg = replace(cfg, solver=replace(cfg.solver, build=build))

    with timed_pool() as (clock, dispatch), common.instrumented() as pools:
        c0 = clock.read()
        r = simulate.simulate(cfg, cells, per_cell)
        main = _delta(c0, clock.read())
    p, t = pools[0], r.timing
    tot = {k: main[k] + WORKERS[k] for k in main}
    solved = max(1, int(p.solved))
    planner_s = float(p.solve_s)  # Planner.plan wall of every fresh plan, summed over the processes
    return {
        "episodes": len(r.episodes),
        "processes": int(p.n_procs),
        "threads": bool(getattr(p, "threads", False)),  # solver.threads: the workers are threads of this process
        "decisions": int(t.decisions),
        "solved": int(p.solved),
        "cache_hits": int(p.hits),
        "models": tot["models"],
        "models_in_workers": WORKERS["models"],
        "planning_s": float(t.planning_s),
        "wall_s": float(t.total_s),
        "planning_ms_per_solved": 1e3 * t.planning_s / solved,
        "planner_ms_per_solved": 1e3 * planner_s / solved,
        "solve_ms_per_solved": 1e3 * tot["solve_s"] / solved,
        "overhead_ratio": t.planning_s / tot["solve_s"] if tot["solve_s"] else float("nan"),
        "planner_over_solve": planner_s / tot["solve_s"] if tot["solve_s"] else float("nan"),
        "planning_split": {  # of the planning wall
            "solver_dispatch": dispatch["s"] / t.planning_s if t.planning_s else float("nan"),
            "outside (decisions, cache keys, store)": 1 - dispatch["s"] / t.planning_s if t.planning_s else float("nan"),
        },
        # Per solved decision, in wall time: the profile of the planning wall. "ipc" is the dispatch
        # wall the planner's own time cannot fill when spread evenly over the processes (pickling,
        # pipes, waiting, imbalance); 0 up to noise with one process.
        "profile_ms_per_solved": {
            "search": 1e3 * tot["solve_s"] / int(p.n_procs) / solved,
            "build": 1e3 * tot["build_s"] / int(p.n_procs) / solved,
            "python_planner": 1e3 * (planner_s - tot["solve_s"] - tot["build_s"]) / int(p.n_procs) / solved,
            "ipc": 1e3 * max(0.0, dispatch["s"] - planner_s / int(p.n_procs)) / solved,
            "python_pool": 1e3 * (t.planning_s - dispatch["s"]) / solved,
            "transfer (not planning)": 1e3 * t.transfer_s / solved,
        },
        "split": _split(planner_s, tot),  # of the planner's own time, summed over the processes
        "totals": {"planner_s": planner_s, "dispatch_s": dispatch["s"], **tot},
    }


# --------------------------------------------------------------------------- main


def report(doc: dict) -> str:
    lines = []
    for b, r in doc.get("recorded", {}).items():
        s = r["split"]
        lines.append(
            f"recorded [{b}]: {r['decisions']} decisions, {r['models']} models ({r['schedule_memo_hits']} schedule memo hits); "
            f"Planner.plan {r['planner_ms_per_decision']['mean']:.2f} ms/decision (p50 {r['planner_ms_per_decision']['p50']:.2f}), "
            f"solve() {r['solve_ms_per_decision']['mean']:.2f} ms; overhead ratio {r['overhead_ratio']:.2f} "
            f"(median per decision {r['overhead_ratio_median_per_decision']:.2f}); "
            f"build {100 * s['build']:.0f} % / search {100 * s['search']:.0f} % / rest {100 * s['rest']:.0f} %")
        for row in r.get("cprofile_top_tottime", []):
            lines.append(f"    {row['tottime_s']:8.3f} s {row['calls']:>8d}  {row['function']}")
    for b, r in doc.get("pool", {}).items():
        s, q = r["split"], r["planning_split"]
        prof = ", ".join(f"{k} {v:.2f}" for k, v in r["profile_ms_per_solved"].items())
        lines.append(
            f"pool [{b}]: {r['episodes']} episodes, {r['processes']} {'thread' if r.get('threads') else 'process'}(s), "
            f"{r['solved']} solved of {r['decisions']}; "
            f"planning {r['planning_ms_per_solved']:.2f} ms wall per solved decision "
            f"({100 * q['solver_dispatch']:.0f} % in the solver dispatch), Planner.plan {r['planner_ms_per_solved']:.2f} ms, "
            f"solve() {r['solve_ms_per_solved']:.2f} ms; overhead ratio {r['overhead_ratio']:.2f}, "
            f"planner/solve {r['planner_over_solve']:.2f}; "
            f"build {100 * s['build']:.0f} % / search {100 * s['search']:.0f} % / rest {100 * s['rest']:.0f} %\n"
            f"    wall ms per solved decision: {prof}")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks overhead", description=__doc__.split("\n\n")[0])
    ap.add_argument("--part", default="recorded,pool")
    ap.add_argument("--decisions", type=Path, default=None, help=f"a file of `benchmarks record` (default {DEFAULT_DECISIONS.name})")
    ap.add_argument("--limit", type=int, default=1000, help="recorded decisions planned (random, seeded); 0 = all")
    ap.add_argument("--humans", type=int, default=8, help="humans per cell of the pool run")
    ap.add_argument("--population", choices=("study", "cell"), default="study")
    ap.add_argument("--cell", default=common.MID_CELL)
    ap.add_argument("--cprofile", type=int, default=0, metavar="N", help="top N functions of a profiled pass")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="Hydra override")
    ap.add_argument("--builds", default="reference,proto",
                    help="solver.build paths measured side by side (recorded: interleaved; pool: one run each)")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--quick", action="store_true", help=f"{SAMPLE_DECISIONS.name}, 1 human per cell (CI)")
    a = ap.parse_args(argv)
    parts = set(a.part.split(","))
    builds = tuple(a.builds.split(","))
    if not any(o.split("=", 1)[0].lstrip("+") == "dynamics" for o in a.set):
        a.set = ["dynamics=event", *a.set]  # the planner's benchmark; the config's default is mjx
    path = a.decisions or (SAMPLE_DECISIONS if a.quick else DEFAULT_DECISIONS)
    humans = 1 if a.quick else a.humans
    cfg = common.compose_or_exit(*common.cell_overrides(a.population, a.cell), *a.set)
    doc = {"schema": SCHEMA, "created": common.now(), "argv": sys.argv[1:] if argv is None else list(argv),
           "machine": common.machine(), "git": common.git_state(), "overrides": a.set,
           "solver": {k: getattr(cfg.solver, k) for k in vars(cfg.solver)}}
    cpu0 = common.cpu_times()
    if "recorded" in parts:
        df = common.load_decisions(path)
        ds = [df.decisions[i] for i in common.pick(len(df.decisions), a.limit, seed=2)]
        doc["recorded_from"] = {"file": path.name, "of": len(df.decisions), "created": df.meta.get("created")}
        doc["recorded"] = recorded(ds, cfg.solver, a.cprofile, builds)
    if "pool" in parts:
        cells, per_cell = common.population(cfg, a.population, humans * (27 if a.population == "study" else 1))
        doc["pool"] = {b: through_pool(cfg, cells, per_cell, b) for b in builds}
    doc["machine"]["load_avg_end"] = list(os.getloadavg())
    doc["machine"]["cpu_share"] = common.cpu_share(cpu0, common.cpu_times())
    out = common.write_json(a.out or common.RESULTS / ("overhead_quick.json" if a.quick else "overhead.json"), doc)
    print(report(doc))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":  # as benchmarks.overhead, so that the workers and this process share the module
    from benchmarks.overhead import main as _main

    sys.exit(_main())
