"""Ways to make one CP-SAT solve cheaper, on the planner's own models: time ratio and whether results change.

    python -m benchmarks solve_candidates [--decisions benchmarks/data/decisions.npz] [--limit 200]
                                          [--ks 1,2,4,8] [--repeats 3] [--set KEY=VALUE ...]
                                          [--out benchmarks/results/solve_candidates.json]

The models are the ones the planner builds (``solver.build=proto``) for ``--limit``
recorded decisions (seeded draw), caught at the CP-SAT call with their parameters.
Each is then solved again, as caught and under each candidate, ``--repeats`` times
(the fastest counts: this measures the search, not the machine's load), one model
after the other so that a loaded machine slows all alike:

* ``merge k``: k consecutive models of one kind (allocation, schedule) as one
  CP-SAT model (disjoint variables, the objectives summed: each part stays
  optimal), against the k solved alone. Changed: the merged model not proven
  optimal, or its objective not the sum of the parts'.
* ``hint own``: each model hinted with its own optimal solution (an upper bound
  on what any hint can save, e.g. the previous decision's plan).
* ``hint all robot`` / ``hint all human``: the allocation hinted with every
  subtask to one agent (a hint computed from the decision alone). Changed: the
  solution differs from the unhinted one (another optimum: the plan would change).

Nothing under hrcsim/ changes: the CP-SAT call is wrapped in this process only.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

from benchmarks import common

DEFAULT_DECISIONS = Path(__file__).resolve().parent / "data" / "decisions.npz"
SCHEMA = "hrcsim-bench-solve-candidates/1"
OPTIMAL = 4  # CpSolverStatus.OPTIMAL


def catch_models(ds, solver_cfg) -> list[dict]:
    """The CP-SAT models (copies) and parameters of planning ``ds`` once each, with their results."""
    from ortools.sat.python import cp_model_helper as cmh

    from hrcsim.planning import planner as pm
    from hrcsim.planning import proto

    caught = []
    real = proto._search

    def search(model, parameters):
        r = real(model, parameters)
        m, p = cmh.CpModelProto(), cmh.SatParameters()
        m.copy_from(model)
        p.copy_from(parameters)
        names = {v.name for v in model.variables}
        kind = "allocation" if "z" in names else "schedule" if "makespan" in names else "other"
        caught.append({"model": m, "params": p, "kind": kind, "objective": r.objective_value,
                       "status": int(r.status), "solution": list(r.solution)})
        return r

    proto._search = search
    try:
        pl = pm.Planner(replace(solver_cfg, cache=False, build="proto"))
        for d in ds:
            pl.plan(d)
    finally:
        proto._search = real
    return caught


def fastest(model, params, repeats: int):
    """The fastest of ``repeats`` solves (s) and the last response."""
    from ortools.sat.python import cp_model_helper as cmh

    best, r = float("inf"), None
    for _ in range(repeats):
        w = cmh.SolveWrapper()
        w.set_parameters(params)
        t = time.perf_counter()
        r = w.solve(model)
        best = min(best, time.perf_counter() - t)
    return best, r


def _lit(x: int, v0: int) -> int:
    return x + v0 if x >= 0 else x - v0


def _shift(rep, f) -> None:
    vals = [f(x) for x in rep]
    rep.clear()
    rep.extend(vals)


def merge(models):
    """One CP-SAT model of disjoint copies of ``models`` with the summed objective."""
    from ortools.sat.python import cp_model_helper as cmh

    out = cmh.CpModelProto()
    v0 = c0 = 0
    ov, oc, off = [], [], 0.0
    for m in models:
        for v in m.variables:
            out.variables.add().copy_from(v)
        for c in m.constraints:
            n = out.constraints.add()
            n.copy_from(c)
            _shift(n.enforcement_literal, lambda x: _lit(x, v0))
            if n.has_linear():
                _shift(n.linear.vars, lambda x: x + v0)
            elif n.has_interval():
                for e in (n.interval.start, n.interval.end, n.interval.size):
                    _shift(e.vars, lambda x: x + v0)
            elif n.has_no_overlap():
                _shift(n.no_overlap.intervals, lambda x: x + c0)
            elif n.has_exactly_one():
                _shift(n.exactly_one.literals, lambda x: _lit(x, v0))
            elif n.has_bool_or():
                _shift(n.bool_or.literals, lambda x: _lit(x, v0))
            elif n.has_lin_max():
                _shift(n.lin_max.target.vars, lambda x: x + v0)
                for e in n.lin_max.exprs:
                    _shift(e.vars, lambda x: x + v0)
            else:
                raise ValueError(f"merge: a constraint type the planner does not write: {c}")
        ov += [x + v0 for x in m.objective.vars]
        oc += list(m.objective.coeffs)
        off += m.objective.offset
        v0 += len(m.variables)
        c0 += len(m.constraints)
    out.objective.vars.extend(ov)
    out.objective.coeffs.extend(oc)
    out.objective.offset = off
    out.objective.scaling_factor = 1.0
    return out


def hinted(model, variables, values):
    from ortools.sat.python import cp_model_helper as cmh

    h = cmh.CpModelProto()
    h.copy_from(model)
    h.solution_hint.vars.extend(variables)
    h.solution_hint.values.extend(values)
    return h


def _row(name, kind, base, cand, changed, n) -> dict:
    return {"candidate": name, "kind": kind, "models": n, "base_ms_per_model": 1e3 * base / n,
            "candidate_ms_per_model": 1e3 * cand / n, "ratio": cand / base, "changed": changed}


def measure(caught, ks, repeats: int) -> list[dict]:
    rows = []
    by_kind = {k: [c for c in caught if c["kind"] == k] for k in ("allocation", "schedule")}
    for kind, group in by_kind.items():
        base = [fastest(c["model"], c["params"], repeats)[0] for c in group]
        for k in ks:
            t_base = t_cand = 0.0
            changed = n = 0
            for j in range(0, len(group) - k + 1, k):
                parts = group[j:j + k]
                t, r = fastest(merge([c["model"] for c in parts]), parts[0]["params"], repeats)
                t_cand += t
                t_base += sum(base[j:j + k])
                n += k
                changed += int(r.status) != OPTIMAL or abs(r.objective_value - sum(c["objective"] for c in parts)) > 1e-6
            rows.append(_row(f"merge {k}", kind, t_base, t_cand, changed, n))
        hints = [("hint own", lambda c: (list(range(len(c["model"].variables))), c["solution"]))]
        if kind == "allocation":
            for name, val in (("hint all robot", 1), ("hint all human", 0)):
                def h(c, val=val):
                    qs = [i for i, v in enumerate(c["model"].variables) if v.name.startswith("q")]
                    return qs, [val] * len(qs)
                hints.append((name, h))
        for name, h in hints:
            t_cand, changed = 0.0, 0
            for c in group:
                t, r = fastest(hinted(c["model"], *h(c)), c["params"], repeats)
                t_cand += t
                changed += list(r.solution) != c["solution"]
            rows.append(_row(name, kind, sum(base), t_cand, changed, len(group)))
    return rows


def report(doc: dict) -> str:
    lines = [f"{doc['models']} models of {doc['decisions']} decisions; fastest of {doc['repeats']} solves each",
             f"{'candidate':16s} {'kind':10s} {'models':>6s} {'base ms':>8s} {'cand ms':>8s} {'ratio':>6s} changed"]
    for r in doc["rows"]:
        lines.append(f"{r['candidate']:16s} {r['kind']:10s} {r['models']:6d} {r['base_ms_per_model']:8.3f} "
                     f"{r['candidate_ms_per_model']:8.3f} {r['ratio']:6.2f} {r['changed']}")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks solve_candidates", description=__doc__.split("\n\n")[0])
    ap.add_argument("--decisions", type=Path, default=DEFAULT_DECISIONS)
    ap.add_argument("--limit", type=int, default=200, help="recorded decisions (random, seeded)")
    ap.add_argument("--ks", default="1,2,4,8", help="models per merged model")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="Hydra override")
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args(argv)
    cfg = common.compose_or_exit(*common.cell_overrides("study", common.MID_CELL), "dynamics=event",
                                 "scenario=sim2022", *a.set)
    df = common.load_decisions(a.decisions)
    from hrcsim.planning.planner import rules_from_config

    # the recorded states, planned under the composed world's rules (sim2022 unless --set scenario=...)
    rules = rules_from_config(cfg.planner, cfg.scenario.release_on_selection)
    ds = [replace(df.decisions[i], rules=rules) for i in common.pick(len(df.decisions), a.limit, seed=2)]
    caught = catch_models(ds, cfg.solver)
    doc = {"schema": SCHEMA, "created": common.now(), "argv": sys.argv[1:] if argv is None else list(argv),
           "machine": common.machine(), "git": common.git_state(), "overrides": a.set,
           "rules": asdict(rules), "decisions": len(ds), "models": len(caught), "repeats": a.repeats,
           "rows": measure(caught, [int(k) for k in a.ks.split(",")], a.repeats)}
    out = common.write_json(a.out or common.RESULTS / "solve_candidates.json", doc)
    print(report(doc))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
