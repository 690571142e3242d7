"""An executable twin of the episode engine: one episode, plain Python, event dynamics.

This is a slow, readable reference of the episode rules of the paper's §III-IV (the
kitting room) and of the 2022 simulator (``scenario=sim2022``),
with the decisions ``docs/model.md`` takes where the paper and the 2022 code are silent. It is
written from those two documents, not from the jitted engine
(``hrcsim/run/engine.py``): plain floats and lists, no jit, no vmap, no masks.
Fed the engine's random draws and the same plans, it must write the same
action log as the engine (``tests/run/test_engine_twin.py``).

What it takes from the package, as *data* (never as rules):

* the per-spot arrays of ``hrcsim.model.scenario.build`` (colors, trip
  lengths, robot times, the 2022 world's table-zone time);
* the room's servo constants and the closed-form travel transients of
  ``hrcsim.dynamics.kinematics`` (room kinematics of the event backend);
* the planner (``hrcsim.planning``): the twin builds a ``planner.Decision``
  from its own state and beliefs and asks a plan function for the plan;
* the integer codes of ``hrcsim.model.task``.

The only JAX in this file is ``EngineDraws``, a small adapter that walks the
engine's PRNG key stream and hands back plain float uniforms, named by what
they decide. Which uniform decides what is the engine's layout (it has to be,
for the draws to be the same); what is done with each is written here.

Where the engine disagrees with the written rule, the twin implements the written rule
and follows the engine only behind a named flag of ``EngineQuirks`` (every
flag is on by default so that the test can run; each says where the
disagreement is). Turning a flag off gives the written rule's behaviour.

The rules of the episode loop (the paper's algorithm, §III-D and docs/model.md), in one place:

1. One clock. A robot that needs a decision gets it first, at that instant
   (planning takes no simulated time): its plan rejects every wrong
   assignment to it (R6, 0 s), issues the assignments (R2, 0 s) and starts
   at most one physical action (R1, R3, R4). A robot with nothing to do is
   idle; it decides again when the human starts or ends an action.
2. Then an idle human decides (the paper's synthetic human, §VI, or §11.3 in the 2022 world). A
   decision to act wakes a waiting or idle robot. If nothing is feasible the
   human waits; it decides again after the robot's next plan.
3. Otherwise the earliest action end happens. On a tie the human's action
   ends first, except (room kinematics) a human waiting for the red light
   whose light goes off exactly as the robot's action ends: it gives way (the
   robot's next action, driving off through the zone, starts first).
4. A human action touching the shared area (H1, H4, H3) ends at the shared
   area; if the red light is on then, the human waits until it goes off and
   tries again. In the 2022 world the "red light" is the table exclusion: the
   busy robot near its own table at the start and at the end of each trip.
5. The episode ends ``done`` when all 20 spots hold their correct block,
   ``timeout`` past the time cap, ``stuck`` when nothing can happen (or after
   ``episode.max_events`` events); the status is judged after each event.
"""

from __future__ import annotations

import collections
import dataclasses
import math
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np
from scipy import stats

from hrcsim.model import scenario as scenario_mod
from hrcsim.model import task
from hrcsim.planning import planner as planner_mod

N = task.N_SPOTS
INF = math.inf

# Integer codes (hrcsim.model.task): states, actions, follow / error classes.
INITIAL, ASSIGNED_HUMAN = task.INITIAL, task.ASSIGNED_HUMAN
TO_ROBOT_OK, TO_ROBOT_WRONG = task.ASSIGNED_ROBOT_CORRECT, task.ASSIGNED_ROBOT_WRONG
MISPLACED, CORRECT = task.MISPLACED, task.PLACED_CORRECT
H_NONE, H1, H2, H3, H4, H6 = task.H_NONE, task.H_DO, task.H_ASSIGN, task.H_RETURN, task.H_DO_ASSIGNED, task.H_REJECT
R_NONE, R1, R3, R4 = task.R_NONE, task.R_DO, task.R_RETURN, task.R_DO_ASSIGNED
R2_CODE, R6_CODE = 2, 6  # zero-time robot actions in the log
F1, F2, F3 = task.F_ASSIGN, task.F_FOLLOW, task.F_OTHER
HUMAN, ROBOT = 0, 1
STATUS = ("running", "done", "timeout", "stuck")

# Robot phases.
WAIT_FIRST, NEEDS_PLAN, BUSY, IDLE = "wait_first", "needs_plan", "busy", "idle"


def pred(i: int) -> int:
    """Chain predecessor of spot i (the kitting room, paper §IV-A: four chains of five), -1 for the first spot."""
    return i - 1 if i % 5 else -1


# ---------------------------------------------------------------------------
# Where the engine and the written rules disagree (see the report of the twin's author)


@dataclass(frozen=True)
class EngineQuirks:
    """Switches that make the twin follow the engine where it departs from the written rules.

    Each is True (follow the engine) by default; False gives the written rule.
    """

    # The 2022 human (human.py:162-345) step 4: the double error carries the wrong block from the robot's tray into the
    # workspace, i.e. the color the human named in its wrong H2. The engine (decide_sim2022) draws a
    # fresh color: uniform over the three other colors, over all four on a cascade spot, in stock.
    double_error_fresh_color: bool = True
    # The 2022 task set (main.py:16-29), human.py:112-113: in the 2022 world an H2 puts a block from the shared table onto the robot's
    # tray (stock - 1); R4 places that block, R6 puts it back on the table, the take-back carries it.
    # The engine moves no block at H2: R4 and the take-back take a block from the table, R6 returns none.
    sim2022_h2_leaves_block_on_table: bool = True
    # The 2022 geometry (visualhci.py:247-319, main.py:44-45; table exclusion, "and first walk", the human held at the start): the human's first
    # decision waits until the robot's first trip has left the table zone. The engine lets the human
    # decide at t = 0, right after the robot's first plan.
    sim2022_human_not_held_at_start: bool = True


# Not a switch (the twin cannot mimic it): with ``dynamics.duration_noise`` > 0 the engine's end of a
# placement's red light and the end of the placement, both t + d by the rule, come out of float32
# arithmetic one ulp apart (42 of 635 placements of a test batch), so the room-kinematics tie rule (a
# waiting human gives way as the light goes off at the robot's action end) is lost in those episodes.
# The twin's test leaves duration noise out.


# ---------------------------------------------------------------------------
# The random draws: the only JAX of the twin


class EngineDraws:
    """The engine's per-episode PRNG stream, as plain floats.

    The stream of episode ``index`` starts at ``fold_in(PRNGKey(seed), index)``
    (common random numbers, docs/model.md). Every human decision splits the key
    in three (next key, the choice's key, the duration's key) and the choice's
    key into one key per named uniform; every robot plan splits it in two (next
    key, the duration's key). Durations use their key only with duration noise.
    """

    PAPER_NAMES = ("follow", "reject", "self_correct", "assign", "pick", "error", "wrong_color")
    SIM2022_NAMES = ("follow", "error", "assign", "pick", "wrong_color")
    _fns: dict = {}

    def __init__(self, seed: int, index: int, policy: str):
        import jax

        self.names = self.SIM2022_NAMES if policy == "sim2022" else self.PAPER_NAMES
        human, robot = self._compiled(len(self.names))
        self._human, self._robot = human, robot
        self.key = jax.random.fold_in(jax.random.PRNGKey(int(seed)), np.uint32(index))

    @classmethod
    def _compiled(cls, n: int):
        if n not in cls._fns:
            import jax
            import jax.numpy as jnp

            def human(key):
                key, k_choice, k_dur = jax.random.split(key, 3)
                ks = jax.random.split(k_choice, n)
                u = jnp.stack([jax.random.uniform(k) for k in ks])
                return key, u, jax.random.normal(k_dur)

            def robot(key):
                key, k_dur = jax.random.split(key)
                return key, jax.random.normal(k_dur)

            cls._fns[n] = (jax.jit(human), jax.jit(robot))
        return cls._fns[n]

    def human_decision(self) -> tuple[dict, float]:
        """The uniforms of one human decision by name, and the standard normal of its duration."""
        self.key, u, z = self._human(self.key)
        return dict(zip(self.names, np.asarray(u).tolist())), float(z)

    def robot_plan(self) -> float:
        """The standard normal of the duration of the action a plan starts."""
        self.key, z = self._robot(self.key)
        return float(z)


def weighted_pick(u: float, candidates: list[int], weight: Callable[[int], float]) -> int:
    """The candidate (in spot order) drawn by uniform ``u`` with probability proportional to its weight.

    ``u`` scales the total weight in float32, as the engine's draw does; -1 if there is none.
    """
    if not candidates:
        return -1
    w = [float(weight(i)) for i in candidates]
    x = float(np.float32(u) * np.float32(sum(w)))
    acc = 0.0
    for i, wi in zip(candidates, w):
        acc += wi
        if x < acc:
            return i
    return candidates[-1]


# ---------------------------------------------------------------------------
# The world: everything constant in a run


@dataclass
class World:
    name: str  # kitting | sim2022
    colors: list  # (20,) correct color of each spot
    human_trip: np.ndarray  # (20, 4) human round trip (m) to place color c at spot s
    d_handle: float
    human_far: list  # (20,) the spot's block is on the human's far side
    human_factor: Optional[np.ndarray]  # sim2022 as_run: executed / planned human time
    robot_place_s: np.ndarray  # (20,) simulated robot time of placing at the spot
    robot_return_s: np.ndarray  # (20,) simulated robot time of returning the spot's wrong block
    table_zone_s: Optional[np.ndarray]  # sim2022: seconds the robot is near its table per leg
    human_stock: int
    robot_stock: int
    shared_stock: bool
    release_on_selection: bool
    # human model
    policy: str
    p_reject: float
    p_self_correct: float
    close_weight: float
    far_weight: float
    assign_poly: tuple
    cascade: bool
    take_back: bool
    assign_time: float
    reject_time: float
    # robot and motion
    waits_first: bool
    sa_dwell: float
    kinematics: str  # room | nominal
    zone_leave: float
    zone_approach: float
    human_tau: float
    human_cap: float
    noise: float
    # estimator
    est: "EstimatorSpec"
    # episode
    timeout: float
    max_events: int
    log_capacity: int
    # planner inputs that do not change in a run
    t_h: np.ndarray
    t_r: np.ndarray
    c_f: float
    c_v: float
    c_e: float
    rules: planner_mod.Rules  # an adaptive robot's planner rules
    rules_fixed: planner_mod.Rules  # a non-adaptive robot's (``planner.fixed_allocation``)
    seed: int


def build_world(cfg) -> World:
    """The world of a composed run config (``tests/conftest.compose_cfg``); event dynamics only."""
    from hrcsim.dynamics import kinematics
    from hrcsim.dynamics import room as room_lib

    if cfg.dynamics.name != "event":
        raise ValueError("the twin implements dynamics=event only")
    if float(getattr(cfg.robot, "plan_time_s", 0.0)) != 0.0:
        raise ValueError("the twin implements robot.plan_time_s = 0 only")
    sc = scenario_mod.build(cfg.scenario, cfg.robot, float(cfg.planner.assumed_human_speed))
    sim2022 = sc.world == "sim2022"
    kin = "nominal" if sim2022 else str(cfg.dynamics.kinematics)  # The 2022 world has no servo transients
    zone_leave = zone_approach = tau_h = cap_h = 0.0
    if kin == "room":
        room = room_lib.load()
        tau_h, cap_h = float(room.tau[room_lib.HUMAN]), float(room.ctrl_max[room_lib.HUMAN])
        tau_r = float(room.tau[room_lib.ROBOT])
        v_r = min(float(cfg.dynamics.robot_speed_mps), float(room.ctrl_max[room_lib.ROBOT]))
        zone = float(cfg.dynamics.red_light_zone_m)
        zone_leave = kinematics.zone_leave_s(zone, v_r, tau_r)
        zone_approach = kinematics.zone_approach_s(zone, v_r, tau_r)
    t_h = sc.human_spot_time(float(cfg.planner.assumed_human_speed)).astype(float)
    t_r = sc.robot_spot_plan().astype(float)
    c_f, c_v, c_e = planner_mod.costs(cfg.planner, float(t_h.max()), float(t_r.max()))
    h = cfg.human
    rules = planner_mod.rules_from_config(cfg.planner, bool(sc.release_on_selection))
    rules_fixed = rules
    fixed = str(cfg.planner.fixed_allocation)
    if fixed in ("reference", "reference_pe"):
        # The 2022 code's non-adaptive allocation (the 2022 robot, robot.py:441-569: the paper's variants p_f = 1, fixed p_e), its
        # error term a literal 0 or (reference_pe) the planner's fixed p_e.
        rules_fixed = dataclasses.replace(rules, reference_fixed=True, reference_error=fixed == "reference_pe")
    return World(
        name=sc.world,
        colors=[int(c) for c in sc.colors],
        human_trip=np.asarray(sc.human_trip_sc, float),
        d_handle=float(sc.d_handle_m),
        human_far=[bool(x) for x in sc.human_far_spot],
        human_factor=None if sc.human_exec_factor is None else np.asarray(sc.human_exec_factor, float),
        robot_place_s=np.asarray(sc.robot_exec_spot, float),
        robot_return_s=np.asarray(sc.robot_return_exec_s, float),
        table_zone_s=None if sc.robot_zone_s is None else np.asarray(sc.robot_zone_s, float),
        human_stock=int(sc.human_stock),
        robot_stock=int(sc.robot_stock),
        shared_stock=bool(sc.shared_stock),
        release_on_selection=bool(sc.release_on_selection),
        policy=str(h.policy),
        p_reject=float(h.p_reject),
        p_self_correct=float(h.p_self_correct),
        close_weight=float(h.close_weight),
        far_weight=float(h.far_weight),
        assign_poly=tuple(float(x) for x in h.assign_poly),
        cascade=bool(h.cascade),
        take_back=bool(h.take_back),
        assign_time=float(h.assign_time_s),
        reject_time=float(h.reject_time_s),
        waits_first=bool(cfg.robot.waits_for_first_action),
        sa_dwell=0.0 if sim2022 else float(cfg.robot.sa_dwell_s),
        kinematics=kin,
        zone_leave=zone_leave,
        zone_approach=zone_approach,
        human_tau=tau_h,
        human_cap=cap_h,
        noise=float(cfg.dynamics.duration_noise),
        est=EstimatorSpec.from_config(cfg.estimator),
        timeout=float(cfg.episode.timeout_s),
        max_events=int(cfg.episode.max_events),
        log_capacity=int(cfg.episode.log_actions),
        t_h=t_h,
        t_r=t_r,
        c_f=c_f,
        c_v=c_v,
        c_e=c_e,
        rules=rules,
        rules_fixed=rules_fixed,
        seed=int(cfg.seed),
    )


# ---------------------------------------------------------------------------
# The robot's estimator (the paper's belief updates, §IV-B, §11.4.2), float64


@dataclass(frozen=True)
class EstimatorSpec:
    grid_f: np.ndarray
    grid_e: np.ndarray
    prior_f: np.ndarray
    prior_e: np.ndarray
    t_wrong: np.ndarray  # T[y, y'] after a wrong action (mass one step up)
    window: int
    a: float
    eps: float
    empty_lead: float
    empty_informative: bool
    wrong_assign_is_lead: bool  # a wrong H2 is F1 (True) or F3 (the 2022 code's coding)
    at_selection: bool  # a placement is judged when chosen (2022 world), else when the block lands
    pending_as_robot_saw: bool = False  # the learnability check against the robot's view at its last decision

    @staticmethod
    def from_config(c) -> "EstimatorSpec":
        gf, ge = np.linspace(0.0, 1.0, int(c.grid_f)), np.linspace(0.0, 1.0, int(c.grid_e))
        # Kernel: row y is the skew-normal SN(min(cap, next grid point), scale, shape) integrated
        # over each cell [w_j, w_j+1), the last cell one span wide; optionally rows normalised.
        step = ge[1] - ge[0]
        edges = list(ge) + [ge[-1] + (ge[-1] - ge[0])]
        t = np.zeros((ge.size, ge.size))
        for i, y in enumerate(ge):
            loc = min(float(c.sn_loc_cap), y + step)
            cdf = [stats.skewnorm.cdf(x, float(c.sn_shape), loc=loc, scale=float(c.sn_scale)) for x in edges]
            t[i] = np.diff(cdf)
            if c.normalise_transition:
                t[i] /= t[i].sum()
        return EstimatorSpec(
            grid_f=gf, grid_e=ge,
            prior_f=stats.binom.pmf(np.arange(gf.size), gf.size - 1, float(c.prior_f)),
            prior_e=stats.binom.pmf(np.arange(ge.size), ge.size - 1, float(c.prior_e)),
            t_wrong=t, window=int(c.window), a=float(c.lead_weight), eps=float(c.eps),
            empty_lead=float(c.empty_lead), empty_informative=bool(c.empty_assign_informative),
            wrong_assign_is_lead=str(c.wrong_assign_class) == "assign",
            at_selection=str(c.error_observed_at) == "selection",
            pending_as_robot_saw=str(c.pending_check) == "robot",
        )


class Beliefs:
    """b_f over alpha_f and b_e over alpha_e, each with a bounded history of the last k observations."""

    def __init__(self, spec: EstimatorSpec):
        self.s = spec
        self.b_f = spec.prior_f.copy()
        self.b_e = spec.prior_e.copy()
        self.hist_f = collections.deque(maxlen=spec.window)
        self.hist_e = collections.deque(maxlen=spec.window)

    def follow(self, cls: int) -> None:
        s, y = self.s, self.s.grid_f
        f1, f2, f3 = (list(self.hist_f).count(k) for k in (F1, F2, F3))
        d = f2 + f3 + s.a * f1
        if d == 0:  # nothing remembered
            if cls == F1 and s.empty_informative:
                pi = np.maximum(s.eps, (1 - y) * s.empty_lead)
            else:
                pi = np.ones_like(y)
        elif cls == F2:
            pi = np.maximum(s.eps, y * f2 / d)
        else:
            pi = np.maximum(s.eps, (1 - y) * (f3 + s.a * f1) / d)
        post = pi * self.b_f
        self.b_f = post / post.sum()
        self.hist_f.append(cls)

    def error(self, wrong: bool) -> None:
        s, y = self.s, self.s.grid_e
        m1, m2 = list(self.hist_e).count(1), list(self.hist_e).count(2)
        if m1 + m2 == 0:
            pi = np.ones_like(y)
        elif wrong:
            pi = np.maximum(s.eps, y * m1 / (m1 + m2))
        else:
            pi = np.maximum(s.eps, (1 - y) * m2 / (m1 + m2))
        t = s.t_wrong if wrong else s.t_wrong[::-1, ::-1]  # a correct action: mass one step down
        post = (pi * self.b_e) @ t
        self.b_e = post / post.sum()
        self.hist_e.append(1 if wrong else 2)

    def means(self) -> tuple[float, float]:
        return float(self.b_f @ self.s.grid_f), float(self.b_e @ self.s.grid_e)


# ---------------------------------------------------------------------------
# One episode


@dataclass
class Human:
    """Parameters of one simulated human and the planner variant it meets (a ``population.Cell``)."""

    p_follow: float
    p_error: float
    speed: float = 1.2
    drift_at: float = 2.0  # fraction of spots placed correctly when the drift happens; > 1 never
    p_follow_after: Optional[float] = None
    p_error_after: Optional[float] = None
    p_assign: Optional[float] = None  # None: g(p_follow)
    adaptive: bool = True
    fixed_p_f: float = 1.0
    fixed_p_e: float = 0.0

    @staticmethod
    def from_cell(c) -> "Human":
        return Human(
            p_follow=c.p_follow, p_error=c.p_error, speed=c.speed,
            drift_at=2.0 if c.drift_at is None else c.drift_at,
            p_follow_after=c.p_follow_after, p_error_after=c.p_error_after, p_assign=c.p_assign,
            adaptive=c.adaptive, fixed_p_f=c.fixed_p_f, fixed_p_e=c.fixed_p_e,
        )


@dataclass
class Result:
    status: str
    t_end: float
    makespan: float  # NaN unless done
    log: list  # rows (t_start, t_end, agent, act, spot, color, wrong, sa_start, sa_end, pass_start, pass_end)
    n_logged: int  # actions finished (the log keeps the first ``log_capacity``)
    decisions: list = field(default_factory=list)  # the planner.Decision of each robot decision
    p_f: float = float("nan")  # final beliefs
    p_e: float = float("nan")
    events: int = 0
    n_assigned_to_human: int = 0  # R2s issued
    n_human_errors: int = 0  # wrong placements + wrong assignments (docs/model.md, Outputs)


PlanFn = Callable[[planner_mod.Decision, int], planner_mod.Plan]


class Episode:
    """The state of one collaboration and the rules that advance it."""

    def __init__(self, world: World, human: Human, index: int, plan: PlanFn,
                 quirks: EngineQuirks = EngineQuirks(), draws: Optional[EngineDraws] = None):
        self.w, self.hp, self.q, self.plan_fn = world, human, quirks, plan
        self.draws = draws or EngineDraws(world.seed, index, world.policy)
        self.t = 0.0
        self.status = "running"
        self.state = [INITIAL] * N
        self.block = [-1] * N  # color of the block on each spot, -1 empty
        self.named = [-1] * N  # color named by the human's H2 (2022 world: the block on the robot's tray)
        # The 2022 task set (main.py:16-29), human.py:112-113: the tray holds a real block, taken from the table (EngineQuirks).
        self.tray_holds_blocks = world.name == "sim2022" and not quirks.sim2022_h2_leaves_block_on_table
        self.hstock = [world.human_stock] * 4
        self.rstock = [world.robot_stock] * 4
        self.p_follow, self.p_error, self.drifted = human.p_follow, human.p_error, False
        self.beliefs = Beliefs(world.est)
        # The human's current action.
        self.h_act, self.h_spot, self.h_color, self.h_wrong = H_NONE, -1, -1, False
        self.h_start, self.h_end, self.h_eta = 0.0, INF, INF  # h_eta: the nominal end (the planner's)
        self.h_waiting = False  # nothing was feasible: waits for the robot
        self.h_at_light = False
        self.h_held_at_start = world.name == "sim2022" and not quirks.sim2022_human_not_held_at_start
        # The robot's current action.
        self.r_phase = WAIT_FIRST if world.waits_first else NEEDS_PLAN
        self.r_act, self.r_spot, self.r_start, self.r_end = R_NONE, -1, 0.0, INF
        self.r_light = ()  # red-light intervals (absolute) of the robot's action
        self.seen_pending = False  # the robot's view of its assignments to the human at its last decision
        self.log: list = []
        self.events = 0
        self.decisions: list = []
        self.n_r2 = self.n_wrong = 0  # assignments to the human; wrong placements + wrong assignments
        self.walk_lag = 0.0  # room kinematics: the servo's start-up and approach on both legs (docs/model.md)
        if world.kinematics == "room":
            from hrcsim.dynamics import kinematics

            self.walk_lag = 2.0 * float(kinematics.leg_lag(min(human.speed, world.human_cap), world.human_tau))

    # ------------------------------------------------------------ queries
    def robot_spot(self) -> int:
        return self.r_spot if self.r_phase == BUSY else -1

    def human_spot(self) -> int:
        """The spot the human works on physically (H1, H4, H3), -1 for none or a tablet action."""
        return self.h_spot if self.h_act in (H1, H4, H3) else -1

    def available(self, i: int) -> bool:
        """The kitting task (paper §IV-A): empty, nobody works on it, and its predecessor holds a block (or, in the
        2022 world, has been taken by the robot: precedence is released on selection, §11.3)."""
        if self.block[i] >= 0 or i == self.robot_spot() or i == self.human_spot():
            return False
        p = pred(i)
        if p < 0 or self.block[p] >= 0:
            return True
        return self.w.release_on_selection and p == self.robot_spot()

    def pending(self) -> bool:
        """Assignments pending either way (the relevance of a following observation, the paper's belief updates (§IV-B))."""
        to_robot = any(s in (TO_ROBOT_OK, TO_ROBOT_WRONG) for s in self.state)
        if self.w.est.pending_as_robot_saw:
            return self.seen_pending or to_robot
        return to_robot or self._waiting_for_human()

    def _waiting_for_human(self, taking: int = -1) -> bool:
        """A spot assigned to the human, empty, and not the one it has in hand (``taking``)."""
        return any(s == ASSIGNED_HUMAN and self.block[i] < 0 and i != taking for i, s in enumerate(self.state))

    def light_on(self, t: float) -> Optional[float]:
        """When the busy robot keeps the human from the shared area (its table, sim2022) at t: the
        time the light goes off, else None."""
        if self.r_phase != BUSY:
            return None
        for lo, hi in self.r_light:
            if lo <= t < hi:
                return hi
        return None

    def stock_for_robot(self) -> list:
        return self.hstock if self.w.shared_stock else self.rstock

    # ----------------------------------------------------------- durations
    def _noisy(self, d: float, z: float) -> float:
        return d if self.w.noise == 0.0 else d * max(1.0 + self.w.noise * z, 0.1)

    def human_duration(self, act: int, spot: int, color: int, z: float) -> tuple[float, float]:
        """(nominal duration, transient): the kitting room (paper §IV-A) (trip + d_handle) / v; tablet actions their times."""
        w = self.w
        if act == H2:
            return self._noisy(w.assign_time, z), 0.0
        if act == H6:
            return self._noisy(w.reject_time, z), 0.0
        v = self.hp.speed
        d = (w.human_trip[spot, color] + w.d_handle) / v
        if w.human_factor is not None:
            d *= w.human_factor[spot]
        return self._noisy(d, z), self.walk_lag

    def robot_timing(self, act: int, spot: int, z: float) -> tuple[float, tuple]:
        """(duration, red-light intervals as offsets from the start) of a robot action."""
        w = self.w
        d = self._noisy(float(w.robot_return_s[spot] if act == R3 else w.robot_place_s[spot]), z)
        if w.table_zone_s is not None:  # sim2022: near its table when leaving and when coming back
            zt = min(float(w.table_zone_s[spot]), 0.5 * d)
            return d, ((d - zt, d), (0.0, zt))
        dwell = min(w.sa_dwell, d)
        if act == R3:  # removes the block at SA first, drives off, comes back at the end
            sa = (0.0, min(dwell + w.zone_leave, d))
            other = (max(d - w.zone_approach, sa[1]), d)
        else:  # drives off, fetches, re-enters the zone and places at the end
            sa = (max(d - dwell - w.zone_approach, 0.0), d)
            other = (0.0, min(w.zone_leave, sa[0]))
        if w.kinematics != "room":
            other = (INF, INF)
        return d, (sa, other)

    # -------------------------------------------------------- the human
    def human_decides(self) -> None:
        w, hp = self.w, self.hp
        u, z = self.draws.human_decision()
        placed = sum(s == CORRECT for s in self.state) / N
        if not self.drifted and placed >= hp.drift_at:
            self.drifted = True
            self.p_follow = hp.p_follow if hp.p_follow_after is None else hp.p_follow_after
            self.p_error = hp.p_error if hp.p_error_after is None else hp.p_error_after
        pending_before = self.pending()
        if w.policy == "sim2022":
            act, spot, color, wrong, real = self._choose_sim2022(u)
        else:
            act, spot, color, wrong, real = self._choose_spec(u)
        self._observe_choice(act, spot, wrong, real, pending_before)

        # What the choice does to the task at once.
        from_tray = act == H1 and self.state[spot] in (TO_ROBOT_OK, TO_ROBOT_WRONG)  # take-back (sim2022)
        if from_tray or act == H6:
            self.state[spot] = INITIAL
        elif act == H2:
            self.state[spot] = TO_ROBOT_WRONG if wrong else TO_ROBOT_OK
            self.named[spot] = color
            if self.tray_holds_blocks:
                self.hstock[color] -= 1  # the named block goes from the table onto the robot's tray
        if act in (H1, H4) and not (from_tray and self.tray_holds_blocks):
            self.hstock[color] -= 1  # the block leaves the human's table
        if from_tray:
            self.named[spot] = -1

        self.h_act, self.h_spot, self.h_color, self.h_wrong = act, spot, color, wrong
        self.h_start = self.t
        self.n_wrong += act == H2 and wrong
        if act == H_NONE:
            self.h_waiting = True
            self.h_end = self.h_eta = INF
            return
        d, lag = self.human_duration(act, spot, color, z)
        self.h_eta, self.h_end = self.t + d, self.t + d + lag
        if self.r_phase in (WAIT_FIRST, IDLE):
            self.r_phase = NEEDS_PLAN

    def _g(self) -> float:
        if self.hp.p_assign is not None and not math.isnan(self.hp.p_assign):
            return self.hp.p_assign
        a, b, c = self.w.assign_poly
        return min(1.0, max(0.0, a * self.p_follow ** 2 + b * self.p_follow + c))

    def _in_stock(self, i: int) -> bool:
        return self.hstock[self.w.colors[i]] > 0

    def _wrong_color(self, u: float, spot: int, act: int, any_color: bool = False) -> int:
        """A wrong color, uniform over the other three (all four if ``any_color``); a placement
        needs one the human has. -1 if none."""
        right = self.w.colors[spot]
        cands = [c for c in range(4) if (any_color or c != right) and (act != H1 or self.hstock[c] > 0)]
        return weighted_pick(u, cands, lambda c: 1.0)

    def _choose_spec(self, u: dict):
        """The paper's synthetic human (§VI) (with docs/model.md's "leader branch" and "feasibility")."""
        w = self.w
        avail = [i for i in range(N) if self.available(i)]
        assigned = [i for i in avail if self.state[i] == ASSIGNED_HUMAN and self._in_stock(i)]
        own = [i for i in avail if self.state[i] == INITIAL]
        own_doable = [i for i in own if self._in_stock(i)]
        real = len(assigned) + len(own) >= 2  # The paper's synthetic human (§VI): more than one option existed
        close = lambda i: 1.0 if w.human_far[i] else w.close_weight  # noqa: E731
        far = lambda i: w.far_weight if w.human_far[i] else 1.0  # noqa: E731
        misplaced = [i for i in range(N) if self.state[i] == MISPLACED and i != self.robot_spot()]

        act, spot = H_NONE, -1
        if assigned and (u["follow"] < self.p_follow or not own):
            # Step 1: follow (or, leading with no own move left, a forced following action).
            act, spot = H4, weighted_pick(u["pick"], assigned, close)
        elif assigned and u["reject"] < w.p_reject:
            act, spot = H6, weighted_pick(u["pick"], assigned, lambda i: 1.0)
        elif misplaced and u["self_correct"] < w.p_self_correct:
            act, spot = H3, weighted_pick(u["pick"], misplaced, lambda i: 1.0)
        elif own:
            # Step 2: own move; the last feasible subtask with nothing assigned is done by itself.
            forced_self = len(own) == 1 and not assigned
            assign = (not forced_self and u["assign"] < self._g()) or not own_doable
            if assign:
                act, spot = H2, weighted_pick(u["pick"], own, far)
            else:
                act, spot = H1, weighted_pick(u["pick"], own_doable, close)
        if act == H_NONE:
            return H_NONE, -1, -1, False, real
        color, wrong = w.colors[spot], False
        if act == H3:
            color = self.block[spot]
        elif act in (H1, H2) and u["error"] < self.p_error:  # Step 3: errors
            c = self._wrong_color(u["wrong_color"], spot, act)
            if c >= 0:
                color, wrong = c, True
        return act, spot, color, wrong, real

    def _choose_sim2022(self, u: dict):
        """The 2022 reference human (human.py:162-345)."""
        w = self.w
        avail = [i for i in range(N) if self.available(i)]
        r_h = [i for i in avail if self.state[i] == ASSIGNED_HUMAN and self._in_stock(i)]
        cand = [i for i in avail if self.state[i] == INITIAL]
        on_wrong = lambda i: pred(i) >= 0 and self.state[pred(i)] == MISPLACED  # noqa: E731
        a_ok = [i for i in cand if not on_wrong(i)]
        a_casc = [i for i in cand if on_wrong(i)] if w.cascade else []
        a_err = sorted(a_ok + a_casc)
        e = u["error"] < self.p_error  # one error draw per decision
        pool = a_err if e else a_ok
        close = lambda i: 1.0 if w.human_far[i] else w.close_weight  # noqa: E731
        far = lambda i: w.far_weight if w.human_far[i] else 1.0  # noqa: E731

        if r_h and u["follow"] < self.p_follow:  # 1. follow: uniform over R_h, always correct
            spot = weighted_pick(u["pick"], r_h, lambda i: 1.0)
            return H4, spot, w.colors[spot], False, True
        if a_ok or (e and a_casc):  # 2. own move
            doable = [i for i in pool if self._in_stock(i)]
            assign = ((len(a_ok) > 1 or bool(r_h)) and u["assign"] < self._g()) or not doable
            if assign:
                act, spot, real = H2, weighted_pick(u["pick"], pool, far), True
            else:
                act, spot, real = H1, weighted_pick(u["pick"], doable, close), len(a_err) > 1
            color, wrong = w.colors[spot], False
            if e:
                c = self._wrong_color(u["wrong_color"], spot, act, any_color=spot in a_casc)
                if c >= 0:
                    color, wrong = c, True
            return act, spot, color, wrong, real
        if r_h:  # 3. forced follow: close ones counted twice, not a real choice
            spot = weighted_pick(u["pick"], r_h, close)
            return H4, spot, w.colors[spot], False, False
        tray = [i for i in avail if self.state[i] in (TO_ROBOT_OK, TO_ROBOT_WRONG)]
        if w.take_back and tray:  # 4. take-back from the robot's tray
            return self._take_back(u, tray, on_wrong)
        return H_NONE, -1, -1, False, False

    def _take_back(self, u, tray, on_wrong):
        w = self.w
        if not self.tray_holds_blocks:
            # Engine: the human takes the block from the table, so it needs the spot's color there.
            tray = [i for i in tray if self._in_stock(i)]
        spot = weighted_pick(u["pick"], tray, lambda i: 1.0)
        if spot < 0:
            return H_NONE, -1, -1, False, False
        if self.state[spot] == TO_ROBOT_OK:  # a correct one: the human does it itself
            return H1, spot, w.colors[spot], False, False
        # A wrong one: carried into the workspace, the double error (no p_error draw).
        if self.q.double_error_fresh_color:
            c = self._wrong_color(u["wrong_color"], spot, H1, any_color=on_wrong(spot))
            if c < 0:
                return H1, spot, w.colors[spot], False, False
            return H1, spot, c, True, False
        return H1, spot, self.named[spot], True, False

    def _observe_choice(self, act, spot, wrong, real, pending_before) -> None:
        """The paper's belief updates (§IV-B): the following observation of a choice, and the error observation of an
        assignment (of every own move, in the 2022 world: it judges an action when chosen)."""
        if not self.hp.adaptive:
            return
        est = self.w.est
        if act == H4:
            cls = F2
        elif act == H2:
            cls = F1 if (not wrong or est.wrong_assign_is_lead) else F3
        elif act in (H1, H6):
            cls = F3
        else:
            cls = 0
        if cls and real and (cls == F1 or pending_before):
            self.beliefs.follow(cls)
        if act == H2 or (act == H1 and est.at_selection):
            self.beliefs.error(wrong)

    def human_action_ends(self) -> None:
        w = self.w
        act, spot, color = self.h_act, self.h_spot, self.h_color
        if act in (H1, H4):
            ok = color == w.colors[spot] and not self.h_wrong
            self.block[spot] = color
            self.state[spot] = CORRECT if ok else MISPLACED
            self.n_wrong += act == H1 and not ok
            if act == H1 and self.hp.adaptive and not w.est.at_selection:
                self.beliefs.error(not ok)  # the robot sees the block as it lands
        elif act == H3:
            self.block[spot] = -1
            self.state[spot] = INITIAL
            self.hstock[color] += 1
        self._log(self.h_start, self.t, HUMAN, act, spot, color, self.h_wrong)
        self.h_act, self.h_spot, self.h_end, self.h_eta = H_NONE, -1, INF, INF
        self.h_at_light = self.h_waiting = False
        if self.r_phase == IDLE:
            self.r_phase = NEEDS_PLAN

    # -------------------------------------------------------- the robot
    def decision(self) -> planner_mod.Decision:
        """What the planner is told (the paper's planner, §IV-B): the task, the human's physical work and its nominal
        remaining time, the blocks each agent has, and the beliefs (fixed ones if not adaptive)."""
        busy = np.zeros(N, np.int32)
        if self.human_spot() >= 0:
            busy[self.human_spot()] = task.BUSY_HUMAN
        remaining = max(self.h_eta - self.t, 0.0) if self.h_act != H_NONE else 0.0
        if self.hp.adaptive:
            p_f, p_e = self.beliefs.means()
        else:
            p_f, p_e = self.hp.fixed_p_f, self.hp.fixed_p_e
        stock = self.stock_for_robot()
        robot_can = [stock[c] > 0 for c in self.w.colors]
        if self.tray_holds_blocks:  # the robot places the block on its tray
            robot_can = [ok or self.state[i] == TO_ROBOT_OK for i, ok in enumerate(robot_can)]
        w = self.w
        return planner_mod.Decision(
            state=np.asarray(self.state, np.int32), busy=busy, human_remaining=float(remaining),
            t_h=w.t_h, t_r=w.t_r,
            robot_can=np.asarray(robot_can, bool),
            human_can=np.asarray([self.hstock[c] > 0 for c in w.colors], bool),
            p_f=float(p_f), p_e=float(p_e), c_f=w.c_f, c_v=w.c_v, c_e=w.c_e,
            rules=w.rules if self.hp.adaptive else w.rules_fixed,
        )

    def robot_decides(self) -> None:
        d = self.decision()
        self.decisions.append(d)
        plan = self.plan_fn(d, len(self.decisions) - 1)
        z = self.draws.robot_plan()
        w = self.w
        rejects = [i for i in range(N) if plan.reject[i] and self.state[i] == TO_ROBOT_WRONG]
        assigns = [i for i in range(N) if plan.assign[i] and self.block[i] < 0]
        for i in rejects:  # R6: the wrong assignment is cancelled, the spot is free again
            self.state[i] = INITIAL
            if self.tray_holds_blocks:  # the tray block goes back to the table
                self.hstock[self.named[i]] += 1
            self.named[i] = -1
        for i in assigns:  # R2
            self.state[i] = ASSIGNED_HUMAN
        self.n_r2 += len(assigns)
        rows = [(i, R6_CODE) for i in rejects] + [(i, R2_CODE) for i in assigns]  # rejects first
        for i, code in rows:
            self._log(self.t, self.t, ROBOT, code, i, w.colors[i], False)

        act, spot = (plan.action, plan.spot) if plan.action != R_NONE else (R_NONE, -1)
        if act == R_NONE:
            self.r_phase = IDLE
        else:
            if act in (R1, R4):
                if self.state[spot] == ASSIGNED_HUMAN:  # R5: the robot takes back its assignment
                    self.state[spot] = INITIAL
                if not (act == R4 and self.tray_holds_blocks):  # else it places the tray block
                    self.stock_for_robot()[w.colors[spot]] -= 1
                self.named[spot] = -1
            d_act, light = self.robot_timing(act, spot, z)
            self.r_phase, self.r_act, self.r_spot = BUSY, act, spot
            self.r_start, self.r_end = self.t, self.t + d_act
            self.r_light = tuple((self.t + lo, self.t + hi) for lo, hi in light)
        self.h_waiting = False  # the task may have changed: an idle human decides again
        self.seen_pending = self._waiting_for_human(self.h_spot if self.h_act == H4 else -1)

    def robot_action_ends(self) -> None:
        w, spot = self.w, self.r_spot
        if self.r_act == R3:
            color = self.block[spot]
            self.block[spot] = -1
            self.state[spot] = INITIAL
            self.hstock[color] += 1  # back to the human's side via the conveyor
        else:
            color = w.colors[spot]
            self.block[spot] = color
            self.state[spot] = CORRECT
        sa, other = self.r_light
        nan = lambda x: x if math.isfinite(x) else float("nan")  # noqa: E731
        self._log(self.r_start, self.t, ROBOT, self.r_act, spot, color, False, sa[0], sa[1],
                  nan(other[0]), nan(other[1]))
        self.r_phase, self.r_act, self.r_spot, self.r_end, self.r_light = NEEDS_PLAN, R_NONE, -1, INF, ()
        self.h_waiting = False

    # ---------------------------------------------------------- the loop
    def _log(self, t0, t1, agent, act, spot, color, wrong, sa0=float("nan"), sa1=float("nan"),
             p0=float("nan"), p1=float("nan")):
        self.log.append((t0, t1, agent, act, spot, color, bool(wrong), sa0, sa1, p0, p1))

    def next_event(self) -> None:
        th = self.h_end if self.h_act != H_NONE else INF
        tr = self.r_end if self.r_phase == BUSY else INF
        t_new = min(th, tr)
        self.events += 1
        if not math.isfinite(t_new):
            self.status = "stuck"
            return
        human_first = th <= tr
        if self.w.kinematics == "room" and th == tr and self.h_at_light:
            human_first = False  # rule 3: the waiting human gives way to the robot's next drive-off
        self.t = t_new
        if human_first:
            off = self.light_on(t_new) if self.h_act in (H1, H4, H3) else None
            if off is not None:  # rule 4: wait for the light
                self.h_end, self.h_at_light = off, True
            else:
                self.human_action_ends()
        else:
            self.robot_action_ends()
        if all(s == CORRECT for s in self.state):
            self.status = "done"
        elif t_new > self.w.timeout:
            self.status = "timeout"
        elif self.events >= self.w.max_events:
            self.status = "stuck"

    def run(self) -> Result:
        if self.h_held_at_start:
            self._hold_first_decision()
        while self.status == "running":
            if self.r_phase == NEEDS_PLAN:
                self.robot_decides()
            elif self.h_act == H_NONE and not self.h_waiting:
                self.human_decides()
            else:
                self.next_event()
        p_f, p_e = self.beliefs.means()
        return Result(
            status=self.status, t_end=self.t, makespan=self.t if self.status == "done" else float("nan"),
            log=self.log[: self.w.log_capacity], n_logged=len(self.log), decisions=self.decisions,
            p_f=p_f, p_e=p_e, events=self.events, n_assigned_to_human=self.n_r2, n_human_errors=self.n_wrong,
        )

    def _hold_first_decision(self) -> None:
        """The 2022 geometry (visualhci.py:247-319, main.py:44-45): the human cannot reach its table while the robot stands at its own; its
        first decision waits until the robot's first trip has left the table zone."""
        if self.r_phase == NEEDS_PLAN:
            self.robot_decides()
        off = self.light_on(self.t)
        if off is not None:
            self.h_act, self.h_end = H_NONE, INF
            self.t = off  # nothing else can happen before: the robot's first action is longer


def run_episode(world: World, human: Human, index: int, plan: PlanFn,
                quirks: EngineQuirks = EngineQuirks()) -> Result:
    """Episode ``index`` (its PRNG stream) of one human, to its end."""
    return Episode(world, human, index, plan, quirks).run()


def pool_planner(cfg, world: World):
    """A plan function that asks the host planner (with the process's shared plan cache)."""
    from hrcsim.planning.pool import DecisionPool

    sc = scenario_mod.build(cfg.scenario, cfg.robot, float(cfg.planner.assumed_human_speed))
    pool = DecisionPool(cfg.solver, cfg.planner, sc)

    def plan(d: planner_mod.Decision, k: int) -> planner_mod.Plan:
        return pool.plan([d])[0][0]

    return plan
