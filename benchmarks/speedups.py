"""Planner speed-ups, one at a time, each against the baseline side by side; and the profile.

    python -m benchmarks.speedups [--part e2e,solver,profile] [--humans 8] [--repeats 3]
                                  [--decisions benchmarks/data/decisions.npz] [--limit 1500]
                                  [--out benchmarks/results/speedups.json]

* ``e2e``: whole runs (27 study cells x ``--humans``), the baseline config
  against one change at a time: the plan cache off (``solver.cache=false``),
  one process instead of two (``solver.processes=1``). The variants run in
  turn inside each repeat, the order rotating from repeat to repeat, so slow
  spells of a shared machine spread over all of them; medians are reported.
* ``solver``: the recorded decisions, in this process, one decision at a
  time through each variant of the CP-SAT planner in rotating order (cache
  off): presolve on; CP-SAT's default linearization in the scheduling model;
  linearization 0 in the allocation model too; CpModel built without its
  pre-PEP8 aliases (OR-Tools 9.15 binds ~60 camelCase wrappers on every new
  model); and every plan checked equal to the baseline's.
* ``profile``: cProfile of a planning-heavy run (``solver.processes=1``, so
  the solves happen in the profiled process) and of the planner alone on
  the recorded decisions, grouped into buckets.

The variants that hrcsim does not expose as config (presolve, linearization,
the CpModel aliases) are applied from here by patching the planner module
or OR-Tools in this process only; nothing under hrcsim/ changes.
"""

from __future__ import annotations

import argparse
import contextlib
import cProfile
import io
import json
import os
import pstats
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from benchmarks import common

E2E_VARIANTS = {  # name -> (Hydra overrides, CpModel aliases off in this process)
    "baseline": ([], False),
    "cache off": (["solver.cache=false"], False),
    "processes=1": (["solver.processes=1"], False),
    # (hrcsim.planning.planner builds its models without the aliases since 548f28a: the last
    # variant of the earlier runs, "processes=1, no CpModel aliases", is the planner now)
    "processes=1; planner.py at 28a7e48": (["solver.processes=1"], False),
    "schedule memo off": (["solver.schedule_memo=false"], False),
}
BASE_REV = "28a7e48"  # the planner before this round's speed-ups


@contextlib.contextmanager
def planner_module(mod):
    """The pool plans with ``mod`` (another revision of hrcsim/planning/planner.py) in this process."""
    from hrcsim.planning import pool as pool_mod

    with _patched(pool_mod, "planner_mod", mod):
        yield


def e2e_context(name: str):
    if name.endswith("planner.py at " + BASE_REV):
        return planner_module(planner_at(BASE_REV))
    return no_cpmodel_aliases() if E2E_VARIANTS[name][1] else contextlib.nullcontext()


# --------------------------------------------------------------------------- end to end


def e2e(humans: int, repeats: int, base_overrides: list[str], names: list[str] | None = None) -> dict:
    from benchmarks.run import run_once

    names = names or list(E2E_VARIANTS)
    runs = {k: [] for k in names}
    for rep in range(repeats):
        order = names[rep % len(names):] + names[: rep % len(names)]
        for name in order:
            overrides, no_aliases = E2E_VARIANTS[name]
            cfg = common.compose(*base_overrides, *overrides)
            cells, per_cell = common.population(cfg, "study", humans * 27)
            cpu0 = common.cpu_times()
            with e2e_context(name):
                r = run_once(cfg, cells, per_cell)
            r["cpu_share"] = common.cpu_share(cpu0, common.cpu_times())
            r["fresh_solve_ms_p50"] = 1e3 * common.pct(r.pop("fresh_solve_s"), 50)
            r["load_avg_1m"] = os.getloadavg()[0]
            runs[name].append(r)
            print(f"  e2e rep {rep} {name:32s} wall {r['wall_s']:.1f} s planning {r['planning_s']:.1f} s "
                  f"(load {r['load_avg_1m']:.1f}, steal {100 * r['cpu_share'].get('steal', float('nan')):.0f} %)",
                  file=sys.stderr, flush=True)
    return summarize_e2e(runs, humans, repeats)


def summarize_e2e(runs: dict, humans: int, repeats: int) -> dict:
    """Medians per variant, and paired ratios: each repeat's variant over the same repeat's baseline.

    The paired ratio is the robust number on a machine whose speed drifts
    from one minute to the next (the medians of absolute times are not).
    """
    names = list(runs)

    def paired(name, ref):
        return float(np.median([a["planning_s"] / b["planning_s"] for a, b in zip(runs[name], runs[ref])]))

    base_plan = np.median([r["planning_s"] for r in runs["baseline"]])
    base_wall = np.median([r["wall_s"] - r["compile_s"] for r in runs["baseline"]])
    out = {"humans_per_cell": humans, "episodes": humans * 27, "repeats": repeats, "variants": {}}
    for name in names:
        rs = runs[name]
        plan = float(np.median([r["planning_s"] for r in rs]))
        wall = float(np.median([r["wall_s"] - r["compile_s"] for r in rs]))
        v = {
            "overrides": E2E_VARIANTS.get(name, ([], False))[0],
            "cpmodel_aliases_off": E2E_VARIANTS.get(name, ([], False))[1],
            "planning_s": plan,
            "wall_excl_compile_s": wall,
            "episodes_per_s_excl_compile": humans * 27 / wall,
            "solved": int(np.median([r["solved"] for r in rs])),
            "decisions": int(np.median([r["decisions"] for r in rs])),
            "fresh_solve_ms_p50": float(np.median([r["fresh_solve_ms_p50"] for r in rs])),
            "planning_vs_baseline": plan / base_plan,
            "wall_vs_baseline": wall / base_wall,
            "planning_paired_ratio_median": paired(name, "baseline"),
            "per_repeat": rs,
        }
        if name != "processes=1" and "processes=1" in runs:
            v["planning_paired_ratio_vs_processes1"] = paired(name, "processes=1")
        out["variants"][name] = v
    return out


# --------------------------------------------------------------------------- cells one by one (as a sweep runs them)


def cells_sequential(humans: int, repeats: int, base_overrides: list[str]) -> dict:
    """The 27 study cells one ``simulate`` each, in one process, as ``hrcsim sweep`` runs them.

    ``per-cell plans``: the plan store is emptied before every cell (what each
    cell's own cache gave before plans were shared); ``shared plans``: the
    cells reuse each other's plans (``hrcsim.planning.pool.shared_plans``). The two
    alternate, order rotating per repeat; the episode records of both are
    checked equal.
    """
    from hrcsim.planning import pool as pool_mod
    from hrcsim.run import simulate

    cfg = common.compose(*base_overrides)
    cells, per_cell = common.population(cfg, "study", humans * 27)
    names = ["per-cell plans", "shared plans"]
    runs = {k: [] for k in names}
    frames = {}
    for rep in range(repeats):
        for name in (names if rep % 2 == 0 else names[::-1]):
            pool_mod.clear_shared_plans()
            t0 = time.perf_counter()
            tot = {"planning_s": 0.0, "solved": 0, "decisions": 0, "cache_hits": 0, "wall_s": 0.0}
            eps = []
            for cell in cells:
                if name == "per-cell plans":
                    pool_mod.clear_shared_plans()
                r = simulate.simulate(cfg, [cell], per_cell)
                tot["planning_s"] += r.timing.planning_s
                tot["solved"] += r.pool["solved"]
                tot["decisions"] += r.timing.decisions
                tot["cache_hits"] += r.pool["cache_hits"]
                eps.append(r.episodes)
            tot["wall_s"] = time.perf_counter() - t0
            tot["load_avg_1m"] = os.getloadavg()[0]
            runs[name].append(tot)
            frames.setdefault(name, eps)
            print(f"  cells rep {rep} {name:16s} wall {tot['wall_s']:.1f} s planning {tot['planning_s']:.1f} s "
                  f"solved {tot['solved']} of {tot['decisions']}", file=sys.stderr, flush=True)
    pool_mod.clear_shared_plans()
    same = all(a.equals(b) for a, b in zip(frames[names[0]], frames[names[1]]))
    out = {"humans_per_cell": per_cell, "cells": len(cells), "repeats": repeats, "episode_records_equal": same,
           "variants": {}}
    for name in names:
        rs = runs[name]
        out["variants"][name] = {
            "planning_s": float(np.median([r["planning_s"] for r in rs])),
            "wall_s": float(np.median([r["wall_s"] for r in rs])),
            "solved": int(np.median([r["solved"] for r in rs])),
            "decisions": int(np.median([r["decisions"] for r in rs])),
            "solves_per_decision": float(np.median([r["solved"] / r["decisions"] for r in rs])),
            "planning_paired_ratio_median": float(np.median(
                [a["planning_s"] / b["planning_s"] for a, b in zip(rs, runs[names[0]])])),
            "wall_paired_ratio_median": float(np.median(
                [a["wall_s"] / b["wall_s"] for a, b in zip(rs, runs[names[0]])])),
            "per_repeat": rs,
        }
    return out


def print_cells(c: dict) -> None:
    print(f"\n27 cells one by one x {c['humans_per_cell']} humans, {c['repeats']} repeats; "
          f"episode records equal: {c['episode_records_equal']}")
    print(f"{'variant':18s}{'plan s':>8s}{'wall s':>8s}{'solved':>8s}{'dec':>8s}{'solve/dec':>10s}{'plan x':>8s}{'wall x':>8s}")
    for name, v in c["variants"].items():
        print(f"{name:18s}{v['planning_s']:8.1f}{v['wall_s']:8.1f}{v['solved']:8d}{v['decisions']:8d}"
              f"{v['solves_per_decision']:10.3f}{v['planning_paired_ratio_median']:8.2f}{v['wall_paired_ratio_median']:8.2f}")


# --------------------------------------------------------------------------- solver variants


@contextlib.contextmanager
def _patched(obj, name, value):
    saved = getattr(obj, name)
    setattr(obj, name, value)
    try:
        yield
    finally:
        setattr(obj, name, saved)


def no_cpmodel_aliases():
    """OR-Tools 9.15's CpModel() binds ~60 deprecated camelCase wrappers per model; skip that here."""
    from ortools.sat.python import cp_model

    return _patched(cp_model.CpModel, "_add_pre_pep8_methods", lambda self: None)


def solver_variants(solver_cfg):
    """name -> (planner, context manager factory applied around each plan call)."""
    from hrcsim.planning import planner as pm

    cfg = replace(solver_cfg, cache=False)

    def planner(**params):
        p = pm.Planner(cfg)
        p.params = replace(p.params, **params)
        return p

    orig_solver = pm._solver

    def lin0_everywhere(params, linearization_level=None):
        return orig_solver(params, 0 if linearization_level is None else linearization_level)

    return {
        "baseline": (planner(), contextlib.nullcontext),
        "presolve on": (planner(presolve=True), contextlib.nullcontext),
        "schedule linearization default": (
            planner(), lambda: _patched(pm, "SCHEDULE_LINEARIZATION_LEVEL", None)),
        "allocation linearization 0": (planner(), lambda: _patched(pm, "_solver", lin0_everywhere)),
        "CpModel without pre-PEP8 aliases": (planner(), no_cpmodel_aliases),
    }


def _same_plan(a, b) -> bool:
    return (
        (a.action, a.spot, a.status, a.retries) == (b.action, b.spot, b.status, b.retries)
        and np.array_equal(a.assign, b.assign)
        and np.array_equal(a.reject, b.reject)
        and ((np.isnan(a.makespan) and np.isnan(b.makespan)) or a.makespan == b.makespan)
    )


def interleaved_ab(planners: dict, ds, base: str) -> dict:
    """Every decision through every (planner, context) in rotating order; times and plan agreement vs ``base``."""
    names = list(planners)
    times = {k: [] for k in names}
    same = {k: 0 for k in names}
    same_ms = {k: 0 for k in names}
    for i, d in enumerate(ds):
        order = names[i % len(names):] + names[: i % len(names)]
        plans = {}
        for name in order:
            p, ctx = planners[name]
            with ctx():
                t0 = time.perf_counter()
                plans[name] = p.plan(d)
                times[name].append(time.perf_counter() - t0)
        for name in names:
            same[name] += _same_plan(plans[name], plans[base])
            a, b = plans[name].makespan, plans[base].makespan
            same_ms[name] += bool((np.isnan(a) and np.isnan(b)) or a == b)
    t_base = np.asarray(times[base])
    out = {"decisions": len(ds), "variants": {}}
    for name in names:
        t = np.asarray(times[name])
        out["variants"][name] = {
            "p50_ms": 1e3 * common.pct(t, 50),
            "p90_ms": 1e3 * common.pct(t, 90),
            "p99_ms": 1e3 * common.pct(t, 99),
            "mean_ms": 1e3 * float(t.mean()),
            "total_vs_baseline": float(t.sum() / t_base.sum()),
            "median_per_decision_ratio": float(np.median(t / t_base)),
            "same_plans_as_baseline": same[name],
            "same_makespan_as_baseline": same_ms[name],
        }
    return out


def solver_ab(ds, solver_cfg) -> dict:
    return interleaved_ab(solver_variants(solver_cfg), ds, "baseline")


def allocation_ties(ds, solver_cfg) -> dict:
    """Where presolve / allocation linearization 0 pick another allocation: is its objective the same?

    The objective is lexicographic (z, then human time), so a different q
    with the same pair is a tie among optima, not a worse allocation.
    """
    from hrcsim.planning import planner as pm

    scale = int(solver_cfg.cost_scale)
    base = pm.Planner(replace(solver_cfg, cache=False)).params
    orig = pm._solver

    def lin0(params, linearization_level=None):
        return orig(params, 0 if linearization_level is None else linearization_level)

    def key(inst, q):
        ch, cr, load = pm.allocation_costs(inst, scale)
        idx = np.flatnonzero(inst.in_i)
        hum = q[idx] == pm.Q_HUMAN
        return int(max(ch[idx][hum].sum(), cr[idx][~hum].sum() + load)), int(inst.dh[idx][hum].sum())

    out = {}
    for name in ("presolve on", "allocation linearization 0", "symmetry + probing at defaults"):
        differ = same_objective = 0
        for d in ds:
            inst = pm.prepare(d, scale)
            qa, _ = pm._allocate(inst, scale, [], base)
            if name == "presolve on":
                qb, _ = pm._allocate(inst, scale, [], replace(base, presolve=True))
            elif name == "symmetry + probing at defaults":
                with _patched(pm, "SEARCH_PARAMS", {}):
                    qb, _ = pm._allocate(inst, scale, [], base)
            else:
                with _patched(pm, "_solver", lin0):
                    qb, _ = pm._allocate(inst, scale, [], base)
            if qa is not None and qb is not None and not np.array_equal(qa, qb):
                differ += 1
                same_objective += key(inst, qa) == key(inst, qb)
        out[name] = {"allocations": len(ds), "differ": differ, "differ_with_same_objective": same_objective}
    return out


# --------------------------------------------------------------------------- planner at a git revision vs now


def planner_at(rev: str):
    """``hrcsim/planning/planner.py`` as committed at ``rev``, imported as a module of its own (for A/B)."""
    import importlib.util
    import tempfile

    src = subprocess.run(["git", "show", f"{rev}:hrcsim/planning/planner.py"], cwd=common.REPO, capture_output=True,
                         text=True, check=True).stdout
    d = Path(tempfile.mkdtemp(prefix="hrcsim_planner_"))
    f = d / f"planner_{rev[:10]}.py"
    f.write_text(src)
    spec = importlib.util.spec_from_file_location(f"_planner_{rev[:10]}", f)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod


def revision_ab(ds, solver_cfg, base_rev: str, variants: dict | None = None) -> dict:
    """The planner at ``base_rev`` against the working tree's (and any extra variants), per decision, interleaved.

    ``variants``: name -> (planner with ``plan(d)``, context manager factory
    around each call). Every plan is compared with the base revision's: same
    action, spot, assignments, rejects, status, retries and makespan.
    """
    from hrcsim.planning import planner as pm

    old = planner_at(base_rev)
    cfg = replace(solver_cfg, cache=False)
    none = contextlib.nullcontext
    planners = {f"planner.py at {base_rev[:7]}": (old.Planner(cfg), none), "working tree": (pm.Planner(cfg), none)}
    planners.update(variants or {})
    out = interleaved_ab(planners, ds, next(iter(planners)))
    return {"decisions": out["decisions"], "base_rev": base_rev, "variants": out["variants"]}


# --------------------------------------------------------------------------- hints and model reuse (measured, not adopted)


@contextlib.contextmanager
def _hinting(state: dict):
    """Around CpSolver.solve: record each model's solution, or hint each model with a recorded one.

    ``state["mode"]``: "record" appends the solution of every solve to
    ``state["rec"]``; "hint" adds ``state["rec"][k]`` as the full hint of the
    k-th solve; anything else leaves the solve alone.
    """
    from ortools.sat.python import cp_model

    orig = cp_model.CpSolver.solve

    def solve(self, m, *a, **k):
        if state.get("mode") == "hint":
            sol = state["rec"][state["k"]]
            m.proto.solution_hint.vars.extend(range(len(sol)))
            m.proto.solution_hint.values.extend(sol)
        r = orig(self, m, *a, **k)
        if state.get("mode") == "record":
            state["rec"].append(list(self.response_proto.solution))
        state["k"] = state.get("k", 0) + 1
        return r

    with _patched(cp_model.CpSolver, "solve", solve):
        yield


def oracle_hints(ds, solver_cfg) -> dict:
    """The most hints could give: each model hinted with its own optimal solution, against no hint, interleaved.

    A real warm start (the previous plan of the episode) is a worse hint:
    the instance has changed since. Also: whether a hint changes *which*
    optimum comes back, where there are several (ties in the allocation
    objective, found as the allocations presolve-on returns differently):
    each is hinted with the other optimum.
    """
    from hrcsim.planning import planner as pm

    p = pm.Planner(replace(solver_cfg, cache=False))
    st: dict = {}
    t_plain, t_hint, same = [], [], 0
    with _hinting(st):
        for j, d in enumerate(ds):
            st.clear()
            st.update(mode="record", rec=[])
            p.plan(d)
            rec = st["rec"]
            res = {}
            for mode in (("plain", "hint") if j % 2 == 0 else ("hint", "plain")):
                st.clear()
                st.update(mode=mode, rec=rec, k=0)
                t0 = time.perf_counter()
                res[mode] = p.plan(d)
                (t_hint if mode == "hint" else t_plain).append(time.perf_counter() - t0)
            same += int(_same_plan(res["plain"], res["hint"]))
        scale = int(solver_cfg.cost_scale)
        base = p.params
        ties = changed = 0
        for d in ds:
            inst = pm.prepare(d, scale)
            st.clear()
            qa, _ = pm._allocate(inst, scale, [], base)
            st.update(mode="record", rec=[])
            qb, _ = pm._allocate(inst, scale, [], replace(base, presolve=True))
            if qa is None or qb is None or np.array_equal(qa, qb):
                continue
            ties += 1
            st.update(mode="hint", k=0)  # the presolve-on optimum as the hint of the default solve
            qh, _ = pm._allocate(inst, scale, [], base)
            changed += int(not np.array_equal(qh, qa))
    tp, th = np.asarray(t_plain), np.asarray(t_hint)
    return {
        "decisions": len(ds),
        "plain_p50_ms": 1e3 * common.pct(tp, 50),
        "oracle_hinted_p50_ms": 1e3 * common.pct(th, 50),
        "total_vs_plain": float(th.sum() / tp.sum()),
        "median_per_decision_ratio": float(np.median(th / tp)),
        "same_plans": same,
        "allocations_with_two_optima": ties,
        "hint_changed_the_returned_optimum": changed,
    }


def model_reuse(ds, solver_cfg) -> dict:
    """Per model: Python building, cloning a built model, copying its proto, and CP-SAT's solve.

    A template (build once per structure, copy, patch bounds and
    coefficients) can save at most the building time less a copy.
    """
    from ortools.sat.python import cp_model

    from hrcsim.planning import planner as pm

    T = {"build": [], "clone": [], "copy_proto": [], "solve": []}
    mark = {}
    orig_solve, orig_init = cp_model.CpSolver.solve, pm._Model.__init__

    def init(self, *a, **k):
        mark["t"] = time.perf_counter()
        orig_init(self, *a, **k)

    def solve(self, m, *a, **k):
        T["build"].append(time.perf_counter() - mark["t"])
        t0 = time.perf_counter()
        m.clone()
        T["clone"].append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        copy = pm._Model.__new__(pm._Model)
        orig_init(copy)
        copy.proto.copy_from(m.proto)
        T["copy_proto"].append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        r = orig_solve(self, m, *a, **k)
        T["solve"].append(time.perf_counter() - t0)
        return r

    p = pm.Planner(replace(solver_cfg, cache=False))
    with _patched(cp_model.CpSolver, "solve", solve), _patched(pm._Model, "__init__", init):
        for d in ds:
            p.plan(d)
    out = {"decisions": len(ds), "models": len(T["solve"])}
    for k, v in T.items():
        out[f"{k}_ms_p50"] = 1e3 * common.pct(v, 50)
        out[f"{k}_ms_mean"] = 1e3 * float(np.mean(v))
    return out


# --------------------------------------------------------------------------- profile

BUCKETS = {  # substring of "file:line(function)" -> bucket; first match wins, cumulative time
    "CP-SAT search (C++ solve)": "cp_model_helper.solve",
    "CpModel() pre-PEP8 aliases": "_add_pre_pep8_methods",
    "allocation model (build + solve)": "planner.py:" + "_allocate",
    "scheduling model (build + solve)": "planner.py:" + "_schedule",
    "prepare (instance sets)": "planner.py:" + "prepare",
    "acting rule": "plan_from_schedule",
    "cache key": "cache_key",
    "pool.decision (views -> Decision)": "pool.py:" + "decision",
    "pool.plan": "pool.py:" + "plan",
    "jitted round functions (stepping + compile)": "simulate.py:" + "_timed",
    "device -> host (device_get)": "device_get",
    "episode records (metrics)": "metrics.py:",
}


def _buckets(st: pstats.Stats, total: float) -> dict:
    out = {}
    for bucket, pat in BUCKETS.items():
        cum = 0.0
        for (file, line, fn), (cc, nc, tt, ct, callers) in st.stats.items():
            key = f"{file}:{line}({fn})"
            if ":" in pat:
                f_pat, fn_pat = pat.split(":")
                name_match = f_pat in file and fn_pat in ("", fn)
            else:
                name_match = pat in key
            if name_match:
                cum = max(cum, ct)  # the outermost entry (recursion-free here)
        out[bucket] = {"cum_s": cum, "fraction": cum / total if total else float("nan")}
    return out


def _top(st: pstats.Stats, n: int = 15) -> list[dict]:
    rows = sorted(st.stats.items(), key=lambda kv: kv[1][2], reverse=True)[:n]
    return [
        {"function": f"{Path(f).name}:{l}({fn})", "calls": nc, "tottime_s": tt, "cumtime_s": ct}
        for (f, l, fn), (cc, nc, tt, ct, _) in rows
    ]


def profile_run(humans: int, base_overrides: list[str]) -> dict:
    from hrcsim.run import simulate

    cfg = common.compose(*base_overrides, "solver.processes=1")
    cells, per_cell = common.population(cfg, "study", humans * 27)
    pr = cProfile.Profile()
    t0 = time.perf_counter()
    pr.enable()
    r = simulate.simulate(cfg, cells, per_cell)
    pr.disable()
    wall = time.perf_counter() - t0
    st = pstats.Stats(pr, stream=io.StringIO())
    t = r.timing
    return {
        "episodes": per_cell * len(cells),
        "wall_s_profiled": wall,
        "timing_split": {k: getattr(t, k) for k in ("stepping_s", "planning_s", "transfer_s", "compile_s", "rest_s")},
        "buckets": _buckets(st, wall),
        "top_tottime": _top(st),
    }


def profile_planner(ds, solver_cfg) -> dict:
    from hrcsim.planning import planner as pm

    p = pm.Planner(replace(solver_cfg, cache=False))
    pr = cProfile.Profile()
    t0 = time.perf_counter()
    pr.enable()
    for d in ds:
        p.plan(d)
    pr.disable()
    wall = time.perf_counter() - t0
    st = pstats.Stats(pr, stream=io.StringIO())
    return {"decisions": len(ds), "wall_s_profiled": wall, "buckets": _buckets(st, wall), "top_tottime": _top(st)}


def unprofiled_split(ds, solver_cfg) -> dict:
    """Without a profiler: time in CP-SAT's solve calls, in CpModel(), and the rest of Planner.plan."""
    from ortools.sat.python import cp_model

    from hrcsim.planning import planner as pm

    acc = {"solve": 0.0, "cpmodel_init": 0.0}
    orig_solve, orig_init = cp_model.CpSolver.solve, cp_model.CpModel.__init__

    def solve(self, *a, **k):
        t0 = time.perf_counter()
        try:
            return orig_solve(self, *a, **k)
        finally:
            acc["solve"] += time.perf_counter() - t0

    def init(self, *a, **k):
        t0 = time.perf_counter()
        try:
            return orig_init(self, *a, **k)
        finally:
            acc["cpmodel_init"] += time.perf_counter() - t0

    p = pm.Planner(replace(solver_cfg, cache=False))
    with _patched(cp_model.CpSolver, "solve", solve), _patched(cp_model.CpModel, "__init__", init):
        t0 = time.perf_counter()
        for d in ds:
            p.plan(d)
        total = time.perf_counter() - t0
    return {
        "decisions": len(ds),
        "total_s": total,
        "per_decision_ms": 1e3 * total / len(ds),
        "cpsat_solve_fraction": acc["solve"] / total,
        "cpmodel_init_fraction": acc["cpmodel_init"] / total,
        "python_rest_fraction": 1 - (acc["solve"] + acc["cpmodel_init"]) / total,
    }


# --------------------------------------------------------------------------- main


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--part", default="e2e,solver,profile")
    ap.add_argument("--humans", type=int, default=8, help="humans per study cell in the e2e and profile runs")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--decisions", type=Path, default=Path(__file__).resolve().parent / "data" / "decisions.npz")
    ap.add_argument("--limit", type=int, default=1500, help="recorded decisions in the solver A/B and profile")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--e2e-variants", default="", help="comma-separated names of E2E_VARIANTS (default: all)")
    ap.add_argument("--base-rev", default="28a7e48", help="git revision of hrcsim/planning/planner.py for --part ab")
    ap.add_argument("--out", type=Path, default=common.RESULTS / "speedups.json")
    a = ap.parse_args(argv)
    if not any(o.split("=", 1)[0].lstrip("+") == "dynamics" for o in a.set):
        a.set = ["dynamics=event", *a.set]  # the planner's benchmark; the config's default is mjx since 482acb9
    parts = set(a.part.split(","))
    doc = {"schema": "hrcsim-bench-speedups/1", "created": common.now(), "machine": common.machine(),
           "git": common.git_state(), "overrides": a.set}
    if a.out.exists():  # keep the parts not rerun
        old = json.loads(a.out.read_text())
        doc.update({k: v for k, v in old.items() if k in ("e2e", "solver", "profile", "ab", "cells", "hints", "reuse") and k not in parts})
    cfg = common.compose(*a.set)
    if parts & {"solver", "profile", "ab", "hints", "reuse"}:
        df = common.load_decisions(a.decisions)
        from benchmarks.milp_baseline import pick

        ds = [df.decisions[i] for i in pick(len(df.decisions), a.limit, seed=2)]
    if "ab" in parts:
        from hrcsim.planning import planner as pm

        doc["ab"] = revision_ab(ds, cfg.solver, a.base_rev, {
            "working tree, CP-SAT symmetry + probing at defaults": (
                pm.Planner(replace(cfg.solver, cache=False)), lambda: _patched(pm, "SEARCH_PARAMS", {})),
        })
        doc["ab"]["allocation_ties"] = allocation_ties(ds, cfg.solver)
        print_solver(doc["ab"])
    if "solver" in parts:
        doc["solver"] = solver_ab(ds, cfg.solver)
        doc["solver"]["allocation_ties"] = allocation_ties(ds, cfg.solver)
        print_solver(doc["solver"])
    if "hints" in parts:
        doc["hints"] = oracle_hints(ds[:500], cfg.solver)
        print(json.dumps(doc["hints"], indent=1, default=common._jsonable))
    if "reuse" in parts:
        doc["reuse"] = model_reuse(ds[:600], cfg.solver)
        print(json.dumps(doc["reuse"], indent=1, default=common._jsonable))
    if "cells" in parts:
        doc["cells"] = cells_sequential(a.humans, a.repeats, a.set)
        print_cells(doc["cells"])
    if "e2e" in parts:
        doc["e2e"] = e2e(a.humans, a.repeats, a.set, a.e2e_variants.split(",") if a.e2e_variants else None)
        print_e2e(doc["e2e"])
    if "profile" in parts:
        doc["profile"] = {
            "run": profile_run(a.humans, a.set),
            "planner": profile_planner(ds[:1000], cfg.solver),
            "planner_unprofiled": unprofiled_split(ds[:1000], cfg.solver),
        }
        print_profile(doc["profile"])
    doc["machine"]["load_avg_end"] = list(os.getloadavg())
    path = common.write_json(a.out, doc)
    print(f"wrote {path}")
    return 0


def print_solver(s: dict) -> None:
    print(f"\nsolver variants, {s['decisions']} recorded decisions, interleaved per decision:")
    print(f"{'variant':36s}{'p50 ms':>8s}{'p90 ms':>8s}{'p99 ms':>8s}{'total':>8s}{'median':>8s}{'same':>7s}{'same ms':>8s}")
    for name, v in s["variants"].items():
        print(f"{name:36s}{v['p50_ms']:8.2f}{v['p90_ms']:8.2f}{v['p99_ms']:8.2f}{v['total_vs_baseline']:8.2f}"
              f"{v['median_per_decision_ratio']:8.2f}{v['same_plans_as_baseline']:7d}{v['same_makespan_as_baseline']:8d}")
    print("total / median: time relative to the baseline (total time; median of per-decision ratios); "
          "same: plans equal to the baseline's; same ms: equal makespan")
    for name, t in s.get("allocation_ties", {}).items():
        print(f"{name}: {t['differ']} of {t['allocations']} allocations differ, "
              f"{t['differ_with_same_objective']} of them with the same (z, human time)")


def print_e2e(e: dict) -> None:
    print(f"\nend to end, 27 cells x {e['humans_per_cell']} humans, {e['repeats']} interleaved repeats (medians):")
    print(f"{'variant':32s}{'plan s':>8s}{'wall s':>8s}{'ep/s':>7s}{'solved':>8s}{'p50 ms':>8s}{'plan x':>8s}{'wall x':>8s}{'paired':>8s}")
    for name, v in e["variants"].items():
        print(f"{name:32s}{v['planning_s']:8.1f}{v['wall_excl_compile_s']:8.1f}{v['episodes_per_s_excl_compile']:7.1f}"
              f"{v['solved']:8d}{v['fresh_solve_ms_p50']:8.2f}{v['planning_vs_baseline']:8.2f}{v['wall_vs_baseline']:8.2f}"
              f"{v['planning_paired_ratio_median']:8.2f}")
    print("wall excludes compile; x: medians relative to the baseline's; paired: median over repeats of "
          "planning / the same repeat's baseline planning")


def print_profile(p: dict) -> None:
    for name in ("run", "planner"):
        q = p[name]
        print(f"\nprofile ({name}), {q['wall_s_profiled']:.1f} s profiled:")
        for b, v in q["buckets"].items():
            if v["cum_s"] > 0:
                print(f"  {b:38s}{v['cum_s']:8.2f} s {100 * v['fraction']:6.1f} %")
    u = p["planner_unprofiled"]
    print(f"\nunprofiled planner: {u['per_decision_ms']:.2f} ms/decision; CP-SAT solve {100 * u['cpsat_solve_fraction']:.0f} %, "
          f"CpModel() {100 * u['cpmodel_init_fraction']:.0f} %, other Python {100 * u['python_rest_fraction']:.0f} %")


if __name__ == "__main__":
    sys.exit(main())
