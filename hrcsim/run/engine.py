"""The episode engine: a batch of collaborations advanced in rounds (SPEC §7).

Each round, one jitted ``advance`` runs every unfinished episode forward,
event by event, until it waits for a robot decision (or ends). The host then
reads the pending decisions in one transfer, plans them with CP-SAT, and one
jitted ``apply_plans`` writes the plans back. Per-episode logic is written
for a single episode and vmapped; invalid moves are masked, never branched.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from hrcsim.model import estimator, human, task
from hrcsim import validate

INF = jnp.float32(jnp.inf)

# Robot phases.
R_WAIT_FIRST = 0  # waits for the human's first action
R_NEEDS_PLAN = 1  # idle, the host must plan
R_BUSY = 2
R_IDLE = 3  # the last plan had nothing for it; re-plans when the task changes


# Physical phases of an action (``dynamics=mjx`` only; the event backend leaves them at NONE).
PH_NONE = 0
HP_TABLET = 1  # assigning / rejecting on the tablet (a dwell)
HP_OUT = 2  # walking SA -> table
HP_HANDLE = 3  # picking and scanning at the table (a dwell)
HP_BACK = 4  # walking table -> SA
HP_AT_SA = 5  # at SA, waiting for the red light to go off
HP_READY = 6  # the action ends now (h_end = t)
RP_PRE = 1  # returning: removing the wrong block at SA (a dwell)
RP_OUT = 2  # driving SA -> table / conveyor
RP_AWAY = 3  # picking at the table / dropping at the conveyor (a dwell)
RP_BACK = 4  # driving back to SA
RP_POST = 5  # placing at SA (a dwell)
RP_READY = 6  # the action ends now (r_end = t)
NO_TICK = np.iinfo(np.int32).max

# Columns of the action log: one row per finished action (tablet actions included).
# sa_start/sa_end: the robot's interval at SA of the manipulation; pass_start/pass_end (mjx only):
# its other stay inside the SA zone in the same action (driving off at the start of a placement,
# arriving back at the end of a return).
LOG_COLUMNS = ("t_start", "t_end", "agent", "act", "spot", "color", "wrong", "sa_start", "sa_end",
               "pass_start", "pass_end")
LOG_FIELDS = len(LOG_COLUMNS)
AGENT_HUMAN = 0
AGENT_ROBOT = 1
R_ASSIGN = 2  # R2 in the log
R_REJECT = 6  # R6 in the log


class EpisodeParams(NamedTuple):
    """Per-episode inputs: the human and the planner variant."""

    human: human.HumanParams
    adaptive: jax.Array  # bool: beliefs are updated and used
    fixed_p_f: jax.Array
    fixed_p_e: jax.Array
    key: jax.Array
    dyn: jax.Array  # (K,) the dynamics backend's per-episode data (``Dynamics.episode_data``)


class Counters(NamedTuple):
    wrong_placements: jax.Array
    wrong_assignments: jax.Array
    assigned_to_human: jax.Array  # R2
    assigned_to_robot: jax.Array  # H2
    followed: jax.Array  # H4
    robot_rejects: jax.Array  # R6
    human_rejects: jax.Array  # H6
    robot_returns: jax.Array  # R3
    human_returns: jax.Array  # H3
    human_by_robot: jax.Array  # the robot did a spot it had assigned to the human
    decisions: jax.Array
    events: jax.Array


class EpisodeState(NamedTuple):
    t: jax.Array
    status: jax.Array
    key: jax.Array
    spot_state: jax.Array  # (20,)
    spot_block: jax.Array  # (20,) color on the spot, -1 empty
    human_stock: jax.Array  # (4,)
    robot_stock: jax.Array  # (4,)
    h_act: jax.Array
    h_spot: jax.Array
    h_color: jax.Array
    h_wrong: jax.Array
    h_end: jax.Array
    h_start: jax.Array
    h_waiting: jax.Array
    h_at_light: jax.Array  # bool: back at SA, waiting for the red light to go off (event)
    p_follow: jax.Array  # current behaviour (after any drift)
    p_error: jax.Array
    drifted: jax.Array
    r_phase: jax.Array
    r_act: jax.Array
    r_spot: jax.Array
    r_end: jax.Array
    r_start: jax.Array
    r_sa_start: jax.Array
    r_sa_end: jax.Array
    belief: estimator.Belief
    n: Counters
    placed: jax.Array  # (2, 4) correct placements by agent (0 human, 1 robot) and color
    h_idle: jax.Array
    r_idle: jax.Array
    h_red_wait: jax.Array
    h_travel: jax.Array
    r_travel: jax.Array
    traj_t: jax.Array  # (D,) belief trajectory at robot decisions
    traj_pf: jax.Array
    traj_pe: jax.Array
    traj_assigned: jax.Array  # cumulative R2 count after each decision
    log: jax.Array  # (L, LOG_FIELDS) float32 action log, rows in completion order; unused rows NaN
    n_log: jax.Array
    # Physical state (dynamics=mjx; constant under the event backend).
    tick: jax.Array  # control periods since the start; t = tick * period
    qpos: jax.Array  # (4,) human xy, robot xy
    qvel: jax.Array  # (4,)
    h_ph: jax.Array  # human phase (HP_*)
    h_place: jax.Array  # 0 HT1, 1 HT2
    h_k: jax.Array  # waypoint index in the current leg
    h_timer: jax.Array  # tick at which the current dwell ends
    h_dwell: jax.Array  # ticks of the handling dwell of the current action
    h_eta: jax.Array  # nominal end of the current action (what the planner is told)
    r_ph: jax.Array  # robot phase (RP_*)
    r_place: jax.Array  # 0 RT1, 1 RT2, 2 conveyor
    r_k: jax.Array
    r_timer: jax.Array
    r_dwell: jax.Array  # ticks of the dwell away from SA
    r_sa_ticks: jax.Array  # ticks of the dwell at SA
    r_end_tick: jax.Array  # nominal end of the action (a placement ends then)
    r_pass_start: jax.Array
    r_pass_end: jax.Array
    min_clear: jax.Array  # smallest human-robot clearance over every step (m)
    h_vmax: jax.Array  # largest speed over every step (m/s)
    r_vmax: jax.Array
    red_margin: jax.Array  # smallest distance of the busy robot from its SA stand at a human place/remove
    h_robot_dist: jax.Array  # the robot's distance from its SA stand at the instant the human last got to act at SA
    n_steps: jax.Array  # physics steps taken
    n_skips: jax.Array  # skip-aheads over dwells


class DecisionView(NamedTuple):
    """What the host needs to plan: one row per episode, one transfer per round."""

    pending: jax.Array  # (B,) bool
    spot_state: jax.Array
    human_spot: jax.Array  # spot the human physically works on, -1 none
    human_remaining: jax.Array
    robot_can: jax.Array
    human_can: jax.Array
    b_f: jax.Array  # beliefs; the host takes their means in float64 so that plans
    b_e: jax.Array  # do not depend on how the batch is vectorised
    adaptive: jax.Array
    fixed_p_f: jax.Array
    fixed_p_e: jax.Array


class Engine:
    """Static, host-side description of a run; builds the jitted round functions."""

    def __init__(self, scenario, human_cfg, est_cfg, episode_cfg, dynamics, robot_cfg=None):
        self.scenario = scenario
        self.dyn = dynamics
        self.est = estimator.make_params(est_cfg)
        self.window = int(est_cfg.window)
        self.timeout = float(episode_cfg.timeout_s)
        self.max_events = int(episode_cfg.max_events)
        self.n_traj = int(episode_cfg.max_decisions)
        self.n_log = int(episode_cfg.log_actions)
        self.colors = jnp.asarray(scenario.colors, jnp.int32)
        self.pred = jnp.asarray(task.predecessor(), jnp.int32)
        self.consts = human.HumanConstants(
            p_reject=float(human_cfg.p_reject),
            p_self_correct=float(human_cfg.p_self_correct),
            close_weight=float(human_cfg.close_weight),
            far_weight=float(human_cfg.far_weight),
            assign_poly=tuple(float(x) for x in human_cfg.assign_poly),
            spot_far=jnp.asarray(scenario.human_far_spot),
            colors=self.colors,
            cascade=bool(getattr(human_cfg, "cascade", True)),
            take_back=bool(getattr(human_cfg, "take_back", True)),
        )
        policy = str(getattr(human_cfg, "policy", "spec"))
        if policy not in validate.HUMAN_POLICIES:
            raise ValueError(f"human.policy={policy!r}: allowed: {list(validate.HUMAN_POLICIES)}")
        self.policy = policy
        self.wrong_assign_class = {"assign": task.F_ASSIGN, "other": task.F_OTHER}[
            str(getattr(est_cfg, "wrong_assign_class", "assign"))]
        self.error_at_selection = str(getattr(est_cfg, "error_observed_at", "placement")) == "selection"
        self.waits_first = True if robot_cfg is None else bool(getattr(robot_cfg, "waits_for_first_action", True))
        self.shared_stock = bool(getattr(scenario, "shared_stock", False))
        self.release_on_selection = bool(getattr(scenario, "release_on_selection", False))
        self.plan_time = 0.0 if robot_cfg is None else float(getattr(robot_cfg, "plan_time_s", 0.0))
        if self.plan_time > 0 and getattr(dynamics, "physical", False):
            raise ValueError(f"robot.plan_time_s={self.plan_time!r}: allowed with dynamics=mjx: 0 (event only)")
        # (round function, batch, devices) already run once: a run's timing counts only the
        # first call of each as compilation, also when a sweep's later cells reuse the engine.
        self.first_calls: set[tuple] = set()
        self.physical = bool(getattr(dynamics, "physical", False))
        # Event with room kinematics: ties between a human at the light and the robot go to the robot.
        self.light_tie_to_robot = not self.physical and getattr(dynamics, "kinematics", "nominal") == "room"
        self.steps_per_iteration = int(getattr(dynamics, "steps_per_iteration", 1))
        if self.physical:
            self.advance = jax.jit(self._advance_batch)
        else:
            self.advance = jax.jit(jax.vmap(self._advance_one))
        self.apply_plans = jax.jit(jax.vmap(self._apply_plan))
        self.view = jax.jit(jax.vmap(self._view))
        self.init = jax.jit(jax.vmap(self._init))

    # ------------------------------------------------------------------ init
    def _init(self, ep: EpisodeParams) -> EpisodeState:
        z = jnp.int32(0)
        zf = jnp.float32(0.0)
        d = self.n_traj
        return EpisodeState(
            t=zf,
            status=jnp.int32(task.RUNNING),
            key=ep.key,
            spot_state=jnp.full(task.N_SPOTS, task.INITIAL, jnp.int32),
            spot_block=jnp.full(task.N_SPOTS, -1, jnp.int32),
            human_stock=jnp.full(task.N_COLORS, self.scenario.human_stock, jnp.int32),
            robot_stock=jnp.full(task.N_COLORS, self.scenario.robot_stock, jnp.int32),
            h_act=z,
            h_spot=jnp.int32(-1),
            h_color=jnp.int32(-1),
            h_wrong=jnp.bool_(False),
            h_end=INF,
            h_start=zf,
            h_waiting=jnp.bool_(False),
            h_at_light=jnp.bool_(False),
            p_follow=ep.human.p_follow.astype(jnp.float32),
            p_error=ep.human.p_error.astype(jnp.float32),
            drifted=jnp.bool_(False),
            r_phase=jnp.int32(R_WAIT_FIRST if self.waits_first else R_NEEDS_PLAN),
            r_act=z,
            r_spot=jnp.int32(-1),
            r_end=INF,
            r_start=zf,
            r_sa_start=INF,
            r_sa_end=INF,
            belief=estimator.init_belief(self.est, self.window),
            n=Counters(*([z] * len(Counters._fields))),
            placed=jnp.zeros((2, task.N_COLORS), jnp.int32),
            h_idle=zf,
            r_idle=zf,
            h_red_wait=zf,
            h_travel=zf,
            r_travel=zf,
            traj_t=jnp.full(d, jnp.nan, jnp.float32),
            traj_pf=jnp.full(d, jnp.nan, jnp.float32),
            traj_pe=jnp.full(d, jnp.nan, jnp.float32),
            traj_assigned=jnp.full(d, -1, jnp.int32),
            log=jnp.full((self.n_log, LOG_FIELDS), jnp.nan, jnp.float32),
            n_log=z,
            **self._init_phys(),
        )

    def _init_phys(self) -> dict:
        z = jnp.int32(0)
        nan = jnp.float32(jnp.nan)
        if self.physical:
            qpos, qvel = self.dyn.home_qpos, self.dyn.home_qvel
            clear, vmax, margin = self.dyn.clearance(qpos), jnp.float32(0.0), INF
        else:
            qpos, qvel = jnp.zeros(4, jnp.float32), jnp.zeros(4, jnp.float32)
            clear = vmax = margin = nan
        return dict(
            tick=z, qpos=qpos, qvel=qvel,
            h_ph=z, h_place=z, h_k=z, h_timer=z, h_dwell=z, h_eta=INF,
            r_ph=z, r_place=z, r_k=z, r_timer=z, r_dwell=z, r_sa_ticks=z, r_end_tick=z, r_pass_start=INF, r_pass_end=INF,
            min_clear=clear, h_vmax=vmax, r_vmax=vmax, red_margin=margin, h_robot_dist=margin, n_steps=z, n_skips=z,
        )

    # --------------------------------------------------------------- helpers
    def _robot_busy_spot(self, s):
        return jnp.where(s.r_phase == R_BUSY, s.r_spot, -1)

    def _human_busy_spot(self, s):
        physical = task.human_walks(s.h_act)
        return jnp.where(physical, s.h_spot, -1)

    def _available(self, s):
        """Empty spots nobody works on whose predecessor holds a block."""
        idx = jnp.arange(task.N_SPOTS)
        busy = (idx == self._robot_busy_spot(s)) | (idx == self._human_busy_spot(s))
        pred = jnp.maximum(self.pred, 0)
        pred_ok = (self.pred < 0) | (s.spot_block[pred] >= 0)
        if self.release_on_selection:  # the 2022 code's precedence: a started predecessor counts as done
            pred_ok = pred_ok | ((self.pred >= 0) & (self.pred == self._robot_busy_spot(s)))
        return (s.spot_block < 0) & ~busy & pred_ok

    def _pending_assignments(self, s):
        to_human = (s.spot_state == task.ASSIGNED_HUMAN) & (s.spot_block < 0)
        to_robot = (s.spot_state == task.ASSIGNED_ROBOT_CORRECT) | (s.spot_state == task.ASSIGNED_ROBOT_WRONG)
        return to_human.any() | to_robot.any()

    # ------------------------------------------------------- human decision
    def _human_decides(self, ep: EpisodeParams, s: EpisodeState) -> EpisodeState:
        key, k_choice, k_dur = jax.random.split(s.key, 3)
        hp = ep.human
        frac = (s.spot_state == task.PLACED_CORRECT).mean()
        drift_now = ~s.drifted & (frac >= hp.drift_at)
        p_follow = jnp.where(drift_now, hp.p_follow_after, s.p_follow)
        p_error = jnp.where(drift_now, hp.p_error_after, s.p_error)

        available = self._available(s)
        idx = jnp.arange(task.N_SPOTS)
        if self.policy == "sim2022":
            pred_wrong = (self.pred >= 0) & (s.spot_state[jnp.maximum(self.pred, 0)] == task.MISPLACED)
            ch = human.decide_sim2022(self.consts, p_follow, p_error, hp.p_assign, k_choice, s.spot_state,
                                      available, s.human_stock, pred_wrong)
        else:
            misplaced_free = (s.spot_state == task.MISPLACED) & (idx != self._robot_busy_spot(s))
            ch = human.decide(self.consts, p_follow, p_error, hp.p_assign, k_choice, s.spot_state, available,
                              s.human_stock, misplaced_free)
        act, spot = ch.act, ch.spot
        sp = jnp.maximum(spot, 0)
        color = jnp.where(act == task.H_RETURN, s.spot_block[sp], ch.color)
        is_place = (act == task.H_DO) | (act == task.H_DO_ASSIGNED)
        none = act == task.H_NONE

        # Beliefs: the choice is a following observation, an assignment also an error one.
        belief = estimator.update_follow(
            self.est, s.belief, *self.follow_observation(s, act, ch.wrong, ch.real_choice, ep.adaptive))
        judged = (act == task.H_ASSIGN) | ((act == task.H_DO) & self.error_at_selection)
        belief = estimator.update_error(self.est, belief, ch.wrong, ep.adaptive & judged)

        state = s.spot_state
        # Taking a block back from the robot's tray (sim2022): the spot is no longer the robot's.
        on_tray = (state == task.ASSIGNED_ROBOT_CORRECT) | (state == task.ASSIGNED_ROBOT_WRONG)
        state = jnp.where((idx == spot) & (act == task.H_DO) & on_tray, task.INITIAL, state)
        state = jnp.where(
            (idx == spot) & (act == task.H_ASSIGN),
            jnp.where(ch.wrong, task.ASSIGNED_ROBOT_WRONG, task.ASSIGNED_ROBOT_CORRECT),
            state,
        )
        state = jnp.where((idx == spot) & (act == task.H_REJECT), task.INITIAL, state)
        stock = s.human_stock - jnp.where(is_place, jax.nn.one_hot(jnp.maximum(color, 0), task.N_COLORS, dtype=jnp.int32), 0)

        dur = self.dyn.human_duration(ep.dyn, hp.speed, act, spot, color, k_dur)
        wake = (s.r_phase == R_WAIT_FIRST) | (s.r_phase == R_IDLE)
        if self.physical:
            phys = self._human_starts(ep, s, act, spot, color, dur, k_dur)
            h_end = jnp.where(phys["h_ph"] == HP_READY, s.t, INF)  # a 0 s tablet action ends now
            travel = s.h_travel  # measured step by step
        else:
            phys = dict(h_eta=jnp.where(none, INF, s.t + dur))
            h_end = jnp.where(none, INF, s.t + dur + self.dyn.human_lag(ep.dyn, act))
            travel = s.h_travel + self.dyn.human_travel(act, spot, color)
        n = s.n._replace(
            assigned_to_robot=s.n.assigned_to_robot + (act == task.H_ASSIGN),
            wrong_assignments=s.n.wrong_assignments + ((act == task.H_ASSIGN) & ch.wrong),
            human_rejects=s.n.human_rejects + (act == task.H_REJECT),
        )
        return s._replace(
            key=key,
            spot_state=state,
            human_stock=stock,
            h_act=act,
            h_spot=spot,
            h_color=color,
            h_wrong=ch.wrong,
            h_end=h_end,
            h_start=s.t,
            h_waiting=none,
            p_follow=p_follow,
            p_error=p_error,
            drifted=s.drifted | drift_now,
            r_phase=jnp.where(~none & wake, R_NEEDS_PLAN, s.r_phase),
            belief=belief,
            n=n,
            h_travel=travel,
            **phys,
        )

    def _human_starts(self, ep, s, act, spot, color, dur, key):
        """Phase, leg and dwells of a human action that starts now (mjx)."""
        d = self.dyn
        walks = task.human_walks(act)
        tablet = (act == task.H_ASSIGN) | (act == task.H_REJECT)
        return dict(
            h_ph=jnp.select([walks, tablet & (d.ticks(dur) > 0), tablet], [HP_OUT, HP_TABLET, HP_READY],
                            PH_NONE).astype(jnp.int32),
            h_place=d.human_place_of(spot, color),
            h_k=jnp.int32(0),
            h_timer=s.tick + d.ticks(dur),  # used by the tablet phase
            h_dwell=d.ticks(d.human_handle_s(ep.human.speed, key)),
            h_eta=jnp.where(act == task.H_NONE, INF, s.t + dur),
        )

    def follow_observation(self, s: EpisodeState, act, wrong, real_choice, adaptive):
        """(class, observed) of the human action ``act`` chosen in state ``s`` (SPEC §5).

        The robot learns from real choices only; whether an action counts
        (``estimator.follow_observed``) is the same rule the replay of the real
        sessions uses. H3 (removing a block) is no following action.
        """
        cls = estimator.follow_class(act == task.H_DO_ASSIGNED, act == task.H_ASSIGN, wrong, self.wrong_assign_class)
        leading = (act == task.H_DO_ASSIGNED) | (act == task.H_ASSIGN) | (act == task.H_DO) | (act == task.H_REJECT)
        cls = jnp.where(leading, cls, 0)
        seen = estimator.follow_observed(cls, self._pending_assignments(s))
        return cls, adaptive & real_choice & seen

    # ----------------------------------------------------------- next event
    def _next_event(self, ep: EpisodeParams, s: EpisodeState) -> EpisodeState:
        th = jnp.where(s.h_act != task.H_NONE, s.h_end, INF)
        tr = jnp.where(s.r_phase == R_BUSY, s.r_end, INF)
        t_new = jnp.minimum(th, tr)
        stuck = ~jnp.isfinite(t_new)
        t_new = jnp.where(stuck, s.t, t_new)
        human_first = (th <= tr) & ~stuck
        if self.light_tie_to_robot:
            # The light goes off as the robot ends an action at SA; a human waiting for it gives
            # way: the robot's next action (driving off through the zone) starts first.
            human_first = human_first & ~((th == tr) & s.h_at_light)
        robot_ev = ~human_first & jnp.isfinite(tr) & ~stuck
        dt = t_new - s.t
        h_idle = s.h_idle + jnp.where(s.h_act == task.H_NONE, dt, 0.0)
        r_idle = s.r_idle + jnp.where((s.r_phase == R_IDLE) | (s.r_phase == R_WAIT_FIRST), dt, 0.0)

        idx = jnp.arange(task.N_SPOTS)
        # Human event: an action at the shared area waits while the robot is there (red light).
        h_phys = task.human_walks(s.h_act)
        if self.physical:
            red = in_sa = jnp.bool_(False)  # the human waited at SA in the stepped phases (_physics)
        else:
            in_sa = (s.r_sa_start <= t_new) & (t_new < s.r_sa_end)
            red = (s.r_phase == R_BUSY) & (in_sa | ((s.r_pass_start <= t_new) & (t_new < s.r_pass_end)))
        light_off = jnp.where(in_sa, s.r_sa_end, s.r_pass_end)
        h_blocked = human_first & h_phys & red
        h_done = human_first & ~h_blocked
        place = h_done & ((s.h_act == task.H_DO) | (s.h_act == task.H_DO_ASSIGNED))
        hret = h_done & (s.h_act == task.H_RETURN)
        hs = jnp.maximum(s.h_spot, 0)
        # A placement is wrong when the color is, or when the human erred on top of a wrong block (sim2022).
        correct = (s.h_color == self.colors[hs]) & ~s.h_wrong
        at_h = idx == s.h_spot

        block = s.spot_block
        block = jnp.where(at_h & place, s.h_color, block)
        block = jnp.where(at_h & hret, -1, block)
        state = s.spot_state
        state = jnp.where(at_h & place, jnp.where(correct, task.PLACED_CORRECT, task.MISPLACED), state)
        state = jnp.where(at_h & hret, task.INITIAL, state)
        hc = jax.nn.one_hot(jnp.maximum(s.h_color, 0), task.N_COLORS, dtype=jnp.int32)
        human_stock = s.human_stock + jnp.where(hret, hc, 0)
        placed = s.placed.at[0].add(jnp.where(place & correct, hc, 0))
        seen_now = ep.adaptive & place & (s.h_act == task.H_DO) & (not self.error_at_selection)
        belief = estimator.update_error(self.est, s.belief, ~correct, seen_now)

        # Robot event: its physical action ends; it needs a plan.
        rs = jnp.maximum(s.r_spot, 0)
        at_r = idx == s.r_spot
        r_place = robot_ev & ((s.r_act == task.R_DO) | (s.r_act == task.R_DO_ASSIGNED))
        r_ret = robot_ev & (s.r_act == task.R_RETURN)
        returned = s.spot_block[rs]
        block = jnp.where(at_r & r_place, self.colors[rs], block)
        block = jnp.where(at_r & r_ret, -1, block)
        state = jnp.where(at_r & r_place, task.PLACED_CORRECT, state)
        state = jnp.where(at_r & r_ret, task.INITIAL, state)
        rc = jax.nn.one_hot(self.colors[rs], task.N_COLORS, dtype=jnp.int32)
        placed = placed.at[1].add(jnp.where(r_place, rc, 0))
        # A returned wrong block goes back to the human's side via the conveyor.
        human_stock = human_stock + jnp.where(
            r_ret, jax.nn.one_hot(jnp.maximum(returned, 0), task.N_COLORS, dtype=jnp.int32), 0
        )

        n = s.n._replace(
            wrong_placements=s.n.wrong_placements + (place & ~correct & (s.h_act == task.H_DO)),
            followed=s.n.followed + (place & (s.h_act == task.H_DO_ASSIGNED)),
            human_returns=s.n.human_returns + hret,
            robot_returns=s.n.robot_returns + r_ret,
            events=s.n.events + 1,
        )
        h_row = _row(s.h_start, t_new, AGENT_HUMAN, s.h_act, s.h_spot, s.h_color, s.h_wrong, jnp.nan, jnp.nan,
                     jnp.nan, jnp.nan)
        r_color = jnp.where(r_ret, returned, self.colors[rs])
        passes = tuple(jnp.where(jnp.isfinite(x), x, jnp.nan) for x in (s.r_pass_start, s.r_pass_end))
        r_row = _row(s.r_start, t_new, AGENT_ROBOT, s.r_act, s.r_spot, r_color, False, s.r_sa_start, s.r_sa_end,
                     *passes)
        log, n_log = _log_rows(s.log, s.n_log, jnp.stack([h_row, r_row]), jnp.stack([h_done, robot_ev]))
        r_phase = jnp.where(robot_ev, R_NEEDS_PLAN, s.r_phase)
        r_phase = jnp.where(h_done & (r_phase == R_IDLE), R_NEEDS_PLAN, r_phase)
        done = (state == task.PLACED_CORRECT).all()
        status = jnp.select(
            [done, t_new > self.timeout, stuck | (n.events >= self.max_events)],
            [task.DONE, task.TIMEOUT, task.STUCK],
            task.RUNNING,
        )
        phys = {}
        if self.physical:
            # Red-light check of the rule itself: where was the busy robot when the human
            # placed or removed a block?
            busy = s.r_phase == R_BUSY
            phys = dict(
                h_ph=jnp.where(h_done, PH_NONE, s.h_ph),
                r_ph=jnp.where(robot_ev, PH_NONE, s.r_ph),
                red_margin=jnp.where((place | hret) & busy, jnp.minimum(s.red_margin, s.h_robot_dist), s.red_margin),
            )
        return s._replace(
            **phys,
            t=t_new,
            status=jnp.int32(status),
            spot_state=state,
            spot_block=block,
            human_stock=human_stock,
            h_act=jnp.where(h_done, task.H_NONE, s.h_act),
            h_spot=jnp.where(h_done, -1, s.h_spot),
            h_end=jnp.where(h_blocked, light_off, jnp.where(h_done, INF, s.h_end)),
            h_at_light=jnp.where(h_blocked, True, jnp.where(h_done, False, s.h_at_light)),
            h_eta=jnp.where(h_done, INF, s.h_eta),
            h_waiting=jnp.where(h_done | robot_ev, False, s.h_waiting),
            h_red_wait=s.h_red_wait + jnp.where(h_blocked, light_off - t_new, 0.0),
            r_phase=r_phase,
            r_act=jnp.where(robot_ev, task.R_NONE, s.r_act),
            r_spot=jnp.where(robot_ev, -1, s.r_spot),
            r_end=jnp.where(robot_ev, INF, s.r_end),
            r_sa_start=jnp.where(robot_ev, INF, s.r_sa_start),
            r_sa_end=jnp.where(robot_ev, INF, s.r_sa_end),
            r_pass_start=jnp.where(robot_ev, INF, s.r_pass_start),
            r_pass_end=jnp.where(robot_ev, INF, s.r_pass_end),
            belief=belief,
            n=n,
            placed=placed,
            h_idle=h_idle,
            r_idle=r_idle,
            log=log,
            n_log=n_log,
        )

    # -------------------------------------------------------- physics (mjx)
    def _physics(self, ep: EpisodeParams, s: EpisodeState) -> EpisodeState:
        """Advance one episode's agents: one control period if one walks, else to the next dwell end.

        Then apply what happened: arrivals start dwells, ended dwells start
        legs, a human back at SA places or removes unless the busy robot is
        inside its SA zone (then it waits, re-checking every period; if both got
        there in the same period, whoever crossed first inside it), and an
        action whose phases are over is marked due (``h_end`` / ``r_end`` =
        t) for ``_next_event``.
        """
        d = self.dyn
        busy = s.r_phase == R_BUSY
        h_walk = (s.h_ph == HP_OUT) | (s.h_ph == HP_BACK)
        r_walk = busy & ((s.r_ph == RP_OUT) | (s.r_ph == RP_BACK))
        moving = h_walk | r_walk
        h_timed = (s.h_ph == HP_TABLET) | (s.h_ph == HP_HANDLE)
        r_timed = busy & ((s.r_ph == RP_PRE) | (s.r_ph == RP_AWAY) | (s.r_ph == RP_POST))
        nxt = jnp.minimum(jnp.where(h_timed, s.h_timer, NO_TICK), jnp.where(r_timed, s.r_timer, NO_TICK))
        skip_to = jnp.where(nxt == NO_TICK, s.tick, jnp.maximum(nxt, s.tick))
        tick = jnp.where(moving, s.tick + 1, skip_to)
        t_new = d.time_of(tick)
        dt = t_new - s.t

        walk = jnp.stack([h_walk, r_walk])
        place = jnp.stack([s.h_place, s.r_place])
        leg = jnp.stack([jnp.where(s.h_ph == HP_BACK, 1, 0), jnp.where(s.r_ph == RP_BACK, 1, 0)])
        cap = jnp.stack([d.human_cap(ep.human.speed), d.robot_cap()])
        qpos1, qvel1, k1, arrived, speed, frac = d.control_step(s.qpos, s.qvel, walk, place, leg,
                                                          jnp.stack([s.h_k, s.r_k]), cap)
        qpos = jnp.where(moving, qpos1, s.qpos)
        qvel = jnp.where(moving, d.stop(qvel1, arrived), s.qvel)
        arrived = arrived & moving
        moved = jnp.linalg.norm((qpos - s.qpos)[d.qpos_adr], axis=-1)

        # Human.
        h_ph = s.h_ph
        h_timer = s.h_timer
        h_out_arr = (h_ph == HP_OUT) & arrived[0]
        h_ph = jnp.where(h_out_arr, jnp.where(s.h_dwell > 0, HP_HANDLE, HP_BACK), h_ph)  # no dwell: turn back
        h_timer = jnp.where(h_out_arr, tick + s.h_dwell, h_timer)
        h_back_arr = (s.h_ph == HP_BACK) & arrived[0]
        h_ph = jnp.where(h_back_arr, HP_AT_SA, h_ph)
        h_due = (h_ph == s.h_ph) & h_timed & (s.h_timer <= tick)
        h_ph = jnp.where(h_due & (s.h_ph == HP_HANDLE), HP_BACK, h_ph)
        h_ph = jnp.where(h_due & (s.h_ph == HP_TABLET), HP_READY, h_ph)
        r0, r1 = d.robot_sa_distance(s.qpos), d.robot_sa_distance(qpos)
        in0, in1 = r0 < d.zone, r1 < d.zone  # the robot inside its red-light zone
        # The human reached SA and the robot entered its zone in the same period: whoever
        # crossed first, by the crossing times inside the period, has the shared area.
        h_first = h_back_arr & busy & ~in0 & in1 & (frac[0] < d.zone_entry_fraction(r0, r1))
        go = (h_ph == HP_AT_SA) & (~(busy & in1) | h_first)
        h_ph = jnp.where(go, HP_READY, h_ph)
        h_robot_dist = jnp.where(go, jnp.where(h_first, r0 + frac[0] * (r1 - r0), r1), s.h_robot_dist)
        h_k = jnp.where(h_out_arr | (h_due & (s.h_ph == HP_HANDLE)), 0, jnp.where(h_walk, k1[0], s.h_k))

        # Robot.
        ret = s.r_act == task.R_RETURN
        r_ph = s.r_ph
        r_timer = s.r_timer
        r_out_arr = (r_ph == RP_OUT) & arrived[1]
        r_back_arr = (r_ph == RP_BACK) & arrived[1]
        r_ph = jnp.where(r_out_arr, RP_AWAY, r_ph)
        r_timer = jnp.where(r_out_arr, tick + s.r_dwell, r_timer)
        r_ph = jnp.where(r_back_arr, jnp.where(ret | (s.r_end_tick <= tick), RP_READY, RP_POST), r_ph)
        # Placing at SA ends at the action's nominal end (the dwell absorbs the stepped travel's deviation).
        r_timer = jnp.where(r_back_arr, jnp.maximum(s.r_end_tick, tick), r_timer)
        r_due = (r_ph == s.r_ph) & r_timed & (s.r_timer <= tick)
        r_ph = jnp.where(r_due & (s.r_ph == RP_PRE), RP_OUT, r_ph)
        r_ph = jnp.where(r_due & (s.r_ph == RP_AWAY), RP_BACK, r_ph)
        r_ph = jnp.where(r_due & (s.r_ph == RP_POST), RP_READY, r_ph)
        r_k = jnp.where(r_out_arr | r_due, 0, jnp.where(r_walk, k1[1], s.r_k))
        r_ready = busy & (r_ph == RP_READY) & (s.r_ph != RP_READY)
        # The robot's stays in its SA zone, from its simulated position.
        leave = busy & in0 & ~in1
        enter = busy & ~in0 & in1
        r_sa_end = jnp.where(leave & ret, t_new, s.r_sa_end)
        r_pass_end = jnp.where(leave & ~ret, t_new, s.r_pass_end)
        r_sa_start = jnp.where(enter & ~ret, t_new, s.r_sa_start)
        r_pass_start = jnp.where(enter & ret, t_new, s.r_pass_start)
        r_sa_end = jnp.where(r_ready & ~ret, t_new, r_sa_end)
        r_pass_end = jnp.where(r_ready & ret, t_new, r_pass_end)

        speed = jnp.where(moving, speed, 0.0)
        clear = d.clearance(qpos)
        return s._replace(
            t=t_new,
            tick=tick,
            status=jnp.where(t_new > self.timeout, task.TIMEOUT, s.status).astype(jnp.int32),
            qpos=qpos,
            qvel=qvel,
            h_ph=h_ph.astype(jnp.int32),
            h_k=h_k.astype(jnp.int32),
            h_timer=h_timer,
            h_robot_dist=h_robot_dist,
            h_end=jnp.where(h_ph == HP_READY, t_new, s.h_end),
            r_ph=r_ph.astype(jnp.int32),
            r_k=r_k.astype(jnp.int32),
            r_timer=r_timer,
            r_end=jnp.where(r_ready, t_new, s.r_end),
            r_sa_start=r_sa_start,
            r_sa_end=r_sa_end,
            r_pass_start=r_pass_start,
            r_pass_end=r_pass_end,
            h_idle=s.h_idle + jnp.where(s.h_act == task.H_NONE, dt, 0.0),
            r_idle=s.r_idle + jnp.where((s.r_phase == R_IDLE) | (s.r_phase == R_WAIT_FIRST), dt, 0.0),
            h_red_wait=s.h_red_wait + jnp.where(s.h_ph == HP_AT_SA, dt, 0.0),
            h_travel=s.h_travel + moved[0],
            r_travel=s.r_travel + moved[1],
            min_clear=jnp.minimum(s.min_clear, clear),
            h_vmax=jnp.maximum(s.h_vmax, speed[0]),
            r_vmax=jnp.maximum(s.r_vmax, speed[1]),
            n_steps=s.n_steps + moving,
            n_skips=s.n_skips + (~moving & (tick > s.tick)),
        )

    def _kind(self, s: EpisodeState) -> jax.Array:
        """What an episode does this iteration (mjx): 0 human decision, 1 event, 2 physics."""
        decide = (s.h_act == task.H_NONE) & ~s.h_waiting
        th = jnp.where(s.h_act != task.H_NONE, s.h_end, INF)
        tr = jnp.where(s.r_phase == R_BUSY, s.r_end, INF)
        due = jnp.minimum(th, tr) <= s.t
        # Nothing in progress: the event step ends the episode as stuck.
        idle = (s.h_ph == PH_NONE) & ~((s.r_phase == R_BUSY) & (s.r_ph != PH_NONE))
        return jnp.where(decide, 0, jnp.where(due | idle, 1, 2))

    def _advance_batch(self, ep: EpisodeParams, s: EpisodeState) -> EpisodeState:
        """The mjx round loop over the whole batch.

        Each episode repeatedly does one of: a human decision, an event (an
        action ends), or physics (one control period, or a skip to the end of
        the next dwell), as ``_kind`` says. An outer iteration is a burst of
        up to ``steps_per_iteration`` physics operations (for the episodes
        that need physics; the others wait, masked), then one decision pass
        and one event pass for the episodes that need them. Each pass runs
        only if some episode of the batch needs it (a batch-level
        ``lax.cond`` or loop condition: a real branch); inside a pass every
        episode computes it and those that did not ask keep their state. The
        sequence of operations of an episode, and so its result, does not
        depend on the burst length or the batch.
        """
        kind = jax.vmap(self._kind)
        burst = self.steps_per_iteration
        physics, decide, event = (jax.vmap(f) for f in (self._physics, self._human_decides, self._next_event))

        def active(s):
            return (s.status == task.RUNNING) & (s.r_phase != R_NEEDS_PLAN)

        def needs(s, k):
            return active(s) & (kind(s) == k)

        def masked(fn, k):
            def run(s):
                m = needs(s, k)
                return jax.lax.cond(m.any(), lambda s: _tree_where(m, fn(ep, s), s), lambda s: s, s)
            return run

        def burst_cond(c):
            j, s = c
            return (j < burst) & needs(s, 2).any()

        def burst_body(c):
            j, s = c
            m = needs(s, 2)
            return j + 1, _tree_where(m, physics(ep, s), s)

        def body(s):
            _, s = jax.lax.while_loop(burst_cond, burst_body, (jnp.int32(0), s))
            s = masked(decide, 0)(s)
            return masked(event, 1)(s)

        return jax.lax.while_loop(lambda s: active(s).any(), body, s)

    def _step(self, ep, s):
        decide = (s.h_act == task.H_NONE) & ~s.h_waiting
        return jax.lax.cond(decide, self._human_decides, self._next_event, ep, s)

    def _advance_one(self, ep: EpisodeParams, s: EpisodeState) -> EpisodeState:
        def cond(s):
            return (s.status == task.RUNNING) & (s.r_phase != R_NEEDS_PLAN)

        return jax.lax.while_loop(cond, lambda s: self._step(ep, s), s)

    # ------------------------------------------------------------ host view
    def beliefs_used(self, view) -> tuple[np.ndarray, np.ndarray]:
        """(p_f, p_e) the planner uses, computed on the host in float64."""
        grid_f = np.asarray(self.est.grid_f, np.float64)
        grid_e = np.asarray(self.est.grid_e, np.float64)
        p_f = np.asarray(view.b_f, np.float64) @ grid_f
        p_e = np.asarray(view.b_e, np.float64) @ grid_e
        adaptive = np.asarray(view.adaptive)
        return (
            np.where(adaptive, p_f, np.asarray(view.fixed_p_f, np.float64)),
            np.where(adaptive, p_e, np.asarray(view.fixed_p_e, np.float64)),
        )

    def _view(self, ep: EpisodeParams, s: EpisodeState) -> DecisionView:
        hs = self._human_busy_spot(s)
        end = s.h_eta  # the nominal end: neither the transients nor a red-light wait are the planner's
        remaining = jnp.where(s.h_act != task.H_NONE, jnp.maximum(end - s.t, 0.0), 0.0)
        return DecisionView(
            pending=(s.status == task.RUNNING) & (s.r_phase == R_NEEDS_PLAN),
            spot_state=s.spot_state,
            human_spot=hs,
            human_remaining=remaining,
            robot_can=(s.human_stock if self.shared_stock else s.robot_stock)[self.colors] > 0,
            human_can=s.human_stock[self.colors] > 0,
            b_f=s.belief.b_f,
            b_e=s.belief.b_e,
            adaptive=ep.adaptive,
            fixed_p_f=ep.fixed_p_f,
            fixed_p_e=ep.fixed_p_e,
        )

    # ------------------------------------------------------------ write-back
    def _apply_plan(self, ep, s, has, reject, assign, action, spot, p_f, p_e):
        """Apply one plan (R6s, R2s, then the first physical action) to a pending episode.

        ``p_f``, ``p_e`` are the beliefs the planner used, kept in the trajectory.
        """
        key, k_dur = jax.random.split(s.key)
        idx = jnp.arange(task.N_SPOTS)
        reject = has & reject & (s.spot_state == task.ASSIGNED_ROBOT_WRONG)
        assign = has & assign & (s.spot_block < 0)
        state = jnp.where(reject, task.INITIAL, s.spot_state)
        state = jnp.where(assign, task.ASSIGNED_HUMAN, state)
        action = jnp.where(has, action, task.R_NONE)
        sp = jnp.maximum(spot, 0)
        physical = action != task.R_NONE
        n_assigned = s.n.assigned_to_human + assign.sum()

        dur, sa0, sa1, pass0, pass1 = self.dyn.robot_timing(action, spot, k_dur)
        if self.plan_time > 0:
            # Planning in simulated time (an option, SPEC §11.2): the robot stands at home first;
            # a red-light interval that starts with the action starts with the planning.
            d = jnp.float32(self.plan_time)
            dur = dur + d
            sa0, pass0 = (jnp.where(x == 0, 0.0, x + d) for x in (sa0, pass0))
            sa1, pass1 = sa1 + d, pass1 + d
        places = (action == task.R_DO) | (action == task.R_DO_ASSIGNED)
        # Doing a spot it had assigned to the human cancels that assignment (R5).
        took_back = places & (s.spot_state[sp] == task.ASSIGNED_HUMAN)
        state = jnp.where((idx == sp) & took_back, task.INITIAL, state)
        taken = jnp.where(places, jax.nn.one_hot(self.colors[sp], task.N_COLORS, dtype=jnp.int32), 0)
        # One shared table (sim2022): the robot takes from the human's stock.
        robot_stock = s.robot_stock if self.shared_stock else s.robot_stock - taken
        human_stock = s.human_stock - taken if self.shared_stock else s.human_stock
        k = jnp.minimum(s.n.decisions, self.n_traj - 1)
        in_range = has & (s.n.decisions < self.n_traj)
        n = s.n._replace(
            robot_rejects=s.n.robot_rejects + reject.sum(),
            assigned_to_human=n_assigned,
            human_by_robot=s.n.human_by_robot + took_back,
            decisions=s.n.decisions + has,
        )
        new_phase = jnp.where(physical, R_BUSY, R_IDLE)
        instant = jnp.stack(
            [
                jnp.full(task.N_SPOTS, s.t),
                jnp.full(task.N_SPOTS, s.t),
                jnp.full(task.N_SPOTS, AGENT_ROBOT, jnp.float32),
                jnp.where(reject, R_REJECT, R_ASSIGN).astype(jnp.float32),
                idx.astype(jnp.float32),
                self.colors.astype(jnp.float32),
                jnp.zeros(task.N_SPOTS),
                jnp.full(task.N_SPOTS, jnp.nan),
                jnp.full(task.N_SPOTS, jnp.nan),
                jnp.full(task.N_SPOTS, jnp.nan),
                jnp.full(task.N_SPOTS, jnp.nan),
            ],
            axis=1,
        )
        log, n_log = _log_rows(s.log, s.n_log, instant, reject | assign)
        start = has & physical
        if self.physical:
            place, d_nominal, away, sa = self.dyn.robot_plan(action, spot, k_dur)
            ret = action == task.R_RETURN
            r_ticks = self.dyn.ticks(sa)
            phys = dict(
                r_ph=jnp.where(start, jnp.where(ret & (r_ticks > 0), RP_PRE, RP_OUT), s.r_ph).astype(jnp.int32),
                r_place=jnp.where(start, place, s.r_place).astype(jnp.int32),
                r_k=jnp.where(start, 0, s.r_k).astype(jnp.int32),
                r_timer=jnp.where(start, s.tick + r_ticks, s.r_timer),
                r_dwell=jnp.where(start, self.dyn.ticks(away), s.r_dwell),
                r_sa_ticks=jnp.where(start, r_ticks, s.r_sa_ticks),
                r_end_tick=jnp.where(start, s.tick + self.dyn.ticks(d_nominal), s.r_end_tick),
                r_pass_start=jnp.where(start, jnp.where(ret, INF, s.t), s.r_pass_start),
                r_pass_end=jnp.where(start, INF, s.r_pass_end),
            )
            r_end = jnp.where(start, INF, s.r_end)
            sa_start = jnp.where(start, jnp.where(ret, s.t, INF), s.r_sa_start)
            sa_end = jnp.where(start, INF, s.r_sa_end)
            r_travel = s.r_travel  # measured step by step
        else:
            phys = dict(
                r_pass_start=jnp.where(start, s.t + pass0, s.r_pass_start),
                r_pass_end=jnp.where(start, s.t + pass1, s.r_pass_end),
            )
            r_end = jnp.where(start, s.t + dur, s.r_end)
            sa_start = jnp.where(start, s.t + sa0, s.r_sa_start)
            sa_end = jnp.where(start, s.t + sa1, s.r_sa_end)
            r_travel = s.r_travel + jnp.where(has, self.dyn.robot_travel(action, spot), 0.0)
        return s._replace(
            **phys,
            key=jnp.where(has, key, s.key),
            spot_state=state,
            robot_stock=robot_stock,
            human_stock=human_stock,
            r_phase=jnp.where(has, new_phase, s.r_phase),
            r_act=jnp.where(has, action, s.r_act),
            r_spot=jnp.where(has & physical, spot, s.r_spot),
            r_end=r_end,
            r_start=jnp.where(has & physical, s.t, s.r_start),
            log=log,
            n_log=n_log,
            r_sa_start=sa_start,
            r_sa_end=sa_end,
            h_waiting=jnp.where(has, False, s.h_waiting),
            n=n,
            r_travel=r_travel,
            traj_t=s.traj_t.at[k].set(jnp.where(in_range, s.t, s.traj_t[k])),
            traj_pf=s.traj_pf.at[k].set(jnp.where(in_range, p_f, s.traj_pf[k])),
            traj_pe=s.traj_pe.at[k].set(jnp.where(in_range, p_e, s.traj_pe[k])),
            traj_assigned=s.traj_assigned.at[k].set(jnp.where(in_range, n_assigned, s.traj_assigned[k])),
        )


def _row(*values):
    return jnp.stack([jnp.asarray(v, jnp.float32) for v in values])


def _tree_where(mask, new, old):
    """Per-episode select over a batched pytree: ``new`` where ``mask`` (B,), else ``old``."""
    def sel(x, y):
        return jnp.where(mask.reshape(mask.shape + (1,) * (x.ndim - 1)), x, y)

    return jax.tree.map(sel, new, old)


def _log_rows(log, n_log, rows, mask):
    """Append the masked rows to the action log (dropped once it is full)."""
    pos = n_log + jnp.cumsum(mask) - 1
    pos = jnp.where(mask & (pos < log.shape[0]), pos, log.shape[0])  # out of range: dropped
    log = log.at[pos].set(rows.astype(log.dtype), mode="drop")
    return log, n_log + mask.sum()


def stack_plans(plans, pending_idx: np.ndarray, batch: int, p_f: np.ndarray, p_e: np.ndarray):
    """Dense (B, ...) arrays of the plans for the pending episodes, and the beliefs used."""
    has = np.zeros(batch, bool)
    reject = np.zeros((batch, task.N_SPOTS), bool)
    assign = np.zeros((batch, task.N_SPOTS), bool)
    action = np.zeros(batch, np.int32)
    spot = np.full(batch, -1, np.int32)
    for i, p in zip(pending_idx, plans):
        has[i] = True
        reject[i] = p.reject
        assign[i] = p.assign
        action[i] = p.action
        spot[i] = p.spot
    return has, reject, assign, action, spot, p_f.astype(np.float32), p_e.astype(np.float32)
