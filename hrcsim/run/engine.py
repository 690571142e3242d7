"""The episode engine: a batch of collaborations advanced in rounds (the paper's algorithm, §III-D).

Each round, one jitted ``advance`` runs every unfinished episode forward,
event by event, until it waits for a robot decision (or ends). The host then
reads the pending decisions in one transfer, plans them with CP-SAT, and one
jitted ``apply_plans`` writes the plans back. Per-episode logic is written
for a single episode and vmapped; invalid moves are masked, never branched.

The engine owns the task (choices, spot states, stocks, beliefs, the log);
the dynamics backend (``hrcsim.dynamics.base.Dynamics``) owns how actions
unfold in time and its own part of the state (``EpisodeState.phys``), and
drives the round: the engine hands it its decide and event steps.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from hrcsim import validate
from hrcsim.dynamics import base as dyn_base
from hrcsim.model import estimator, human, task
from hrcsim.model import state as state_lib
# The episode's pytrees and the log layout live in the model wing; re-exported for the engine's users.
from hrcsim.model.state import (  # noqa: F401
    AGENT_HUMAN, AGENT_ROBOT, INF, LOG_COLUMNS, LOG_FIELDS, R_ASSIGN, R_BUSY, R_IDLE, R_NEEDS_PLAN, R_REJECT,
    R_WAIT_FIRST, Counters, DecisionView, EpisodeParams, EpisodeState,
)


class Engine:
    """Static, host-side description of a run; builds the jitted round functions.

    ``dynamics``: the backend (``hrcsim.dynamics.make``); every option only one
    backend supports is checked when that backend is built.
    """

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
            cascade=bool(human_cfg.cascade),
            take_back=bool(human_cfg.take_back),
        )
        policy = str(human_cfg.policy)
        if policy not in validate.HUMAN_POLICIES:
            raise ValueError(f"human.policy={policy!r}: allowed: {list(validate.HUMAN_POLICIES)}")
        self.policy = policy
        self.wrong_assign_class = {"assign": task.F_ASSIGN, "other": task.F_OTHER}[
            str(est_cfg.wrong_assign_class)]
        self.error_at_selection = str(est_cfg.error_observed_at) == "selection"
        self.robot_pending_check = str(est_cfg.pending_check) == "robot"
        self.waits_first = True if robot_cfg is None else bool(robot_cfg.waits_for_first_action)
        # The study robot's code: its first plan waits through the human's assignments to it.
        self.first_plan_own = str(robot_cfg.first_plan_after) == "own_move"
        self.shared_stock = bool(scenario.shared_stock)
        self.release_on_selection = bool(scenario.release_on_selection)
        # The 2022 code: a correction is finished when selected; its spot is free from the return's start.
        self.release_correction = bool(scenario.release_correction_on_start)
        # (round function, batch, devices) already run once: a run's timing counts only the
        # first call of each as compilation, also when a sweep's later cells reuse the engine.
        self.first_calls: set[tuple] = set()
        self.steps = dyn_base.EpisodeSteps(decide=self._human_decides, event=self._next_event,
                                           timeout_s=self.timeout)
        self.advance = jax.jit(self._advance)
        self.apply_plans = jax.jit(jax.vmap(self._apply_plan))
        self.view = jax.jit(jax.vmap(self._view))
        self.init = jax.jit(jax.vmap(self._init))

    # ------------------------------------------------------------------ init
    def _init(self, ep: EpisodeParams) -> EpisodeState:
        z = jnp.int32(0)
        zf = jnp.float32(0.0)
        d = self.n_traj
        return EpisodeState(
            t=ep.human.start_s.astype(jnp.float32),  # the human's first decision (0 but for a start delay)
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
            h_eta=INF,
            h_waiting=jnp.bool_(False),
            h_free=ep.human.start_s.astype(jnp.float32),
            h_ready=jnp.float32(-INF),
            h_own=jnp.bool_(False),
            p_follow=ep.human.p_follow.astype(jnp.float32),
            p_error=ep.human.p_error.astype(jnp.float32),
            t_drift=INF,
            r_phase=jnp.int32(R_WAIT_FIRST if self.waits_first else R_NEEDS_PLAN),
            r_act=z,
            r_spot=jnp.int32(-1),
            r_seen_pending=jnp.bool_(False),
            r_carry=jnp.int32(-1),
            r_end=INF,
            r_start=zf,
            r_sa_start=INF,
            r_sa_end=INF,
            r_pass_start=INF,
            r_pass_end=INF,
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
            traj_true_pf=jnp.full(d, jnp.nan, jnp.float32),
            traj_true_pe=jnp.full(d, jnp.nan, jnp.float32),
            log=jnp.full((self.n_log, LOG_FIELDS), jnp.nan, jnp.float32),
            n_log=z,
            phys=self.dyn.init_state(),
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
        robot_busy = self._robot_busy_spot(s)
        if self.release_correction:  # a spot the robot clears (R3) is free: it places nothing there
            robot_busy = jnp.where(s.r_act == task.R_RETURN, -1, robot_busy)
        busy = (idx == robot_busy) | (idx == self._human_busy_spot(s))
        pred = jnp.maximum(self.pred, 0)
        pred_ok = (self.pred < 0) | (s.spot_block[pred] >= 0)
        if self.release_on_selection:  # The 2022 code's precedence: a started predecessor counts as done
            pred_ok = pred_ok | ((self.pred >= 0) & (self.pred == robot_busy))
        return (s.spot_block < 0) & ~busy & pred_ok

    def _pending_to_human(self, spot_state, spot_block, taking=None):
        """Whether a spot assigned to the human waits for it (``taking``: the spot it has in hand, which the
        2022 human removes from the robot's list when it chooses it)."""
        pending = (spot_state == task.ASSIGNED_HUMAN) & (spot_block < 0)
        if taking is not None:
            pending = pending & (jnp.arange(task.N_SPOTS) != taking)
        return pending.any()

    def _pending_assignments(self, s):
        """Whether assignments are pending for the learnability check (``estimator.pending_check``): to the
        robot now, and to the human now (action) or as the robot last saw them (robot)."""
        to_robot = (s.spot_state == task.ASSIGNED_ROBOT_CORRECT) | (s.spot_state == task.ASSIGNED_ROBOT_WRONG)
        to_human = s.r_seen_pending if self.robot_pending_check else self._pending_to_human(s.spot_state, s.spot_block)
        return to_human | to_robot.any()

    # ------------------------------------------------------- human decision
    def _human_decides(self, ep: EpisodeParams, s: EpisodeState) -> EpisodeState:
        key, k_choice, k_dur = jax.random.split(s.key, 3)
        hp = ep.human
        frac = (s.spot_state == task.PLACED_CORRECT).mean()
        drift_now = jnp.isinf(s.t_drift) & (frac >= hp.drift_at)
        # A step: the drift values from its time on. A gradual change (drift_to > drift_at): linear in the
        # fraction placed correctly, from the human's own values at drift_at to the drift values at drift_to.
        gradual = hp.drift_to > hp.drift_at
        w = human.drift_weight(frac, hp.drift_at, hp.drift_to)
        p_follow = jnp.where(gradual, hp.p_follow + (hp.p_follow_after - hp.p_follow) * w,
                             jnp.where(drift_now, hp.p_follow_after, s.p_follow))
        p_error = jnp.where(gradual, hp.p_error + (hp.p_error_after - hp.p_error) * w,
                            jnp.where(drift_now, hp.p_error_after, s.p_error))

        available = self._available(s)
        idx = jnp.arange(task.N_SPOTS)
        if self.policy == "sim2022":
            pred_wrong = (self.pred >= 0) & (s.spot_state[jnp.maximum(self.pred, 0)] == task.MISPLACED)
            ch = human.decide_sim2022(self.consts, p_follow, p_error, hp.p_assign, k_choice, s.spot_state,
                                      available, s.human_stock, pred_wrong)
        else:
            misplaced_free = (s.spot_state == task.MISPLACED) & (idx != self._robot_busy_spot(s))
            ch = human.decide(self.consts, p_follow, p_error, hp.p_assign, k_choice, s.spot_state, available,
                              s.human_stock, misplaced_free, s.h_own)
        act, spot = ch.act, ch.spot
        # Decision latency: an own placement chosen sooner than think_s after the previous action's
        # end is not taken yet; the human thinks until then, free (no spot), and then decides again
        # with the same draws on the state of that time, as a leader (``human.decide`` own_only).
        think_end = s.h_free + hp.think_s.astype(jnp.float32)
        thinks = (act == task.H_DO) & (s.t < think_end)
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

        phys, start = self.dyn.human_starts(ep, s, act, spot, color, k_dur)
        wake = ~none & ((s.r_phase == R_WAIT_FIRST) | (s.r_phase == R_IDLE))
        if self.first_plan_own:  # an assignment does not start the first plan; anything else does (waiting too)
            wake = jnp.where(s.r_phase == R_WAIT_FIRST, act != task.H_ASSIGN, wake)
        n = s.n._replace(
            assigned_to_robot=s.n.assigned_to_robot + (act == task.H_ASSIGN),
            wrong_assignments=s.n.wrong_assignments + ((act == task.H_ASSIGN) & ch.wrong),
            human_rejects=s.n.human_rejects + (act == task.H_REJECT),
        )
        decided = s._replace(
            key=key,
            spot_state=state,
            human_stock=stock,
            h_act=act,
            h_spot=spot,
            h_color=color,
            h_wrong=ch.wrong,
            h_end=jnp.where(none, INF, start.end),
            h_start=s.t,
            h_eta=jnp.where(none, INF, s.t + start.told_s),
            h_waiting=none,
            p_follow=p_follow,
            p_error=p_error,
            t_drift=jnp.where(drift_now, s.t, s.t_drift),
            r_phase=jnp.where(wake, R_NEEDS_PLAN, s.r_phase),
            belief=belief,
            n=n,
            h_travel=s.h_travel + start.travel_m,
            phys=phys,
            h_own=jnp.bool_(False),
        )
        thinking = s._replace(h_ready=think_end, h_own=jnp.bool_(True))  # nothing else changes; the key is kept
        return jax.tree_util.tree_map(lambda a, b: jnp.where(thinks, a, b), thinking, decided)

    def follow_observation(self, s: EpisodeState, act, wrong, real_choice, adaptive):
        """(class, observed) of the human action ``act`` chosen in state ``s`` (the paper's belief updates, §IV-B).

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
        """The due action that ends first completes (the human's on a tie, unless the backend says it
        yields); a human action at the shared area waits while the red light is on; or the episode ends."""
        th, tr = state_lib.action_ends(s)
        t_new = jnp.minimum(th, tr)
        stuck = ~jnp.isfinite(t_new)
        t_new = jnp.where(stuck, s.t, t_new)
        human_first = (th <= tr) & ~stuck & ~self.dyn.human_yields(s, th, tr)
        thought = human_first & (s.h_act == task.H_NONE)  # a think's end: the human decides next
        robot_ev = ~human_first & jnp.isfinite(tr) & ~stuck
        dt = t_new - s.t
        h_idle = s.h_idle + jnp.where(s.h_act == task.H_NONE, dt, 0.0)
        r_idle = s.r_idle + jnp.where((s.r_phase == R_IDLE) | (s.r_phase == R_WAIT_FIRST), dt, 0.0)

        idx = jnp.arange(task.N_SPOTS)
        # Human event: an action at the shared area waits while the robot is there (red light).
        h_phys = task.human_walks(s.h_act)
        red, light_off = self.dyn.red_light(s, t_new)
        h_blocked = human_first & h_phys & red
        h_done = human_first & ~h_blocked & ~thought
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
        block = jnp.where(at_r & r_place, self.colors[rs], block)
        state = jnp.where(at_r & r_place, task.PLACED_CORRECT, state)
        if self.release_correction:
            # The spot was freed when the return started (``_apply_plan``); whatever the human has put
            # there since stands. The robot brings back the wrong block it went for.
            returned = s.r_carry
        else:
            returned = s.spot_block[rs]
            block = jnp.where(at_r & r_ret, -1, block)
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
        if self.release_correction:  # the task ends once the robot has brought back the last wrong block
            done = done & ~((s.r_phase == R_BUSY) & (s.r_act == task.R_RETURN) & ~robot_ev)
        status = jnp.select(
            [done, t_new > self.timeout, stuck | (n.events >= self.max_events)],
            [task.DONE, task.TIMEOUT, task.STUCK],
            task.RUNNING,
        )
        outcome = dyn_base.EventOutcome(human_done=h_done, human_held=h_blocked, human_used_sa=place | hret,
                                        robot_done=robot_ev)
        return s._replace(
            phys=self.dyn.after_event(s, outcome),
            t=t_new,
            status=jnp.int32(status),
            spot_state=state,
            spot_block=block,
            human_stock=human_stock,
            h_act=jnp.where(h_done, task.H_NONE, s.h_act),
            h_spot=jnp.where(h_done, -1, s.h_spot),
            h_end=jnp.where(h_blocked, light_off, jnp.where(h_done, INF, s.h_end)),
            h_eta=jnp.where(h_done, INF, s.h_eta),
            h_free=jnp.where(h_done, t_new, s.h_free),
            h_waiting=jnp.where(h_done | robot_ev, False, s.h_waiting),
            h_red_wait=s.h_red_wait + jnp.where(h_blocked, light_off - t_new, 0.0),
            r_phase=r_phase,
            r_act=jnp.where(robot_ev, task.R_NONE, s.r_act),
            r_spot=jnp.where(robot_ev, -1, s.r_spot),
            r_carry=jnp.where(robot_ev, -1, s.r_carry),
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

    # ------------------------------------------------------------- rounds
    def _advance(self, ep: EpisodeParams, s: EpisodeState) -> EpisodeState:
        """One round over the batch: the backend's loop of the engine's steps (``Dynamics.round_loop``)."""
        return self.dyn.round_loop(self.steps, ep, s)

    # ------------------------------------------------------------ host view
    def beliefs_used(self, view) -> tuple[np.ndarray, np.ndarray]:
        """(p_f, p_e) the planner uses: the belief means in float64, the planner's fixed values, or
        (oracle) the human's true current values."""
        p_f, p_e = estimator.host_means(self.est, view.b_f, view.b_e)
        adaptive, oracle = np.asarray(view.adaptive), np.asarray(view.oracle)
        return (
            np.where(oracle, _configured(view.p_follow), np.where(adaptive, p_f, _configured(view.fixed_p_f))),
            np.where(oracle, _configured(view.p_error), np.where(adaptive, p_e, _configured(view.fixed_p_e))),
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
            oracle=ep.oracle,
            p_follow=s.p_follow,
            p_error=s.p_error,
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
        def instant(act):
            return jnp.stack(
                [
                    jnp.full(task.N_SPOTS, s.t),
                    jnp.full(task.N_SPOTS, s.t),
                    jnp.full(task.N_SPOTS, AGENT_ROBOT, jnp.float32),
                    jnp.full(task.N_SPOTS, act, jnp.float32),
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

        # Rejects first, then assignments: a spot rejected and assigned to the human in one plan logs both.
        rows = jnp.concatenate([instant(R_REJECT), instant(R_ASSIGN)])
        log, n_log = _log_rows(s.log, s.n_log, rows, jnp.concatenate([reject, assign]))
        start = has & physical
        ret_start = start & (action == task.R_RETURN)
        if self.release_correction:  # The 2022 code: the correction counts as done once selected
            spot_block = jnp.where((idx == sp) & ret_start, -1, s.spot_block)
            state = jnp.where((idx == sp) & ret_start, task.INITIAL, state)
        else:
            spot_block = s.spot_block
        phys, r = self.dyn.robot_starts(ep, s, action, spot, k_dur)
        phys = jax.tree.map(lambda new, old: jnp.where(start, new, old), phys, s.phys)
        return s._replace(
            phys=phys,
            key=jnp.where(has, key, s.key),
            spot_state=state,
            spot_block=spot_block,
            robot_stock=robot_stock,
            human_stock=human_stock,
            r_phase=jnp.where(has, new_phase, s.r_phase),
            r_act=jnp.where(has, action, s.r_act),
            r_spot=jnp.where(has & physical, spot, s.r_spot),
            # the robot's view of its assignments to the human, refreshed at each decision (after its R2s)
            r_seen_pending=jnp.where(
                has, self._pending_to_human(state, spot_block, jnp.where(s.h_act == task.H_DO_ASSIGNED, s.h_spot, -1)),
                s.r_seen_pending),
            r_carry=jnp.where(start, jnp.where(ret_start, s.spot_block[sp], -1), s.r_carry),
            r_end=jnp.where(start, r.end, s.r_end),
            r_start=jnp.where(has & physical, s.t, s.r_start),
            log=log,
            n_log=n_log,
            r_sa_start=jnp.where(start, r.sa_start, s.r_sa_start),
            r_sa_end=jnp.where(start, r.sa_end, s.r_sa_end),
            r_pass_start=jnp.where(start, r.pass_start, s.r_pass_start),
            r_pass_end=jnp.where(start, r.pass_end, s.r_pass_end),
            h_waiting=jnp.where(has, False, s.h_waiting),
            n=n,
            r_travel=s.r_travel + jnp.where(start, r.travel_m, 0.0),
            traj_t=s.traj_t.at[k].set(jnp.where(in_range, s.t, s.traj_t[k])),
            traj_pf=s.traj_pf.at[k].set(jnp.where(in_range, p_f, s.traj_pf[k])),
            traj_pe=s.traj_pe.at[k].set(jnp.where(in_range, p_e, s.traj_pe[k])),
            traj_assigned=s.traj_assigned.at[k].set(jnp.where(in_range, n_assigned, s.traj_assigned[k])),
            traj_true_pf=s.traj_true_pf.at[k].set(jnp.where(in_range, s.p_follow, s.traj_true_pf[k])),
            traj_true_pe=s.traj_true_pe.at[k].set(jnp.where(in_range, s.p_error, s.traj_true_pe[k])),
        )


def _row(*values):
    return jnp.stack([jnp.asarray(v, jnp.float32) for v in values])


def _configured(x) -> np.ndarray:
    """Fixed beliefs as configured: the shortest decimal of each float32 value, in float64.

    The episode parameters hold them in float32, where 0.35 is 0.3499999940...; the planner
    must see the configured 0.35 (its integer costs can sit on a rounding tie)."""
    x = np.asarray(x, np.float32)
    values, inverse = np.unique(x, return_inverse=True)
    decimal = np.array([float(np.format_float_positional(v, unique=True)) for v in values], np.float64)
    return decimal[inverse].reshape(x.shape)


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
