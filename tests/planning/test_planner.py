"""Tests of the CP-SAT robot planner (the paper's planner, §IV-B).

The allocation is checked against brute-force enumeration written here from
the spec, schedules are checked constraint by constraint, and the acting
rule, the no-good retry path, the time-limit path and the cache are
exercised on random but realistic decisions (chain-consistent spot states,
at most one spot under the human's hands, study action times).
"""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest

from hrcsim.planning import planner as P
from hrcsim.planning import proto
from hrcsim.model import scenario as scenario_mod
from hrcsim.model import task
from hrcsim.config import PlannerConfig, RobotConfig, ScenarioConfig, SolverConfig

SCALE = SolverConfig().cost_scale
PRED = task.predecessor()
SPEEDS = (0.7, 1.3)  # range of human speeds of the random decisions, m/s
STARTABLE_STATES = (task.INITIAL, task.ASSIGNED_HUMAN, task.ASSIGNED_ROBOT_CORRECT)
LATER_STATES = (task.INITIAL, task.ASSIGNED_HUMAN, task.ASSIGNED_ROBOT_CORRECT, task.ASSIGNED_ROBOT_WRONG)
LATER_WEIGHTS = (0.55, 0.2, 0.15, 0.1)


@pytest.fixture(scope="module")
def scen():
    return scenario_mod.build(ScenarioConfig(pattern="B"), RobotConfig())


def _split(rng, n_left):
    """Remaining spots per workspace summing to n_left, each at most five."""
    while True:
        r = rng.multinomial(n_left, [0.25] * task.N_WORKSPACES)
        if r.max() <= task.SPOTS_PER_WORKSPACE:
            return r


def random_decision(rng, scen, n_left=None, p_unavailable=0.08, p_misplaced=0.25, p_busy=0.5):
    """A chain-consistent decision with n_left unfinished spots (random when None)."""
    if n_left is None:
        n_left = int(rng.integers(0, task.N_SPOTS + 1))
    left = _split(rng, n_left)
    state = np.full(task.N_SPOTS, task.PLACED_CORRECT)
    frontier = []
    for w, r in enumerate(left):
        first = w * task.SPOTS_PER_WORKSPACE + task.SPOTS_PER_WORKSPACE - r
        for j in range(first, (w + 1) * task.SPOTS_PER_WORKSPACE):
            state[j] = rng.choice(LATER_STATES, p=LATER_WEIGHTS)
        if r:
            frontier.append(first)
            if rng.random() < p_misplaced:
                state[first] = task.MISPLACED
                # the human may have placed on top of the wrong block
                if r > 1 and rng.random() < p_misplaced:
                    state[first + 1] = rng.choice([task.MISPLACED, task.PLACED_CORRECT])
    busy = np.zeros(task.N_SPOTS, dtype=int)
    speed = float(rng.uniform(*SPEEDS))
    t_h = scen.human_spot_time(speed)
    t_r = scen.robot_spot_plan()
    remaining = 0.0
    if frontier and rng.random() < p_busy:
        f = int(rng.choice(frontier))
        busy[f] = task.BUSY_HUMAN
        remaining = float(rng.uniform(0.0, t_h[f]))
    c_f, c_v, c_e = P.costs(PlannerConfig(), t_h.max(), t_r.max())
    return P.Decision(
        state=state,
        busy=busy,
        human_remaining=remaining,
        t_h=t_h,
        t_r=t_r,
        robot_can=rng.random(task.N_SPOTS) > p_unavailable,
        human_can=rng.random(task.N_SPOTS) > p_unavailable,
        p_f=float(rng.random()),
        p_e=float(rng.random()),
        c_f=c_f,
        c_v=c_v,
        c_e=c_e,
    )


# --- an independent reading of the spec's sets -------------------------------------------


def spec_sets(d):
    """(state after rejects, I, corrections, U, human-busy) written from the paper's planner (§IV-B) and the brief."""
    st = np.where(d.state == task.ASSIGNED_ROBOT_WRONG, task.INITIAL, d.state)
    hb = d.busy == task.BUSY_HUMAN
    in_i = np.zeros(task.N_SPOTS, bool)
    for w in range(task.N_WORKSPACES):
        blocked = False
        for j in range(w * task.SPOTS_PER_WORKSPACE, (w + 1) * task.SPOTS_PER_WORKSPACE):
            if st[j] == task.PLACED_CORRECT or hb[j]:
                blocked = False
                continue
            blocked = blocked or not (d.robot_can[j] or d.human_can[j])
            in_i[j] = not blocked
    corr = (st == task.MISPLACED) & ~hb
    u = np.zeros(task.N_SPOTS, bool)
    for j in range(task.N_SPOTS):
        p = PRED[j]
        ready = p < 0 or (st[p] == task.PLACED_CORRECT and not hb[p])
        u[j] = in_i[j] and d.robot_can[j] and st[j] in STARTABLE_STATES and ready
    return st, in_i, corr, u, hb


def brute_force_allocation(d):
    """All allocations by enumeration: (best z, least human time at that z, z of each q)."""
    st, in_i, corr, u, _ = spec_sets(d)
    idx = np.flatnonzero(in_i)
    # action times in solver units first, then round(scale * cost)
    th = np.maximum(1, np.rint(d.t_h * SCALE))
    tr = np.maximum(1, np.rint(d.t_r * SCALE))
    ch = np.rint(th * d.p_f + SCALE * (d.c_f * (1 - d.p_f) + d.c_v * (st == task.ASSIGNED_ROBOT_CORRECT)))
    cr = np.rint(tr + SCALE * (d.p_e * d.c_e + d.c_v * (st == task.ASSIGNED_HUMAN)))
    corr_load = sum(tr[j] for j in np.flatnonzero(corr))
    best = None
    for bits in itertools.product((0, 1), repeat=len(idx)):
        q = dict(zip(idx, bits))
        if any(q[j] == 0 and not d.robot_can[j] for j in idx):
            continue
        if any(q[j] == 1 and not d.human_can[j] for j in idx):
            continue
        uu = [j for j in idx if u[j]]
        # The paper's planner (§IV-B): the robot keeps one startable subtask only while no wrong block awaits correction.
        if uu and not corr.any() and sum(q[j] for j in uu) > len(uu) - 1:
            continue
        z = max(sum(ch[j] * q[j] for j in idx), sum(cr[j] * (1 - q[j]) for j in idx) + corr_load)
        h = sum(th[j] * q[j] for j in idx)
        if best is None or (z, h) < best:
            best = (z, h)
    return best, (ch, cr, corr_load, th, idx, u)


def test_costs_formula():
    c_f, c_v, c_e = P.costs(PlannerConfig(cf_factor=1.5, ce_factor=2.0), 30.0, 75.0)
    assert c_f == c_v == pytest.approx(1.5 * 105.0)
    assert c_e == pytest.approx(2 * c_f)


@pytest.mark.parametrize("seed", range(40))
def test_allocation_matches_brute_force(scen, seed):
    rng = np.random.default_rng(seed)
    d = random_decision(rng, scen, n_left=int(rng.integers(3, 9)))
    q = P.allocate(d, SCALE)
    (z_best, h_best), (ch, cr, load, th, idx, u) = brute_force_allocation(d)
    assert q is not None
    _, in_i, _, _, _ = spec_sets(d)
    assert np.array_equal(q >= 0, in_i), "q must cover exactly the remaining subtasks"
    qi = q[idx]
    z = max(int((ch[idx] * qi).sum()), int((cr[idx] * (1 - qi)).sum()) + load)
    assert z == z_best
    assert int((th[idx] * qi).sum()) == h_best
    assert np.all(q[~d.robot_can & in_i] == P.Q_HUMAN)
    assert np.all(q[~d.human_can & in_i] == P.Q_ROBOT)
    if u.any() and not spec_sets(d)[2].any():
        assert (q[u] == P.Q_ROBOT).any()


@pytest.mark.parametrize("seed", range(40))
def test_class_allocation_finds_the_brute_force_optimum_with_earliest_spots_to_the_human(scen, seed):
    """solver.allocation=classes: the same (z, human time) as enumeration on every decision, and in
    each class of interchangeable subtasks the human's spots are its first ones."""
    rng = np.random.default_rng(1000 + seed)
    d = random_decision(rng, scen, n_left=int(rng.integers(3, 11)))
    (z_best, h_best), (ch, cr, load, th, idx, u) = brute_force_allocation(d)
    inst = P.prepare(d, SCALE)
    params = P.SolveParams(allocation="classes")
    for build in (P._allocate, proto.allocate):
        q, status = build(inst, SCALE, [], params)
        assert status == P.STATUS_OPTIMAL
        qi = q[idx]
        assert max(int((ch[idx] * qi).sum()), int((cr[idx] * (1 - qi)).sum()) + load) == z_best
        assert int((th[idx] * qi).sum()) == h_best
        pc, pr, _ = P.allocation_costs(inst, SCALE)
        for g in P.allocation_classes(inst, idx, pc, pr):
            v = q[g]
            assert np.array_equal(v, np.sort(v)[::-1]), (g, v)  # human (1) spots before robot (0) spots
        assert np.array_equal(q, P._allocate(inst, SCALE, [], params)[0])


def test_class_allocation_groups_only_spots_the_model_cannot_tell_apart(scen):
    d = random_decision(np.random.default_rng(5), scen, n_left=20, p_unavailable=0.0, p_misplaced=0.0,
                        p_busy=0.0)
    d = dataclasses.replace(d, human_can=np.arange(task.N_SPOTS) != 7)
    inst = P.prepare(d, SCALE)
    idx = np.flatnonzero(inst.in_i)
    ch, cr, _ = P.allocation_costs(inst, SCALE)
    groups = P.allocation_classes(inst, idx, ch, cr)
    assert sorted(i for g in groups for i in g) == list(idx)
    assert [7] in groups  # the one spot the human may not do stands alone
    for g in groups:
        for f in (ch, cr, inst.dh, inst.robot_can, inst.human_can, inst.startable):
            assert len(set(np.asarray(f)[g].tolist())) == 1
    assert len(groups) < len(idx)  # the study times repeat per workspace: classes do form
    assert P.class_bounds(inst, [7]) == (0, 0)
    assert np.array_equal(P.q_from_counts([[1, 2, 3], [9]], [2, 1])[[1, 2, 3, 9]], [1, 1, 0, 1])


@pytest.mark.parametrize("allocation", P.ALLOCATIONS)
def test_startable_ties_decide_who_gets_the_spots_the_robot_could_start_now(scen, allocation):
    """The last two spots of two chains, equal in every cost: the optimum gives the human two of the
    four, at most one of them startable (the robot keeps one), and only the rule says which. With
    ``robot`` the human gets the two later spots, with ``human`` one startable spot; z and the human
    time are the brute-force optimum either way."""
    d = random_decision(np.random.default_rng(3), scen, n_left=0)
    state = np.full(task.N_SPOTS, task.PLACED_CORRECT)
    state[[3, 4, 8, 9]] = task.INITIAL  # 3 and 8 are startable, 4 and 9 are not
    d = dataclasses.replace(d, state=state, busy=np.zeros(task.N_SPOTS, int), human_remaining=0.0,
                            t_h=np.full(task.N_SPOTS, 10.0), t_r=np.full(task.N_SPOTS, 10.0),
                            robot_can=np.ones(task.N_SPOTS, bool), human_can=np.ones(task.N_SPOTS, bool),
                            p_f=1.0, p_e=0.0)
    (z_best, h_best), (ch, cr, load, th, idx, u) = brute_force_allocation(d)
    assert list(idx) == [3, 4, 8, 9] and list(np.flatnonzero(u)) == [3, 8]
    for ties in P.STARTABLE_TIES:
        inst = P.prepare(dataclasses.replace(d, rules=P.Rules(startable_ties=ties)), SCALE)
        for build in (P._allocate, proto.allocate):
            q, _ = build(inst, SCALE, [], P.SolveParams(allocation=allocation))
            qi = q[idx]
            assert max(int((ch[idx] * qi).sum()), int((cr[idx] * (1 - qi)).sum()) + load) == z_best
            assert int((th[idx] * qi).sum()) == h_best and qi.sum() == 2
            human = set(np.flatnonzero(q == P.Q_HUMAN).tolist())
            if ties == "robot":
                assert human == {4, 9}, (build, human)
            if ties == "human":
                assert len(human & {3, 8}) == 1, (build, human)


def test_startable_ties_are_part_of_the_cache_key(scen):
    d = random_decision(np.random.default_rng(4), scen)
    keys = {P.cache_key(dataclasses.replace(d, rules=P.Rules(startable_ties=t)), SCALE) for t in P.STARTABLE_TIES}
    assert len(keys) == len(P.STARTABLE_TIES)
    with pytest.raises(ValueError, match="planner.startable_ties='first'.*solver"):
        P.rules_from_config(PlannerConfig(startable_ties="first"))


def test_an_unknown_allocation_model_is_refused():
    with pytest.raises(ValueError, match="solver.allocation='bits'.*items"):
        P.Planner(SolverConfig(allocation="bits"))


def test_no_good_cuts_exclude_allocations(scen):
    rng = np.random.default_rng(7)
    d = random_decision(rng, scen, n_left=3, p_unavailable=0.0, p_busy=0.0, p_misplaced=0.0)
    seen = []
    while (q := P.allocate(d, SCALE, forbidden=seen)) is not None:
        assert not any(np.array_equal(q, f) for f in seen)
        seen.append(q)
    # every allocation the constraints admit is enumerated exactly once
    _, in_i, _, u, _ = spec_sets(d)
    n_free = int(in_i.sum())
    n_u = int(u.sum())
    assert len(seen) == 2**n_free - (2 ** (n_free - n_u) if n_u else 0)


# --- schedules ---------------------------------------------------------------------------


def check_schedule(d, q, sch):
    st, in_i, corr, u, hb = spec_sets(d)
    dh = np.maximum(1, np.rint(d.t_h * SCALE)).astype(int)
    dr = np.maximum(1, np.rint(d.t_r * SCALE)).astype(int)
    busy_end = sch.busy_end
    if hb.any():
        assert busy_end == max(1, round(d.human_remaining * SCALE))
    human, robot = [], []
    for j in np.flatnonzero(in_i):
        dur = dh[j] if q[j] == P.Q_HUMAN else dr[j]
        assert sch.start[j] >= 0 and sch.end[j] == sch.start[j] + dur
        (human if q[j] == P.Q_HUMAN else robot).append((sch.start[j], sch.end[j]))
        p = PRED[j]
        if p >= 0 and in_i[p]:
            assert sch.start[j] >= sch.end[p], "chain precedence"
        if p >= 0 and hb[p]:
            assert sch.start[j] >= busy_end, "predecessor under the human's hands"
        if corr[j]:
            assert sch.start[j] >= sch.corr_end[j], "correction before the redo"
        needs_alloc = q[j] == P.Q_HUMAN and st[j] != task.ASSIGNED_HUMAN
        assert (sch.alloc_start[j] >= 0) == needs_alloc
        if needs_alloc:
            assert sch.alloc_start[j] <= sch.start[j]
            if p >= 0 and in_i[p]:
                assert sch.alloc_start[j] >= sch.end[p]
            if p >= 0 and hb[p] and st[p] != task.MISPLACED and not corr[j]:  # pre-assignment (the paper's planner, §IV-B)
                assert sch.alloc_start[j] == 0
            if corr[j]:
                assert sch.alloc_start[j] >= sch.corr_end[j]
    for j in range(task.N_SPOTS):
        if not in_i[j]:
            assert sch.start[j] == -1 and sch.alloc_start[j] == -1
        assert (sch.corr_start[j] >= 0) == corr[j]
    for j in np.flatnonzero(corr):
        assert sch.corr_end[j] == sch.corr_start[j] + dr[j]
        robot.append((sch.corr_start[j], sch.corr_end[j]))
    if busy_end:
        human.append((0, busy_end))
    for ivs in (human, robot):
        ivs.sort()
        for (s0, e0), (s1, _) in zip(ivs, ivs[1:]):
            assert e0 <= s1, "one subtask at a time per agent"
    ends = [e for _, e in human + robot] + [busy_end]
    assert sch.makespan == max(ends)
    startable_robot = [j for j in np.flatnonzero(u) if q[j] == P.Q_ROBOT] + list(np.flatnonzero(corr))
    at_zero = [s for s, _ in robot if s == 0]
    assert len(at_zero) == (1 if startable_robot else 0)
    # lower bounds: each agent's load
    assert sch.makespan >= sum(e - s for s, e in robot)
    assert sch.makespan >= sum(e - s for s, e in human)


@pytest.mark.parametrize("seed", range(60))
def test_schedule_respects_constraints(scen, seed):
    rng = np.random.default_rng(1000 + seed)
    d = random_decision(rng, scen)
    q = P.allocate(d, SCALE)
    sch = P.schedule(d, q, SCALE)
    assert sch is not None and sch.status == P.STATUS_OPTIMAL
    check_schedule(d, q, sch)


def test_schedule_makespan_small_brute_force(scen):
    """On tiny instances the makespan equals the best over all task orders."""
    rng = np.random.default_rng(5)
    checked = 0
    for _ in range(30):
        d = random_decision(rng, scen, n_left=int(rng.integers(2, 5)), p_misplaced=0.0, p_unavailable=0.0)
        q = P.allocate(d, SCALE)
        sch = P.schedule(d, q, SCALE)
        best = _serial_best(d, q, sch.busy_end)
        assert sch.makespan == best
        checked += 1
    assert checked == 30


def _serial_best(d, q, busy_end):
    """Best makespan over all priority orders, each agent starting its tasks as early as possible."""
    _, in_i, corr, u, hb = spec_sets(d)
    assert not corr.any()
    idx = list(np.flatnonzero(in_i))
    dh = np.maximum(1, np.rint(d.t_h * SCALE)).astype(int)
    dr = np.maximum(1, np.rint(d.t_r * SCALE)).astype(int)
    must_first = [j for j in idx if u[j] and q[j] == P.Q_ROBOT]
    best = math.inf
    for order in itertools.permutations(idx):
        end = {}
        free = {P.Q_HUMAN: busy_end, P.Q_ROBOT: 0}
        ok = True
        for j in order:
            p = PRED[j]
            ready = 0
            if p >= 0 and in_i[p]:
                if p not in end:
                    ok = False
                    break
                ready = end[p]
            elif p >= 0 and hb[p]:
                ready = busy_end
            s = max(ready, free[q[j]])
            end[j] = s + (dh[j] if q[j] == P.Q_HUMAN else dr[j])
            free[q[j]] = end[j]
        if not ok:
            continue
        robot_first = [j for j in order if q[j] == P.Q_ROBOT]
        if must_first and (not robot_first or robot_first[0] not in must_first
                           or end[robot_first[0]] - dr[robot_first[0]] != 0):
            continue
        best = min(best, max([busy_end] + list(end.values())))
    return best


# --- the acting rule ---------------------------------------------------------------------


def check_plan(d, plan):
    st, in_i, corr, u, hb = spec_sets(d)
    assert np.array_equal(plan.reject, d.state == task.ASSIGNED_ROBOT_WRONG)
    assert plan.status in (P.STATUS_OPTIMAL, P.STATUS_FEASIBLE, P.STATUS_FALLBACK, P.STATUS_IDLE)
    for j in np.flatnonzero(plan.assign):
        p = PRED[j]
        assert in_i[j] and d.human_can[j]
        assert st[j] in (task.INITIAL, task.ASSIGNED_ROBOT_CORRECT), "R2 only where not already the human's"
        # Feasible now, or (pre-assignment) its predecessor is in the human's hand.
        in_hand = p >= 0 and hb[p] and st[p] != task.MISPLACED
        assert p < 0 or in_hand or (st[p] == task.PLACED_CORRECT and not hb[p]), "R2 only on a spot feasible now"
    if plan.action == task.R_NONE:
        assert plan.spot == -1
        assert not corr.any() and not u.any(), "the robot waits only when it cannot start anything"
    else:
        j = plan.spot
        assert 0 <= j < task.N_SPOTS and not plan.assign[j]
        if plan.action == task.R_RETURN:
            assert corr[j]
        else:
            assert u[j], "the robot places only where it could start now"
            expect = task.R_DO_ASSIGNED if d.state[j] == task.ASSIGNED_ROBOT_CORRECT else task.R_DO
            assert plan.action == expect
    if plan.status in (P.STATUS_OPTIMAL, P.STATUS_FEASIBLE):
        assert plan.action != task.R_NONE and plan.makespan > 0
    else:
        assert math.isnan(plan.makespan)


@pytest.mark.parametrize("seed", range(80))
def test_acting_rule(scen, seed):
    rng = np.random.default_rng(2000 + seed)
    d = random_decision(rng, scen)
    plan = P.Planner(SolverConfig(cache=False)).plan(d)
    check_plan(d, plan)
    assert plan.status != P.STATUS_FALLBACK
    assert plan.retries == 0


def test_assigns_every_human_spot_feasible_now(scen):
    """Allocation subtasks go at the earliest time: every human spot feasible now is told now."""
    rng = np.random.default_rng(11)
    for _ in range(40):
        d = random_decision(rng, scen)
        inst = P.prepare(d, SCALE)
        q = P.allocate(d, SCALE)
        sch = P.schedule(d, q, SCALE)
        plan = P.plan_from_schedule(inst, sch, P.STATUS_OPTIMAL, 0, SCALE)
        want = P.feasible_now(inst) & (q == P.Q_HUMAN) & (inst.state != task.ASSIGNED_HUMAN)
        assert np.array_equal(plan.assign, want)


def test_idle_when_nothing_left(scen):
    d = random_decision(np.random.default_rng(0), scen, n_left=0)
    state = d.state.copy()
    state[task.N_SPOTS - 1] = task.ASSIGNED_ROBOT_WRONG
    busy = np.zeros(task.N_SPOTS, int)
    busy[task.N_SPOTS - 1] = task.BUSY_HUMAN  # the human is redoing it already
    d = dataclasses.replace(d, state=state, busy=busy, human_remaining=3.0)
    plan = P.Planner(SolverConfig()).plan(d)
    assert plan.status == P.STATUS_IDLE and plan.action == task.R_NONE and plan.spot == -1
    assert plan.reject[task.N_SPOTS - 1] and plan.reject.sum() == 1
    assert not plan.assign.any() and math.isnan(plan.makespan)


def test_correction_only_and_wrong_assignment(scen):
    d = random_decision(np.random.default_rng(0), scen, n_left=0)
    state = d.state.copy()
    state[4] = task.MISPLACED
    state[9] = task.ASSIGNED_ROBOT_WRONG
    robot_can = np.ones(task.N_SPOTS, bool)
    robot_can[9] = False  # the robot cannot do the rejected spot itself
    d = dataclasses.replace(
        d, state=state, p_f=0.0, p_e=0.0, robot_can=robot_can, human_can=np.ones(task.N_SPOTS, bool)
    )
    plan = P.Planner(SolverConfig()).plan(d)
    check_plan(d, plan)
    assert plan.reject[9] and plan.reject.sum() == 1
    assert plan.action == task.R_RETURN and plan.spot == 4
    assert plan.assign[9] and plan.assign.sum() == 1, "rejected, then handed to the human"


def test_spot_without_blocks_is_excluded_with_its_chain(scen):
    d = random_decision(
        np.random.default_rng(3), scen, n_left=task.N_SPOTS, p_busy=0.0, p_unavailable=0.0, p_misplaced=0.0
    )
    robot_can = d.robot_can.copy()
    human_can = d.human_can.copy()
    robot_can[6] = human_can[6] = False  # workspace 1, spot 1
    d = dataclasses.replace(d, robot_can=robot_can, human_can=human_can)
    plan = P.Planner(SolverConfig()).plan(d)
    assert plan.excluded == (6, 7, 8, 9)
    check_plan(d, plan)
    q = P.allocate(d, SCALE)
    assert np.all(q[6:10] == P.NOT_IN_I) and np.all(q[5] >= 0)


def test_robot_takes_back_a_spot_it_had_assigned(scen):
    """A robot-allocated ASSIGNED_HUMAN spot it can start now is an R1 (R_DO)."""
    d = random_decision(np.random.default_rng(0), scen, n_left=0)
    state = d.state.copy()
    state[4] = task.ASSIGNED_HUMAN
    human_can = np.ones(task.N_SPOTS, bool)
    human_can[4] = False  # the human ran out of that color: the robot must do it
    d = dataclasses.replace(d, state=state, human_can=human_can, robot_can=np.ones(task.N_SPOTS, bool))
    plan = P.Planner(SolverConfig()).plan(d)
    assert (plan.action, plan.spot) == (task.R_DO, 4)


def test_first_robot_action_tie_break(scen):
    """Equal makespans either way: the robot starts its shorter action first."""
    d = random_decision(np.random.default_rng(0), scen, n_left=0)
    last = [w * task.SPOTS_PER_WORKSPACE + task.SPOTS_PER_WORKSPACE - 1 for w in range(task.N_WORKSPACES)]
    slow = max(last, key=lambda j: d.t_r[j])
    fast = min(last, key=lambda j: d.t_r[j])
    assert d.t_r[slow] > d.t_r[fast]
    state = d.state.copy()
    state[[slow, fast]] = task.INITIAL
    human_can = np.ones(task.N_SPOTS, bool)
    human_can[[slow, fast]] = False  # both are the robot's; only their order is free
    d = dataclasses.replace(d, state=state, human_can=human_can, robot_can=np.ones(task.N_SPOTS, bool))
    plan = P.Planner(SolverConfig()).plan(d)
    assert (plan.action, plan.spot) == (task.R_DO, fast)
    assert plan.makespan == pytest.approx(d.t_r[slow] + d.t_r[fast])


@pytest.mark.parametrize("rule, second_assigned, expect", [
    ("shortest", False, "fast"), ("shortest", True, "fast"),
    ("human_assigned", False, "slow"), ("human_assigned", True, "second"),
    ("shortest_then_assigned", False, "fast"), ("shortest_then_assigned", True, "second"),
])
def test_first_action_rule_among_equal_makespans(scen, rule, second_assigned, expect):
    """planner.first_action: which of three robot-only last spots (the same makespan in any order) the
    robot starts. The slow one and (optionally) the second fast one were assigned to it by the human."""
    t_r = scen.robot_spot_plan()
    last = [w * task.SPOTS_PER_WORKSPACE + task.SPOTS_PER_WORKSPACE - 1 for w in range(task.N_WORKSPACES)]
    fast = sorted(j for j in last if t_r[j] == t_r[last].min())
    slow = [j for j in last if t_r[j] > t_r[last].min()]
    assert len(fast) >= 2 and slow, "pattern B has two near and one far last spot"
    spots = {"fast": fast[0], "second": fast[1], "slow": slow[0]}
    state = np.full(task.N_SPOTS, task.PLACED_CORRECT)
    state[list(spots.values())] = task.INITIAL
    state[spots["slow"]] = task.ASSIGNED_ROBOT_CORRECT
    if second_assigned:
        state[spots["second"]] = task.ASSIGNED_ROBOT_CORRECT
    human_can = np.ones(task.N_SPOTS, bool)
    human_can[list(spots.values())] = False  # all three are the robot's; only their order is free
    d = dataclasses.replace(_crafted(scen, state, first_action=rule), human_can=human_can)
    plan = _planner().plan(d)
    assert plan.spot == spots[expect]
    assert P.Planner(SolverConfig(cache=False, build="reference")).plan(d).spot == plan.spot  # both model builds
    assert plan.action == (task.R_DO_ASSIGNED if state[plan.spot] == task.ASSIGNED_ROBOT_CORRECT else task.R_DO)
    assert plan.makespan == pytest.approx(sum(t_r[list(spots.values())]))
    # The rule is part of both cache keys (the default leaves the keys as they were).
    default = dataclasses.replace(d, rules=P.Rules())
    q = P.allocate(d, SCALE)
    same_schedule_key = P.schedule_key(P.prepare(d, SCALE), q) == P.schedule_key(P.prepare(default, SCALE), q)
    assert same_schedule_key == (rule == "shortest")
    assert (P.cache_key(d, SCALE) == P.cache_key(default, SCALE)) == (rule == "shortest")


# --- no-good retries and the fallback ----------------------------------------------------


def _inject_schedule(monkeypatch, fn):
    """The planner's schedule solve on both build paths (solver.build) replaced by ``fn``."""
    monkeypatch.setattr(P, "_schedule", fn)
    monkeypatch.setattr(proto, "schedule", fn)


@pytest.mark.parametrize("allocation", P.ALLOCATIONS)
@pytest.mark.parametrize("build", P.BUILDS)
def test_no_good_retry_after_injected_infeasibility(scen, monkeypatch, build, allocation):
    """A retry names single spots: with solver.allocation=classes too it goes to the item model."""
    real = P._schedule
    seen = []

    def first_fails(inst, q, params):
        seen.append(np.array(q))
        return None if len(seen) == 1 else real(inst, q, params)

    _inject_schedule(monkeypatch, first_fails)
    d = random_decision(np.random.default_rng(21), scen, n_left=12)
    plan = P.Planner(SolverConfig(cache=False, build=build, allocation=allocation)).plan(d)
    assert plan.retries == 1 and len(seen) == 2
    assert not np.array_equal(seen[0], seen[1])
    assert plan.status in (P.STATUS_OPTIMAL, P.STATUS_FEASIBLE)
    check_plan(d, plan)


def test_fallback_when_every_schedule_fails(scen, monkeypatch):
    calls = []
    _inject_schedule(monkeypatch, lambda inst, q, params: calls.append(q) or None)
    cfg = SolverConfig(cache=False, max_retries=3)
    rng = np.random.default_rng(22)
    for _ in range(10):
        calls.clear()
        d = random_decision(rng, scen, n_left=int(rng.integers(4, 15)))
        plan = P.Planner(cfg).plan(d)
        check_plan(d, plan)
        assert plan.status == P.STATUS_FALLBACK
        assert plan.retries == cfg.max_retries and len(calls) == cfg.max_retries + 1
        assert not plan.assign.any()
        _, _, corr, u, _ = spec_sets(d)
        if corr.any():
            cands = np.flatnonzero(corr)
            assert plan.action == task.R_RETURN
        elif u.any():
            cands = np.flatnonzero(u)
        else:
            assert plan.action == task.R_NONE
            continue
        assert d.t_r[plan.spot] == d.t_r[cands].min(), "the greedy action is the shortest"


def test_fallback_when_allocations_run_out(scen, monkeypatch):
    """With a single admissible allocation and a failing schedule, the allocation itself runs out."""
    _inject_schedule(monkeypatch, lambda inst, q, params: None)
    d = random_decision(np.random.default_rng(0), scen, n_left=0)
    state = d.state.copy()
    state[4] = task.INITIAL
    ones = np.ones(task.N_SPOTS, bool)
    d = dataclasses.replace(d, state=state, robot_can=ones, human_can=ones)
    plan = P.Planner(SolverConfig(cache=False, max_retries=5)).plan(d)
    assert plan.status == P.STATUS_FALLBACK and plan.retries == 1
    assert (plan.action, plan.spot) == (task.R_DO, 4)


# --- time limits, determinism, cache -----------------------------------------------------


def test_short_time_limit_still_plans(scen):
    rng = np.random.default_rng(31)
    cfg = SolverConfig(cache=False, time_limit_s=0.05)
    for _ in range(10):
        d = random_decision(rng, scen, n_left=task.N_SPOTS)
        plan = P.Planner(cfg).plan(d)
        assert plan.status in (P.STATUS_OPTIMAL, P.STATUS_FEASIBLE)
        check_plan(d, plan)


def test_time_limit_without_solution_falls_back(scen):
    rng = np.random.default_rng(32)
    cfg = SolverConfig(cache=False, time_limit_s=1e-9)
    for _ in range(5):
        d = random_decision(rng, scen, n_left=task.N_SPOTS)
        plan = P.Planner(cfg).plan(d)
        check_plan(d, plan)


def _same_plan(a, b):
    for f in dataclasses.fields(P.Plan):
        if f.name == "solve_s":
            continue
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            assert np.array_equal(x, y), f.name
        elif isinstance(x, float) and math.isnan(x):
            assert math.isnan(y), f.name
        else:
            assert x == y, f.name


def test_deterministic_without_cache(scen):
    rng = np.random.default_rng(41)
    ds = [random_decision(rng, scen) for _ in range(20)]
    a = P.Planner(SolverConfig(cache=False)).plan_many(ds)
    b = P.Planner(SolverConfig(cache=False)).plan_many(ds)
    for x, y in zip(a, b):
        _same_plan(x, y)


def test_cache_hits(scen):
    rng = np.random.default_rng(42)
    d = random_decision(rng, scen, n_left=10)
    planner = P.Planner(SolverConfig(cache=True))
    first = planner.plan(d)
    solves = planner.solves
    assert planner.cache_hits == 0 and solves >= 2
    twin = dataclasses.replace(d, state=d.state.copy(), t_h=d.t_h.copy(), p_f=d.p_f + 1e-13)
    again = planner.plan(twin)
    assert planner.cache_hits == 1 and planner.solves == solves
    _same_plan(first, again)
    assert again.solve_s == 0.0 and first.solve_s > 0.0
    fresh = P.Planner(SolverConfig(cache=False)).plan(d)
    _same_plan(first, fresh)
    planner.plan(dataclasses.replace(d, p_f=(d.p_f + 0.5) % 1.0))
    assert planner.cache_hits == 1 and planner.solves > solves
    assert P.cache_key(d, SCALE) != P.cache_key(dataclasses.replace(d, t_h=d.t_h * 1.1), SCALE)


def test_planner_imports_no_jax():
    import subprocess
    import sys

    code = "import sys, hrcsim.planning.planner, hrcsim.planning.offline; print('jax' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_models_skip_the_pre_pep8_aliases_that_cpmodel_binds():
    """Pins the private OR-Tools method the planner's model class overrides (a speed-up, not behaviour)."""
    from ortools.sat.python import cp_model

    assert "AddNoOverlap" in vars(cp_model.CpModel())  # what OR-Tools 9.15 binds to each model
    m = P._Model()
    assert "AddNoOverlap" not in vars(m)
    x = m.new_bool_var("x")
    m.minimize(x)
    s = cp_model.CpSolver()
    assert s.solve(m) == cp_model.OPTIMAL and s.value(x) == 0


@pytest.mark.parametrize("build", P.BUILDS)
def test_a_plan_the_wall_clock_cut_short_is_flagged_and_never_cached(scen, monkeypatch, build):
    """A solve stopped by the wall-clock backstop (not the deterministic limit) depends on the machine's
    load: its plan says so and stays out of the plan cache and the schedule memo."""
    from ortools.sat.python import cp_model

    d = random_decision(np.random.default_rng(31), scen, n_left=12)
    pl = P.Planner(SolverConfig(build=build))
    real, real_search = cp_model.CpSolver.solve, proto._search

    def loaded(self, model, *a, **k):  # the search ran, then the wall clock stopped it before any proof
        res = real(self, model, *a, **k)
        return cp_model.FEASIBLE if res == cp_model.OPTIMAL else res

    def loaded_search(model, parameters):  # the same on the proto path
        r = real_search(model, parameters)
        if r.status == cp_model.OPTIMAL:
            r.status = cp_model.FEASIBLE
        return r

    monkeypatch.setattr(cp_model.CpSolver, "solve", loaded)
    monkeypatch.setattr(proto, "_search", loaded_search)
    plan = pl.plan(d)
    assert plan.wall_limited and plan.status == P.STATUS_FEASIBLE
    assert not pl.cache and not pl.schedules
    monkeypatch.setattr(cp_model.CpSolver, "solve", real)
    monkeypatch.setattr(proto, "_search", real_search)
    again = pl.plan(d)  # solved again, not taken from a cache
    assert not again.wall_limited and again.status == P.STATUS_OPTIMAL and pl.cache_hits == 0
    assert len(pl.cache) == 1 and pl.plan(d).solve_s == 0.0 and pl.cache_hits == 1


def test_a_solve_stopped_by_the_deterministic_limit_is_not_wall_limited(scen):
    """The deterministic limit repeats on any machine: its fallback plans are cached as before."""
    d = random_decision(np.random.default_rng(32), scen, n_left=12)
    pl = P.Planner(SolverConfig(deterministic_limit=1e-7))
    plan = pl.plan(d)
    assert plan.status == P.STATUS_FALLBACK and not plan.wall_limited and len(pl.cache) == 1


def test_every_solver_config_key_reaches_the_cpsat_parameters():
    cfg = SolverConfig(time_limit_s=1.5, deterministic_limit=0.7, seed=9, num_search_workers=3, presolve=True)
    params = P.Planner(cfg).params
    s = P._solver(params, 0).parameters
    assert s.max_time_in_seconds == 1.5 and s.max_deterministic_time == pytest.approx(0.7)
    assert s.random_seed == 9 and s.num_workers == 3 and s.cp_model_presolve is True
    assert s.linearization_level == 0
    for k, v in P.SEARCH_PARAMS.items():
        assert getattr(s, k) == v
    assert P._solver(P.Planner(SolverConfig()).params).parameters.cp_model_presolve is False


def test_schedule_memo_is_exact_and_shared_across_beliefs(scen):
    """Decisions that differ only in the beliefs share a schedule when their allocation is the same,
    and the memo's plans equal freshly solved ones."""
    rng = np.random.default_rng(11)
    ds = []
    for _ in range(30):
        d = random_decision(rng, scen)
        ds += [d, dataclasses.replace(d, p_f=min(1.0, d.p_f + 1e-3)), dataclasses.replace(d, p_e=d.p_e * 0.5)]
    memo = P.Planner(SolverConfig(cache=False))
    fresh = P.Planner(SolverConfig(cache=False, schedule_memo=False))
    for d in ds:
        a, b = memo.plan(d), fresh.plan(d)
        assert (a.action, a.spot, a.status, a.retries) == (b.action, b.spot, b.status, b.retries)
        assert np.array_equal(a.assign, b.assign) and np.array_equal(a.reject, b.reject)
        assert a.makespan == b.makespan or (math.isnan(a.makespan) and math.isnan(b.makespan))
    assert memo.schedule_hits > 0 and fresh.schedule_hits == 0
    assert memo.solves == fresh.solves - memo.schedule_hits


def test_schedule_key_ignores_beliefs_but_not_the_human_remaining(scen):
    d = random_decision(np.random.default_rng(3), scen, p_busy=1.0)
    inst = P.prepare(d, SCALE)
    q = P.allocate(d, SCALE)
    other = P.prepare(dataclasses.replace(d, p_f=0.01, p_e=0.99), SCALE)
    later = P.prepare(dataclasses.replace(d, human_remaining=d.human_remaining + 1.0), SCALE)
    assert P.schedule_key(inst, q) == P.schedule_key(other, q)
    assert P.schedule_key(inst, q) != P.schedule_key(later, q)


# ---------------------------------------------------------------------------
# The world rules of the paper's planner (§IV-B) as amended: keep-one only without a pending correction; pre-assignment.


def _crafted(scen, state=None, busy_spot=-1, remaining=0.0, **rules):
    """A decision where the human is cheap and the robot dear: the allocation gives the human
    everything it may."""
    st = np.full(task.N_SPOTS, task.INITIAL) if state is None else np.asarray(state)
    busy = np.zeros(task.N_SPOTS, dtype=int)
    if busy_spot >= 0:
        busy[busy_spot] = task.BUSY_HUMAN
    t_h, t_r = scen.human_spot_time(1.2), scen.robot_spot_plan()
    c_f, c_v, c_e = P.costs(PlannerConfig(), t_h.max(), t_r.max())
    return P.Decision(state=st, busy=busy, human_remaining=remaining, t_h=t_h, t_r=t_r,
                      robot_can=np.ones(task.N_SPOTS, bool), human_can=np.ones(task.N_SPOTS, bool),
                      p_f=1.0, p_e=1.0, c_f=c_f, c_v=c_v, c_e=c_e, rules=P.Rules(**rules))


def _planner():
    return P.Planner(SolverConfig(cache=False))


def test_robot_keeps_a_startable_subtask_when_no_correction_is_pending(scen):
    d = _crafted(scen)
    q = P.allocate(d, SCALE)
    heads = [0, 5, 10, 15]  # U: the first spot of every workspace
    assert (q[heads] == P.Q_ROBOT).sum() == 1, q
    assert (q[[i for i in range(task.N_SPOTS) if i not in heads]] == P.Q_HUMAN).all()
    plan = _planner().plan(d)
    assert plan.action == task.R_DO and plan.spot in heads and q[plan.spot] == P.Q_ROBOT


def test_a_pending_correction_lifts_the_keep_one_rule(scen):
    st = np.full(task.N_SPOTS, task.INITIAL)
    st[0] = task.MISPLACED  # a wrong block awaits its correction
    q = P.allocate(_crafted(scen, st), SCALE)
    assert (q[q >= 0] == P.Q_HUMAN).all(), "with a correction pending the robot need not keep a subtask"
    plan = _planner().plan(_crafted(scen, st))
    assert plan.action == task.R_RETURN and plan.spot == 0
    # The earlier rule, kept as an option: the robot keeps one startable subtask regardless.
    q_always = P.allocate(_crafted(scen, st, keep_startable="always"), SCALE)
    assert (q_always[[5, 10, 15]] == P.Q_ROBOT).sum() == 1


def test_the_2022_keep_one_set_leaves_out_the_spots_assigned_to_the_human(scen):
    st = np.full(task.N_SPOTS, task.INITIAL)
    st[[0, 5, 10]] = task.ASSIGNED_HUMAN  # three chain heads already assigned to the human
    st[15] = task.PLACED_CORRECT  # chain 3 begun: its next spot, 16, is startable
    startable = {0, 5, 10, 16}
    inc = P.prepare(_crafted(scen, st), SCALE)
    fb = P.prepare(_crafted(scen, st, keep_one_assigned="fallback"), SCALE)
    assert set(np.flatnonzero(inc.startable)) == set(np.flatnonzero(fb.startable)) == startable
    assert set(np.flatnonzero(inc.keep_one)) == startable
    assert set(np.flatnonzero(fb.keep_one)) == {16}
    q = P.allocate(_crafted(scen, st, keep_one_assigned="fallback"), SCALE)
    assert q[16] == P.Q_ROBOT and (q[[0, 5, 10]] == P.Q_HUMAN).all(), q
    # With every startable spot assigned to the human, the set falls back to all of them.
    st[15], st[16] = task.ASSIGNED_HUMAN, task.INITIAL
    fb_all = P.prepare(_crafted(scen, st, keep_one_assigned="fallback"), SCALE)
    assert set(np.flatnonzero(fb_all.keep_one)) == {0, 5, 10, 15}
    assert P.cache_key(_crafted(scen, st), SCALE) != P.cache_key(_crafted(scen, st, keep_one_assigned="fallback"),
                                                                 SCALE)


def test_the_2022_scheduler_lags_delay_the_human_and_a_newly_assigned_successor(scen):
    st = np.full(task.N_SPOTS, task.PLACED_CORRECT)
    st[[0, 1, 5]] = task.INITIAL  # chain 0's first two spots and chain 1's head remain
    q = np.full(task.N_SPOTS, P.NOT_IN_I)
    q[[0, 1]], q[5] = P.Q_HUMAN, P.Q_ROBOT
    short = np.full(task.N_SPOTS, 2.5)  # shorter than the 4 s assignment lead, and not a whole second

    def sched(**rules):
        d = dataclasses.replace(_crafted(scen, st, **rules), t_h=short, t_r=short)
        return P.schedule(d, q, SCALE)

    free, lagged = sched(), sched(schedule_lags="code2022")
    assert free.start[0] == 0 and free.start[1] == free.end[0] == round(2.5 * SCALE)
    assert lagged.start[0] == round(P.LAG2022_HUMAN_START_S * SCALE)
    assert lagged.start[1] == lagged.start[0] + round(2 * P.LAG2022_ASSIGN_S * SCALE) > lagged.end[0]
    assert lagged.start[5] == 0
    assert lagged.makespan > free.makespan
    d_free, d_lag = _crafted(scen, st), _crafted(scen, st, schedule_lags="code2022")
    assert P.cache_key(d_free, SCALE) != P.cache_key(d_lag, SCALE)
    q_ = np.asarray(q)
    assert P.schedule_key(P.prepare(d_free, SCALE), q_) != P.schedule_key(P.prepare(d_lag, SCALE), q_)


def test_the_robot_assigns_the_successor_of_a_spot_in_the_humans_hand(scen):
    # The human is placing spot 5 (block in hand); spot 6 is next in its chain.
    d = _crafted(scen, busy_spot=5, remaining=4.0)
    plan = _planner().plan(d)
    assert plan.assign[6], "pre-assignment: the next spot of the chain is told now"
    plan_off = _planner().plan(_crafted(scen, busy_spot=5, remaining=4.0, preassign=False))
    assert not plan_off.assign[6]
    assert plan.assign[[0, 10, 15]].sum() == plan_off.assign[[0, 10, 15]].sum()
    # A spot whose predecessor the human is emptying (removing a wrong block) is not pre-assigned.
    st = np.full(task.N_SPOTS, task.INITIAL)
    st[5] = task.MISPLACED
    assert not _planner().plan(_crafted(scen, st, busy_spot=5, remaining=4.0)).assign[6]


def test_rules_are_part_of_the_cache_key(scen):
    a = P.cache_key(_crafted(scen), SCALE)
    b = P.cache_key(_crafted(scen, keep_startable="always"), SCALE)
    c = P.cache_key(_crafted(scen, robot_switch="tr_pf"), SCALE)
    assert len({a, b, c}) == 3


def test_reference_robot_switch_term(scen):
    """robot_switch=tr_pf: a spot assigned to the human costs the robot t_r (1 + p_f), not t_r + c_v."""
    st = np.full(task.N_SPOTS, task.INITIAL)
    st[0] = task.ASSIGNED_HUMAN
    d = dataclasses.replace(_crafted(scen, st, robot_switch="tr_pf"), p_f=0.5, p_e=0.0)
    inst = P.prepare(d, SCALE)
    _, cr, _ = P.allocation_costs(inst, SCALE)
    assert cr[0] == round(inst.dr[0] * 1.5) and cr[1] == inst.dr[1]
    inst_cv = P.prepare(dataclasses.replace(d, rules=P.Rules()), SCALE)
    assert P.allocation_costs(inst_cv, SCALE)[1][0] == round(inst.dr[0] + SCALE * d.c_v)


def test_reference_fixed_allocation_ignores_the_error_belief(scen):
    """reference_fixed (the 2022 code's non-adaptive block): t_h for the human, t_r (1 + x_human) for
    the robot, no p_e c_e term and no human-side switching penalty; the paper's costs keep both."""
    st = np.full(task.N_SPOTS, task.INITIAL)
    st[0] = task.ASSIGNED_HUMAN
    st[1] = task.ASSIGNED_ROBOT_CORRECT
    d = dataclasses.replace(_crafted(scen, st, reference_fixed=True), p_f=1.0, p_e=0.35)
    inst = P.prepare(d, SCALE)
    ch, cr, _ = P.allocation_costs(inst, SCALE)
    assert (ch == inst.dh).all()
    assert cr[0] == 2 * inst.dr[0] and (cr[2:] == inst.dr[2:]).all()
    for p_e in (0.0, 0.35, 1.0):  # the same allocation whatever the error belief
        q = P.allocate(dataclasses.replace(d, p_e=p_e), SCALE)
        assert (q == P.allocate(d, SCALE)).all()
    spec = dataclasses.replace(d, rules=P.Rules())
    ch_s, cr_s, _ = P.allocation_costs(P.prepare(spec, SCALE), SCALE)
    assert ch_s[1] > ch[1] and (cr_s[2:] > cr[2:]).all()  # switching and error terms are the paper's
    assert P.cache_key(d, SCALE) != P.cache_key(spec, SCALE)


def test_the_two_non_adaptive_planners_differ_where_the_error_term_matters(scen):
    """fixed_allocation=reference_pe: the 2022 block with the planner's fixed p_e in its error term, so
    nonadaptive_e035 (p_e 0.35) gives the robot fewer spots than nonadaptive_e0 (p_e 0) on a decision where
    the allocation is a balance; under reference (the block's literal 0) they plan alike."""
    t_h, t_r = scen.human_spot_time(1.2), scen.robot_spot_plan()
    c_f, c_v, c_e = P.costs(PlannerConfig(), t_h.max(), t_r.max())
    base = P.Decision(state=np.full(task.N_SPOTS, task.INITIAL), busy=np.zeros(task.N_SPOTS, dtype=int),
                      human_remaining=0.0, t_h=t_h, t_r=t_r, robot_can=np.ones(task.N_SPOTS, bool),
                      human_can=np.ones(task.N_SPOTS, bool), p_f=1.0, p_e=0.0, c_f=c_f, c_v=c_v, c_e=c_e)

    def robot_spots(fixed: str, p_e: float) -> int:
        rules = P.Rules(reference_fixed=True, reference_error=fixed == "reference_pe")
        return int((P.allocate(dataclasses.replace(base, p_e=p_e, rules=rules), SCALE) == P.Q_ROBOT).sum())

    assert robot_spots("reference_pe", 0.0) > robot_spots("reference_pe", 0.35) >= 1  # it keeps one startable
    assert robot_spots("reference", 0.0) == robot_spots("reference", 0.35) == robot_spots("reference_pe", 0.0)
    d0 = dataclasses.replace(base, rules=P.Rules(reference_fixed=True, reference_error=True))
    assert P.cache_key(d0, SCALE) != P.cache_key(dataclasses.replace(d0, rules=P.Rules(reference_fixed=True)), SCALE)
