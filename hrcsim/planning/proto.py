"""The planner's two CP-SAT models written straight into a ``CpModelProto`` (the fast path).

``planner._allocate`` and ``planner._schedule`` build their models through
OR-Tools' Python modelling layer (``cp_model.CpModel``): a Python object per
variable and per expression, then a canonical linear form. That layer is
about a fifth of a decision's time. This module writes the same protos field
by field from the same ``Instance``: the same variables in the same order,
with the same names and domains, the same constraints in the same order with
the same canonical terms (sorted by variable, zero coefficients dropped,
constants moved into the domain) and the same objective. CP-SAT with one
worker and a deterministic limit returns the same answer for the same proto
and parameters, so a plan does not depend on the path that built it.
``tests/planning/test_proto.py`` compares the two protos text for text on
recorded and generated decisions, and whole runs' episode tables.

It also solves without ``CpSolver``: one ``SatParameters`` message per
setting (``CpSolver`` builds one per solve), a fresh ``SolveWrapper`` per
solve (as ``CpSolver.solve`` makes), and the solution read as one list
instead of one ``value()`` call per variable.

A rule change in ``_allocate`` / ``_schedule`` must be made here too; the
proto test names the first model that differs.
"""

from __future__ import annotations

from typing import Optional, Sequence

import numpy as np
from ortools.sat import sat_parameters_pb2
from ortools.sat.python import cp_model_helper as cmh

from hrcsim.model import task
from hrcsim.planning import planner as pm

INT_MAX = 2**63 - 1  # CP-SAT's unbounded side of a linear domain (int64)
INT_MIN = -(2**63)
_PRED = [int(p) for p in task.predecessor()]
_OPTIMAL = int(cmh.CpSolverStatus.OPTIMAL)
_FEASIBLE = int(cmh.CpSolverStatus.FEASIBLE)
_UNKNOWN = int(cmh.CpSolverStatus.UNKNOWN)
_STATUS_NAMES = {int(v): k for k, v in cmh.CpSolverStatus.__members__.items()}

_PARAMS: dict[tuple, sat_parameters_pb2.SatParameters] = {}


def sat_parameters(params: pm.SolveParams, linearization_level: Optional[int] = None):
    """The parameters ``planner._solver`` sets, as one message kept per setting (and per
    ``planner._solver``, which a test may replace)."""
    key = (params, linearization_level, pm._solver)
    p = _PARAMS.get(key)
    if p is None:
        p = _PARAMS[key] = pm._solver(params, linearization_level).parameters
    return p


def _search(proto: cmh.CpModelProto, parameters) -> cmh.CpSolverResponse:
    """The CP-SAT call (what ``CpSolver.solve`` runs: a fresh ``SolveWrapper`` per solve)."""
    w = cmh.SolveWrapper()
    w.set_parameters(parameters)
    return w.solve(proto)


def solve(proto: cmh.CpModelProto, params: pm.SolveParams, linearization_level: Optional[int] = None):
    """CP-SAT's response for ``proto`` and its status; counts wall-clock stops as ``planner._run`` does."""
    r = _search(proto, sat_parameters(params, linearization_level))
    status = int(r.status)
    if status in (_FEASIBLE, _UNKNOWN) and not (
        params.deterministic_limit > 0 and r.deterministic_time >= params.deterministic_limit
    ):
        pm.count_wall_stop()  # the rule of planner.stopped_by_wall
    return r, status


# Pieces that recur across models (a variable with its name and domain, an interval, a precedence)
# are made once and copied in with one ``extend`` per repeated field: each call into the proto
# bindings costs about as much as a small constraint's worth of Python. Bounded; cleared when full.
PIECES_MAX = 50_000  # about 0.3 kB a piece
_PIECES: dict[tuple, object] = {}


def _piece(key: tuple, make):
    x = _PIECES.get(key)
    if x is None:
        if len(_PIECES) >= PIECES_MAX:
            _PIECES.clear()
        x = _PIECES[key] = make()
    return x


def _new_var(name: str, lo: int, hi: int):
    v = cmh.IntegerVariableProto()
    v.name = name
    v.domain.extend((lo, hi))
    return v


def _var(kind: str, i, lo: int, hi: int):
    """The variable named kind + i with domain [lo, hi] (for domains that recur: booleans)."""
    return _piece(("v", kind, i, lo, hi), lambda: _new_var(f"{kind}{i}", lo, hi))


def _add_var(variables, name: str, lo: int, hi: int) -> None:
    """A variable written in place: its domain (a horizon, a cost bound) rarely repeats."""
    v = variables.add()
    v.name = name
    v.domain.extend((lo, hi))


def _new_linear(vars_: tuple, coeffs: tuple, lo: int, hi: int, enforce: Optional[int]):
    c = cmh.ConstraintProto()
    if enforce is not None:
        c.enforcement_literal.append(enforce)
    lin = c.linear
    lin.vars.extend(vars_)
    lin.coeffs.extend(coeffs)
    lin.domain.extend((lo, hi))
    return c


def _linear(terms: dict, lo: int, hi: int, enforce: Optional[int] = None):
    """lo <= sum(coeff * var) <= hi in cp_model's canonical form: terms sorted, zeros dropped."""
    ks = tuple(sorted(k for k, v in terms.items() if v))
    cs = tuple(terms[k] for k in ks)
    return _piece(("l", ks, cs, lo, hi, enforce), lambda: _new_linear(ks, cs, lo, hi, enforce))


def _precedence(a: int, b: int):
    """var a >= var b (a != b), as ``_linear({a: 1, b: -1}, 0, INT_MAX)`` gives it, without building the terms."""
    key = ("p", a, b)
    x = _PIECES.get(key)
    if x is None:
        x = _linear({a: 1, b: -1}, 0, INT_MAX)
        if len(_PIECES) < PIECES_MAX:
            _PIECES[key] = x
    return x


def _add_linear(cons, terms: dict, lo: int, hi: int) -> None:
    """As ``_linear``, written in place (for constraints whose numbers rarely repeat)."""
    lin = cons.add().linear
    ks = sorted(k for k, v in terms.items() if v)
    lin.vars.extend(ks)
    lin.coeffs.extend([terms[k] for k in ks])
    lin.domain.extend((lo, hi))


def _new_interval(name: str, start: int, size: int, end: int):
    c = cmh.ConstraintProto()
    c.name = name
    iv = c.interval
    iv.start.vars.append(start)
    iv.start.coeffs.append(1)
    iv.end.vars.append(end)
    iv.end.coeffs.append(1)
    iv.size.offset = size
    return c


def _interval(prefix: str, i: int, start: int, size: int, end: int):
    """The interval named prefix + i."""
    return _piece(("i", prefix, i, start, size, end), lambda: _new_interval(f"{prefix}{i}", start, size, end))


def _new_busy(busy_end: int):
    c = cmh.ConstraintProto()
    c.name = "busy"
    bi = c.interval
    bi.start.offset = 0  # present and empty, as cp_model writes a constant 0
    bi.end.offset = busy_end
    bi.size.offset = busy_end
    return c


def _new_expr(var: Optional[int], offset: int):
    x = cmh.LinearExpressionProto()
    if var is None:
        x.offset = offset  # 0: an empty expression, as cp_model writes a constant 0
    else:
        x.vars.append(var)
        x.coeffs.append(1)
    return x


def _expr(var: Optional[int], offset: int = 0):
    return _piece(("x", var, offset), lambda: _new_expr(var, offset))


def _objective(p, terms: dict) -> None:
    ob = p.objective
    ks = sorted(k for k, v in terms.items() if v)
    ob.vars.extend(ks)
    ob.coeffs.extend([terms[k] for k in ks])
    ob.scaling_factor = 1.0


def allocation_proto(inst: pm.Instance, scale: int, idx: list, clauses: list):
    """The proto of ``planner._allocate``'s model, and the variable index of each q."""
    ch, cr, load = pm.allocation_costs(inst, scale)
    ch, cr = ch.tolist(), cr.tolist()
    robot_can, human_can, startable = inst.robot_can.tolist(), inst.human_can.tolist(), inst.startable.tolist()
    dh = inst.dh.tolist()
    p = cmh.CpModelProto()
    cons = p.constraints
    qv = {i: k for k, i in enumerate(idx)}
    z = len(idx)
    ub = int(max(sum(ch[i] for i in idx), sum(cr[i] for i in idx) + load))
    p.variables.extend([_var("q", i, 0, 1) for i in idx])
    _add_var(p.variables, "z", 0, ub)
    fix = []
    for i in idx:
        if not robot_can[i]:
            fix.append(_linear({qv[i]: 1}, pm.Q_HUMAN, pm.Q_HUMAN))
        if not human_can[i]:
            fix.append(_linear({qv[i]: 1}, pm.Q_ROBOT, pm.Q_ROBOT))
    if fix:
        cons.extend(fix)
    t = {qv[i]: -ch[i] for i in idx}
    t[z] = 1
    _add_linear(cons, t, 0, INT_MAX)
    t = {qv[i]: cr[i] for i in idx}
    t[z] = 1
    _add_linear(cons, t, sum(cr[i] for i in idx) + load, INT_MAX)
    keep = [i for i in idx if inst.keep_one[i]]
    if keep and pm.keeps_startable(inst):
        cons.append(_linear({qv[i]: 1 for i in keep}, INT_MIN, len(keep) - 1))
    for f in clauses:
        cons.add().bool_or.literals.extend([qv[i] if f[i] == pm.Q_ROBOT else -qv[i] - 1 for i in idx])
    weight = sum(dh[i] for i in idx) + 1
    w, sgn = pm.allocation_tiebreak(inst.rules, len(idx))
    t = {qv[i]: dh[i] * w + (sgn if startable[i] else 0) for i in idx}
    t[z] = weight * w
    _objective(p, t)
    return p, qv


def allocation_classes_proto(inst: pm.Instance, scale: int, idx: list):
    """The proto of ``planner._allocate_classes``'s model, and its classes (variable k counts class k)."""
    ch, cr, load = pm.allocation_costs(inst, scale)
    groups = pm.allocation_classes(inst, idx, ch, cr)
    ch, cr, dh = ch.tolist(), cr.tolist(), inst.dh.tolist()
    p = cmh.CpModelProto()
    cons = p.constraints
    for g in groups:
        _add_var(p.variables, f"n{g[0]}", *pm.class_bounds(inst, g))
    z = len(groups)
    ub = int(max(sum(ch[i] for i in idx), sum(cr[i] for i in idx) + load))
    _add_var(p.variables, "z", 0, ub)
    t = {k: -ch[g[0]] for k, g in enumerate(groups)}
    t[z] = 1
    _add_linear(cons, t, 0, INT_MAX)
    t = {k: cr[g[0]] for k, g in enumerate(groups)}
    t[z] = 1
    _add_linear(cons, t, sum(cr[g[0]] * len(g) for g in groups) + load, INT_MAX)
    keep = [k for k, g in enumerate(groups) if inst.keep_one[g[0]]]
    if keep and pm.keeps_startable(inst):
        cons.append(_linear({k: 1 for k in keep}, INT_MIN, sum(len(groups[k]) for k in keep) - 1))
    weight = sum(dh[i] for i in idx) + 1
    w, sgn = pm.allocation_tiebreak(inst.rules, len(idx))
    t = {k: dh[g[0]] * w + (sgn if inst.startable[g[0]] else 0) for k, g in enumerate(groups)}
    t[z] = weight * w
    _objective(p, t)
    return p, groups


def allocate(
    inst: pm.Instance, scale: int, forbidden: Sequence[np.ndarray], params: pm.SolveParams
) -> tuple[Optional[np.ndarray], str]:
    """``planner._allocate`` on the proto path: (q, status) or (None, reason)."""
    idx = np.flatnonzero(inst.in_i).tolist()
    q_out = np.full(task.N_SPOTS, pm.NOT_IN_I, dtype=np.int64)
    clauses = []
    for f in forbidden:
        f = np.asarray(f)
        if np.array_equal(f < 0, ~inst.in_i):
            clauses.append(f.tolist())
    if not idx:
        if any(all(x == pm.NOT_IN_I for x in f) for f in clauses):
            return None, "infeasible"
        return q_out, pm.STATUS_OPTIMAL
    if params.allocation == "classes" and not clauses:
        proto, groups = allocation_classes_proto(inst, scale, idx)
        r, status = solve(proto, params)
        if status not in (_OPTIMAL, _FEASIBLE):
            return None, _STATUS_NAMES[status].lower()
        sol = r.solution
        q_out = pm.q_from_counts(groups, [sol[k] for k in range(len(groups))])
        return q_out, pm.STATUS_OPTIMAL if status == _OPTIMAL else pm.STATUS_FEASIBLE
    proto, qv = allocation_proto(inst, scale, idx, clauses)
    r, status = solve(proto, params)
    if status not in (_OPTIMAL, _FEASIBLE):
        return None, _STATUS_NAMES[status].lower()
    sol = r.solution
    q_out[idx] = [int(bool(sol[qv[i]])) for i in idx]
    return q_out, pm.STATUS_OPTIMAL if status == _OPTIMAL else pm.STATUS_FEASIBLE


def schedule_proto(inst: pm.Instance, q: np.ndarray):
    """The proto of ``planner._schedule``'s model and what reading its solution needs."""
    ql = np.asarray(q).tolist()
    in_i = inst.in_i.tolist()
    idx = [i for i in range(task.N_SPOTS) if in_i[i]]
    corr = np.flatnonzero(inst.corr).tolist()
    dh, dr = inst.dh.tolist(), inst.dr.tolist()
    human_busy, pred_taken, startable = inst.human_busy.tolist(), inst.pred_taken.tolist(), inst.startable.tolist()
    human = [i for i in idx if ql[i] == pm.Q_HUMAN]
    robot = [i for i in idx if ql[i] == pm.Q_ROBOT]
    dur = {i: dh[i] if ql[i] == pm.Q_HUMAN else dr[i] for i in idx}
    busy_end = int(inst.busy_end)
    horizon = pm.schedule_horizon(inst, sum(dur.values()) + sum(dr[i] for i in corr))
    human_lo = inst.human_start_min
    release = inst.rules.release_on_selection

    p = cmh.CpModelProto()
    cons, variables = p.constraints, p.variables
    s, e, iv, se, ee, ive = {}, {}, {}, {}, {}, {}
    cs = []  # constraints, in cp_model's order
    # Each task's start and end variables, then its interval: placements ("s3", "e3", "t3"), then
    # corrections ("se3", "ee3", "te3").
    for tag, spots, d, (st, en, ivs) in (("", idx, dur, (s, e, iv)), ("e", corr, dr, (se, ee, ive))):
        for i in spots:
            k = len(variables)
            st[i], en[i] = k, k + 1
            _add_var(variables, f"s{tag}{i}", human_lo if tag == "" and ql[i] == pm.Q_HUMAN else 0, horizon)
            _add_var(variables, f"e{tag}{i}", 0, horizon)
            ivs[i] = len(cs)
            cs.append(_interval("t" + tag, i, k, d[i], k + 1))
    k = len(variables)  # the next variable's index
    vs = []  # the variables after these, in cp_model's order

    def ready(i):
        """Lower bounds of spot i's placement: ("var", index) or a constant (planner._schedule's ready)."""
        pr = _PRED[i]
        bounds = []
        if pr >= 0 and in_i[pr]:
            bounds.append(("var", e[pr]))
        elif pr >= 0 and human_busy[pr] and not (release and pred_taken[i]):
            bounds.append(busy_end)
        if i in ee:
            bounds.append(("var", ee[i]))
        return bounds

    for i in idx:
        for b in ready(i):
            if isinstance(b, tuple):
                cs.append(_precedence(s[i], b[1]))
            else:
                cs.append(_linear({s[i]: 1}, b, INT_MAX))
    alloc = [i for i in human if inst.state[i] != task.ASSIGNED_HUMAN]
    for i, pr in pm.assign_leads(inst, alloc):
        cs.append(_linear({s[i]: 1, s[pr]: -1}, inst.assign_lead, INT_MAX))

    human_iv = [iv[i] for i in human]
    if busy_end > 0:
        human_iv.append(len(cs))
        cs.append(_piece(("busy", busy_end), lambda: _new_busy(busy_end)))
    cons.extend(cs)
    cons.add().no_overlap.intervals.extend(human_iv)
    cons.add().no_overlap.intervals.extend([iv[i] for i in robot] + [ive[i] for i in corr])

    v = [("place", i) for i in robot if startable[i]] + [("correct", i) for i in corr]
    first = {}
    if v:
        enf = []
        for kind, i in v:
            n = k + len(vs)
            vs.append(_var(f"b_{kind}", i, 0, 1))
            first[(kind, i)] = n
            enf.append(_linear({s[i] if kind == "place" else se[i]: 1}, 0, 0, enforce=n))
        cons.extend(enf)
        cons.add().exactly_one.literals.extend(list(first.values()))

    mk = k + len(vs)
    variables.extend(vs)
    _add_var(variables, "makespan", busy_end, horizon)
    lm = cons.add().lin_max
    tgt = lm.target
    tgt.vars.append(mk)
    tgt.coeffs.append(1)
    exprs = [_expr(None, busy_end)]
    exprs += [_expr(x) for x in e.values()]
    exprs += [_expr(x) for x in ee.values()]
    lm.exprs.extend(exprs)
    tie = pm.first_action_ties(inst, v)  # the reference build's tie-break (planner.first_action)
    t = {b: tie[k] for k, b in first.items()}
    t[mk] = max(tie.values(), default=0) + 1
    _objective(p, t)
    return p, dict(s=s, e=e, se=se, ee=ee, first=first, mk=mk, ready=ready, idx=idx, human=human)


def schedule(inst: pm.Instance, q: np.ndarray, params: pm.SolveParams) -> Optional[pm.Schedule]:
    """``planner._schedule`` on the proto path; None when no schedule was found."""
    q = np.asarray(q)
    proto, m = schedule_proto(inst, q)
    r, status = solve(proto, params, pm.SCHEDULE_LINEARIZATION_LEVEL)
    if status not in (_OPTIMAL, _FEASIBLE):
        return None
    sol = r.solution  # read by index: one call a value (iterating it costs several)

    def values(vars_: dict) -> np.ndarray:
        out = np.full(task.N_SPOTS, -1, dtype=np.int64)
        if vars_:
            out[list(vars_)] = [sol[k] for k in vars_.values()]
        return out

    sa = np.full(task.N_SPOTS, -1, dtype=np.int64)
    state = inst.state.tolist()
    in_i = inst.in_i.tolist()
    pred_taken = inst.pred_taken.tolist()
    for i in m["human"]:
        if state[i] == task.ASSIGNED_HUMAN:
            continue  # not an allocation subtask
        taken = pred_taken[i] and not in_i[_PRED[i]]
        bounds = m["ready"](i)
        if taken:
            bounds = bounds[1:]
        sa[i] = max([0] + [sol[b[1]] if isinstance(b, tuple) else b for b in bounds])
    chosen = [k for k, b in m["first"].items() if sol[b]]
    return pm.Schedule(
        status=pm.STATUS_OPTIMAL if status == _OPTIMAL else pm.STATUS_FEASIBLE,
        makespan=int(sol[m["mk"]]),
        q=q.copy(),
        start=values(m["s"]),
        end=values(m["e"]),
        alloc_start=sa,
        corr_start=values(m["se"]),
        corr_end=values(m["ee"]),
        busy_end=inst.busy_end,
        first_robot=chosen[0] if chosen else (),
    )


pm.MODEL_BUILDS["proto"] = lambda: (allocate, schedule)
